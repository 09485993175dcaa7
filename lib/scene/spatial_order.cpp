// Morton order of the vertices (computeSpatialOrder, scene.h).
#include "scene/scene.h"

#include <algorithm>
#include <utility>

namespace pprt {

void computeSpatialOrder(SceneData& s) {
  const size_t nv = s.vertexCount();
  float lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  for (size_t v = 0; v < nv; ++v)
    for (int k = 0; k < 3; ++k) {
      const float p = s.positions[3 * v + k];
      lo[k] = v == 0 ? p : std::min(lo[k], p);
      hi[k] = v == 0 ? p : std::max(hi[k], p);
    }
  // 21 bits per axis, interleaved: a 63-bit Morton code; ties keep the input order.
  auto spread = [](uint64_t x) {
    x &= 0x1fffff;
    x = (x | x << 32) & 0x1f00000000ffffull;
    x = (x | x << 16) & 0x1f0000ff0000ffull;
    x = (x | x << 8) & 0x100f00f00f00f00full;
    x = (x | x << 4) & 0x10c30c30c30c30c3ull;
    x = (x | x << 2) & 0x1249249249249249ull;
    return x;
  };
  std::vector<std::pair<uint64_t, uint32_t>> keys(nv);
  for (size_t v = 0; v < nv; ++v) {
    uint64_t code = 0;
    for (int k = 0; k < 3; ++k) {
      const double extent = double(hi[k]) - double(lo[k]);
      const double t = extent > 0 ? (double(s.positions[3 * v + k]) - lo[k]) / extent : 0.0;
      code |= spread(uint64_t(std::min(1.0, std::max(0.0, t)) * 2097151.0)) << k;
    }
    keys[v] = {code, uint32_t(v)};
  }
  std::sort(keys.begin(), keys.end());
  s.spatialOrder.resize(nv);
  for (size_t i = 0; i < nv; ++i) s.spatialOrder[i] = keys[i].second;
}

}  // namespace pprt
