// Real SH evaluation and cell means (lib/sh/sh_basis.h).
#include "sh/sh_basis.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

#include "sphere/cells.h"

namespace pprt {

namespace {

// K_l^m = sqrt((2l+1)/(4 pi) * (l-m)!/(l+m)!), times sqrt(2) for m > 0 (the real functions' factor).
struct Norms {
  std::array<std::array<double, kMaxShOrder>, kMaxShOrder> k{};
  Norms() {
    for (int l = 0; l < kMaxShOrder; ++l)
      for (int m = 0; m <= l; ++m) {
        double ratio = 1;  // (l-m)!/(l+m)! as a product, no large factorials
        for (int f = l - m + 1; f <= l + m; ++f) ratio /= f;
        k[size_t(l)][size_t(m)] = std::sqrt((2 * l + 1) / (4 * kPi) * ratio) * (m > 0 ? std::sqrt(2.0) : 1.0);
      }
  }
};

// Gauss-Legendre, 6 points on [-1, 1]: exact for polynomials of degree 11.
constexpr int kGauss = 6;
constexpr double kGaussX[kGauss] = {-0.9324695142031521, -0.6612093864662645, -0.2386191860831969,
                                    0.2386191860831969,  0.6612093864662645,  0.9324695142031521};
constexpr double kGaussW[kGauss] = {0.1713244923791704, 0.3607615730481386, 0.4679139345726910,
                                    0.4679139345726910, 0.3607615730481386, 0.1713244923791704};
// Sub-squares per cube-face axis, at least: a face is integrated as 8 x 8 squares of 6 x 6 Gauss points
// (cells of level >= 3 are one square each). On a square of width <= 0.25 (~0.25 rad) the integrand,
// a band-l function (l <= 9) times the smooth Jacobian, is resolved far beyond the rule's degree 11:
// the error, ~(l * 0.125)^12 / 12! relative, is below float rounding for every order up to 10 (the
// 4-point rule left 1e-6 at order 10).
constexpr int kMinSquaresPerFace = 8;

std::vector<float> computeCellMeans(int level, int order) {
  const CellLevel& cl = cellLevel(level);
  const int n = 1 << level, count = shCount(order);
  const int k = std::max(1, kMinSquaresPerFace / n);  // squares per cell axis
  const double side = 2.0 / (double(n) * k);          // a square's width in face coordinates
  std::vector<float> out(size_t(cl.count) * size_t(count));
  std::vector<double> acc(static_cast<size_t>(count)), y(static_cast<size_t>(count));
  const int64_t perFace = int64_t(n) * n;
  for (int face = 0; face < 6; ++face)
    for (int iv = 0; iv < n; ++iv)
      for (int iu = 0; iu < n; ++iu) {
        const int64_t j = face * perFace + mortonEncode(uint32_t(iu), uint32_t(iv));
        std::fill(acc.begin(), acc.end(), 0.0);
        for (int sv = 0; sv < k; ++sv)
          for (int su = 0; su < k; ++su)
            for (int gv = 0; gv < kGauss; ++gv)
              for (int gu = 0; gu < kGauss; ++gu) {
                const double a = -1 + side * (iu * k + su + 0.5 * (1 + kGaussX[gu]));
                const double b = -1 + side * (iv * k + sv + 0.5 * (1 + kGaussX[gv]));
                const Vec3 d = faceDirection(face, a, b);
                const double len = length(d);
                // d omega = da db / |d|^3 for d = face centre + a, b along the face (|d|^2 = 1 + a^2 + b^2).
                const double w = 0.25 * side * side * kGaussW[gu] * kGaussW[gv] / (len * len * len);
                evalSH(order, d / len, y.data());
                for (int i = 0; i < count; ++i) acc[size_t(i)] += w * y[size_t(i)];
              }
        const double omega = cl.solidAngle[size_t(j)];
        for (int i = 0; i < count; ++i) out[size_t(j * count + i)] = float(acc[size_t(i)] / omega);
      }
  return out;
}

}  // namespace

void checkShOrder(int order) {
  if (order < kMinShOrder || order > kMaxShOrder)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "SH order " + std::to_string(order) + " is not in " + std::to_string(kMinShOrder) +
                                          ".." + std::to_string(kMaxShOrder) + " (order N has N^2 coefficients, bands 0..N-1)");
}

void evalSH(int order, const Vec3& d, double* out) {
  static const Norms norms;
  const double x = d.x, y = d.y, z = d.z;
  double cm = 1, sm = 0;  // Re and Im of (x + i y)^m = sin^m(theta) (cos m phi, sin m phi)
  double pmm = 1;         // P_m^m / sin^m = (2m-1)!!
  for (int m = 0; m < order; ++m) {
    // P_l^m / sin^m for l = m, m+1, ...: (l-m) P_l = (2l-1) z P_{l-1} - (l+m-1) P_{l-2}.
    double p2 = 0, p1 = 0, p = pmm;
    for (int l = m; l < order; ++l) {
      if (l == m + 1) p = (2 * m + 1) * z * pmm;
      else if (l > m + 1) p = ((2 * l - 1) * z * p1 - (l + m - 1) * p2) / (l - m);
      const double kp = norms.k[size_t(l)][size_t(m)] * p;
      if (m == 0) {
        out[shIndex(l, 0)] = kp;
      } else {
        out[shIndex(l, m)] = kp * cm;
        out[shIndex(l, -m)] = kp * sm;
      }
      p2 = p1;
      p1 = p;
    }
    pmm *= 2 * m + 1;
    const double c = cm * x - sm * y;
    sm = cm * y + sm * x;
    cm = c;
  }
}

const std::vector<float>& shCellMeans(int level, int order) {
  if (level < 0 || level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "level " + std::to_string(level) + " is not in 0.." + std::to_string(kMaxLevel));
  checkShOrder(order);
  static std::mutex lock;
  static std::map<std::pair<int, int>, std::unique_ptr<const std::vector<float>>> cache;
  std::lock_guard<std::mutex> g(lock);  // concurrent first uses wait for one computation
  auto& slot = cache[{level, order}];
  if (!slot) slot = std::make_unique<const std::vector<float>>(computeCellMeans(level, order));
  return *slot;
}

}  // namespace pprt
