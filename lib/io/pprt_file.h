// The .pprt transport file (docs/design.md, ".pprt files") and the radiance PLY. Every writer writes to a temporary name
// in the target's folder, fsyncs and renames, so a crash never leaves a torn file under the name.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "compact/haar_transport.h"

namespace pprt {

// Everything a .pprt file holds.
struct TransportFile {
  uint32_t vertexCount = 0;
  uint32_t level = 0;
  uint32_t cellCount = 0;
  uint32_t channels = 1;      // 1 (grey) or 3
  uint32_t bounces = 0;       // IR bounces run
  std::vector<float> transport;   // dense: channels * vertexCount * cellCount, [channel][vertex][cell]
  std::shared_ptr<const HaarTransport> haar;  // compact: set instead of transport
  // Writer only: when set, these floats are written instead of `transport` (no copy of a mapped buffer).
  const float* transportView = nullptr;
  size_t transportViewCount = 0;
  std::vector<float> positions;   // 3 * vertexCount
  std::vector<float> normals;     // 3 * vertexCount
  std::vector<uint32_t> triangles;// 3 * triangleCount
  std::string report;             // the bake's JSON report (may be empty)
};

// Format: header {magic "PPRT\0\r\n\x1a", u32 version (1: dense, 2: may be compact), u32 header
// bytes, vertexCount, level, cellCount, channels, dtype (0 = float32; 1 = float32 with transport
// blocks byte-planed: byte b of every float, b = 0..3, then a tail; 2 = Haar, version 2 only),
// bounces, triangleCount, block count, header CRC32}, then blocks {u32 tag, u64 raw bytes, u64
// compressed bytes, u32 CRC32 of raw data, zlib data}. Big sections are split into blocks of at most
// 64 MiB raw. All integers little-endian. Dense files hold the section TRNS; Haar files (dtype 2)
// HSCL (f32 scale per row), HMSK (u32 mask words per row) and HVAL (i16 kept values), as
// compact/haar_transport.h lays them out. Then POSN, NRML, TRIS and RPRT in both.
void writeTransportFile(const std::string& path, const TransportFile& file);
// Throws pprt::Error(PPRT_ERROR_IO) naming the file and the problem: missing, wrong magic,
// unsupported version, bad header, bad checksum, truncated, sizes that do not match.
TransportFile readTransportFile(const std::string& path);

// Radiance PLY (binary little-endian): vertex x y z, red green blue, nx ny nz (all float), faces.
void writeRadiancePly(const std::string& path, const std::vector<float>& positions,
                      const std::vector<float>& normals, const std::vector<uint32_t>& triangles,
                      const std::vector<float>& rgb);

// Atomic write helper: calls write(tmpPath), then renames to path; removes the temporary on error.
void writeAtomically(const std::string& path, const std::function<void(const std::string& tmpPath)>& write);

} // namespace pprt
