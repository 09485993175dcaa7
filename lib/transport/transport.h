// A level's transport on the device (docs/design.md, "DS and IR on the device"), with the geometry
// it belongs to: its buffer and host views, its .pprt file, and relighting (which reads the buffer).
#pragma once
#include <CL/cl.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "compact/haar_transport.h"
#include "device/cl_device.h"

namespace pprt {

// A level's transport on the device, with the geometry it belongs to (for relighting and files):
// dense floats, or Haar coefficients (compact/haar_transport.h), which the device buffers share
// with the host copy.
class Transport {
public:
  Transport(std::shared_ptr<ClDevice> device, uint32_t vertices, uint32_t level, uint32_t channels);
  Transport(std::shared_ptr<ClDevice> device, std::shared_ptr<const HaarTransport> haar);
  ~Transport();
  Transport(const Transport&) = delete;
  Transport& operator=(const Transport&) = delete;

  std::shared_ptr<ClDevice> device;
  cl_mem buffer = nullptr;  // dense: channels * vertices * cells floats, [channel][vertex][cell]
  // Compact: the coefficients, and device views of their arrays (masks, values, offsets, scales).
  std::shared_ptr<const HaarTransport> haar;
  cl_mem haarBuffers[4] = {nullptr, nullptr, nullptr, nullptr};
  // Compact: each kept coefficient's index (haarIndices), made by the first relight under the
  // device lock and kept for the next (2 or 4 bytes per kept coefficient; a bake never makes it).
  mutable cl_mem haarIndexBuffer = nullptr;
  uint32_t vertices = 0, cells = 0, level = 0, channels = 1, bounces = 0;
  std::vector<float> positions, normals;
  std::vector<uint32_t> triangles;
  std::string report;  // JSON

  bool compact() const { return haar != nullptr; }
  size_t floatCount() const { return size_t(channels) * vertices * cells; }
  size_t bytes() const { return floatCount() * sizeof(float); }  // of the dense form
  size_t storedBytes() const { return compact() ? size_t(haar->storedBytes()) : bytes(); }
  void read(float* dst) const;           // blocking copy to host (a compact transport: reconstructed)
  void write(const float* src);          // blocking copy from host (dense only)
  // Dense: maps the buffer for reading (zero-copy on CPU devices), calls f, unmaps. Compact: calls f
  // with the reconstruction (a dense copy).
  void withHostView(const std::function<void(const float*)>& f) const;
};

// Writes the transport as a .pprt file (atomically), straight from the mapped device buffer.
void saveTransport(const Transport& t, const std::string& path);

// The transport compressed (a new, compact transport of the same device and geometry).
std::shared_ptr<Transport> compressTransport(const Transport& t, const HaarBudget& budget);

// radiance[3 v + c] = sum_j T[c'][v][j] L[j][c], on the device (either form).
void relight(const Transport& t, cl_mem light, size_t lightOffsetFloats, cl_mem out, size_t outOffsetFloats);
std::vector<float> relightHost(const Transport& t, const std::vector<float>& lightCells);

}  // namespace pprt
