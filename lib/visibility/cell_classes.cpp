// Cells against a horizon, a face at a time (detail/cell_classes.h).
#include "visibility/detail/cell_classes.h"

#include <algorithm>

namespace pprt {
namespace detail {

FaceGrid::FaceGrid(int level) {
  const uint32_t n = 1u << level;
  for (int f = 0; f < 6; ++f) {
    c0[f] = faceDirection(f, 0, 0);
    ca[f] = faceDirection(f, 1, 0) - c0[f];
    cb[f] = faceDirection(f, 0, 1) - c0[f];
  }
  a0.resize(size_t(n) * n);
  b0.resize(size_t(n) * n);
  for (uint32_t m = 0; m < n * n; ++m) {
    uint32_t iu, iv;
    mortonDecode(m, &iu, &iv);
    a0[m] = float(-1.0 + 2.0 * double(iu) / double(n));  // dyadic: exact in float
    b0[m] = float(-1.0 + 2.0 * double(iv) / double(n));
  }
  side = float(2.0 / double(n));
}

void classifyCells(const CellLevel& cl, const FaceGrid& g, const Vec3& n, uint8_t* cls) {
  constexpr float kMargin = 1e-5f;
  const uint32_t perFace = uint32_t(cl.count / 6);
  static_assert(uint8_t(Horizon::Below) == 0 && uint8_t(Horizon::Straddles) == 1 && uint8_t(Horizon::Above) == 2,
                "classifyCells computes Horizon values arithmetically");
  for (int f = 0; f < 6; ++f) {
    // 0 or +-1 times n's components: exact in double, then rounded once.
    const float alpha = float(dot(n, g.c0[f])), beta = float(dot(n, g.ca[f])), gamma = float(dot(n, g.cb[f]));
    const float bh = beta * g.side, gh = gamma * g.side;
    const float loOffset = std::min(0.0f, bh) + std::min(0.0f, gh), hiOffset = std::max(0.0f, bh) + std::max(0.0f, gh);
    uint8_t* out = cls + size_t(f) * perFace;
    const float* a0 = g.a0.data();
    const float* b0 = g.b0.data();
    int unsure = 0;
    for (uint32_t m = 0; m < perFace; ++m) {
      const float v = alpha + beta * a0[m] + gamma * b0[m];
      const float lo = v + loOffset, hi = v + hiOffset;
      // Below 0, across 1, above 2 (exclusive), else 3: within the margin.
      const int c = 3 - 3 * int(hi < -kMargin) - int(lo > kMargin) - 2 * (int(lo < -kMargin) & int(hi > kMargin));
      out[m] = uint8_t(c);
      unsure |= int(c == 3);
    }
    if (unsure)
      for (uint32_t m = 0; m < perFace; ++m)
        if (out[m] == 3) out[m] = uint8_t(horizonClass(cl, int64_t(f) * perFace + m, n));
  }
}

} // namespace detail
} // namespace pprt
