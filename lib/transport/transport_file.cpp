#include "transport/transport_file.h"

#include "sphere/cells.h"

namespace pprt {

TransportFile transportFileOf(const std::vector<float>& positions, const std::vector<float>& normals,
                              const std::vector<uint32_t>& triangles, uint32_t level, uint32_t channels,
                              uint32_t bounces, std::string report) {
  TransportFile f;
  f.vertexCount = uint32_t(positions.size() / 3);
  f.level = level;
  f.cellCount = uint32_t(cellCount(int(level)));
  f.channels = channels;
  f.bounces = bounces;
  f.positions = positions;
  f.normals = normals;
  f.triangles = triangles;
  f.report = std::move(report);
  return f;
}

}  // namespace pprt
