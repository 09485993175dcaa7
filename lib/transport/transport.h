// A level's transport on the device (docs/design.md, "DS and IR on the device"), with the geometry
// it belongs to: its buffer and host views, its .pprt file, and relighting (which reads the buffer).
#pragma once
#include <CL/cl.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "device/cl_device.h"

namespace pprt {

// A level's transport on the device, with the geometry it belongs to (for relighting and files).
class Transport {
public:
  Transport(std::shared_ptr<ClDevice> device, uint32_t vertices, uint32_t level, uint32_t channels);
  ~Transport();
  Transport(const Transport&) = delete;
  Transport& operator=(const Transport&) = delete;

  std::shared_ptr<ClDevice> device;
  cl_mem buffer = nullptr;  // channels * vertices * cells floats, [channel][vertex][cell]
  uint32_t vertices = 0, cells = 0, level = 0, channels = 1, bounces = 0;
  std::vector<float> positions, normals;
  std::vector<uint32_t> triangles;
  std::string report;  // JSON

  size_t floatCount() const { return size_t(channels) * vertices * cells; }
  size_t bytes() const { return floatCount() * sizeof(float); }
  void read(float* dst) const;           // blocking copy to host
  void write(const float* src);          // blocking copy from host
  // Maps the buffer for reading (zero-copy on CPU devices), calls f, unmaps.
  void withHostView(const std::function<void(const float*)>& f) const;
};

// Writes the transport as a .pprt file (atomically), straight from the mapped device buffer.
void saveTransport(const Transport& t, const std::string& path);

// radiance[3 v + c] = sum_j T[c'][v][j] L[j][c], on the device.
void relight(const Transport& t, cl_mem light, size_t lightOffsetFloats, cl_mem out, size_t outOffsetFloats);
std::vector<float> relightHost(const Transport& t, const std::vector<float>& lightCells);

}  // namespace pprt
