// SH transfer of a transport and SH coefficients of an environment (lib/sh/sh_project.h).
#include "sh/sh_project.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>

#include "envmap/layout.h"
#include "sh/sh_basis.h"
#include "sphere/cells.h"

namespace pprt {

namespace {

// Runs work(chunk) for chunk = 0..chunks-1 on up to hardware_concurrency threads. Each chunk's
// result is its own, so results do not depend on the thread count.
void parallelChunks(int chunks, const std::function<void(int)>& work) {
  const int threads = std::max(1, std::min<int>(chunks, int(std::thread::hardware_concurrency())));
  std::exception_ptr error;
  std::mutex m;
  auto run = [&](int t) {
    try {
      for (int c = t; c < chunks; c += threads) work(c);
    } catch (...) {
      std::lock_guard<std::mutex> g(m);
      if (!error) error = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(run, t);
  run(0);
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

// Largest sub-texel size (radians, about): the centre rule then errs by ~(l * 0.01)^2 / 24 relative
// in band l (2e-5 at l = 2, 3e-4 at l = 9) against the exact integral of the piecewise-constant map.
constexpr double kSubTexelAngle = 0.01;

}  // namespace

std::vector<float> projectTransportSH(const float* transport, uint32_t channels, uint32_t vertices, int level,
                                      int order) {
  checkShOrder(order);
  if (channels != 1 && channels != 3)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "transport has " + std::to_string(channels) + " channels (1 or 3 expected)");
  const std::vector<float>& ybar = shCellMeans(level, order);
  const size_t cells = size_t(cellCount(level)), count = size_t(shCount(order));
  std::vector<float> out(size_t(vertices) * count * 3);
  const int chunks = int(std::min<uint32_t>(std::max<uint32_t>(vertices, 1), 64));
  parallelChunks(chunks, [&](int chunk) {
    std::vector<double> acc(count);
    const size_t v0 = size_t(vertices) * size_t(chunk) / size_t(chunks);
    const size_t v1 = size_t(vertices) * size_t(chunk + 1) / size_t(chunks);
    for (size_t v = v0; v < v1; ++v)
      for (uint32_t c = 0; c < channels; ++c) {
        const float* row = transport + (size_t(c) * vertices + v) * cells;
        std::fill(acc.begin(), acc.end(), 0.0);
        // acc[i] += T_vj * Ybar_ij with i innermost: independent sums, which the compiler vectorises.
        for (size_t j = 0; j < cells; ++j) {
          const double t = row[j];
          if (t == 0) continue;  // cells below the horizon: most of a row
          const float* y = &ybar[j * count];
          for (size_t i = 0; i < count; ++i) acc[i] += t * double(y[i]);
        }
        float* o = &out[v * count * 3];
        for (size_t i = 0; i < count; ++i)
          for (uint32_t k = (channels == 1 ? 0 : c); k < (channels == 1 ? 3 : c + 1); ++k) o[3 * i + k] = float(acc[i]);
      }
  });
  return out;
}

std::vector<float> projectEnvironmentSH(const EnvironmentMap& env, int order) {
  checkShOrder(order);
  if (!std::isfinite(env.scale) || env.scale < 0)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "environment scale must be finite and non-negative");
  if (!std::isfinite(env.rotateDegrees)) fail(PPRT_ERROR_INVALID_ARGUMENT, "environment rotation must be finite");
  const size_t count = size_t(shCount(order));
  std::vector<float> out(count * 3, 0.0f);
  if (env.layout == EnvLayout::Constant) {
    for (int c = 0; c < 3; ++c) out[size_t(c)] = float(double(env.constant[size_t(c)]) * env.scale * std::sqrt(4 * kPi));
    return out;
  }
  const envmap_detail::Geometry g(env);
  const envmap_detail::Rotation rot(env.rotateDegrees);
  const int s = std::clamp(int(std::ceil(std::sqrt(g.maxTexelSolidAngle()) / kSubTexelAngle - 1e-9)), 1, 16);
  struct Row {
    int patch, j;
  };
  std::vector<Row> rows;
  for (int p = 0; p < g.patchCount(); ++p)
    for (int j = 0; j < g.patch(p).ny; ++j) rows.push_back({p, j});

  constexpr int kChunks = 16;  // fixed split, summed in order: deterministic on any thread count
  std::vector<std::vector<double>> acc(kChunks, std::vector<double>(count * 3, 0.0));
  parallelChunks(kChunks, [&](int chunk) {
    std::vector<double> y(count);
    double* a = acc[size_t(chunk)].data();
    auto add = [&](int p, double x, double yy, double omega, const float* L) {
      evalSH(order, rot.toWorld(g.direction(p, x, yy)), y.data());
      for (size_t i = 0; i < count; ++i)
        for (int c = 0; c < 3; ++c) a[3 * i + size_t(c)] += omega * double(L[c]) * y[i];
    };
    const size_t r0 = rows.size() * size_t(chunk) / kChunks, r1 = rows.size() * size_t(chunk + 1) / kChunks;
    for (size_t r = r0; r < r1; ++r) {
      const int p = rows[r].patch, j = rows[r].j;
      const envmap_detail::Patch& pt = g.patch(p);
      // A texel's footprint, clipped to the patch as the cell projection clips it (half texels on
      // lat-long poles and seams and on OpenEXR cube face edges).
      const double ya = std::max(j - 0.5, pt.loY), yb = std::min(j + 0.5, pt.hiY);
      for (int i = 0; i < pt.nx; ++i) {
        const float* L = &env.rgb[3 * (size_t(pt.y0 + j) * size_t(env.width) + size_t(pt.x0 + i))];
        if (L[0] == 0 && L[1] == 0 && L[2] == 0) continue;
        const double xa = std::max(i - 0.5, pt.lo), xb = std::min(i + 0.5, pt.hi);
        for (int q = 0; q < s; ++q)
          for (int u = 0; u < s; ++u) {
            const double x0 = xa + (xb - xa) * u / s, x1 = xa + (xb - xa) * (u + 1) / s;
            const double y0 = ya + (yb - ya) * q / s, y1 = ya + (yb - ya) * (q + 1) / s;
            const int inside = int(g.inside(x0, y0)) + int(g.inside(x1, y0)) + int(g.inside(x0, y1)) + int(g.inside(x1, y1));
            if (inside == 4) {
              add(p, 0.5 * (x0 + x1), 0.5 * (y0 + y1), g.solidAngle(p, x0, x1, y0, y1), L);
            } else if (inside > 0) {
              constexpr int m = 4;  // cut by the probe's rim
              for (int v = 0; v < m; ++v)
                for (int w = 0; w < m; ++w) {
                  const double sx0 = x0 + (x1 - x0) * w / m, sx1 = x0 + (x1 - x0) * (w + 1) / m;
                  const double sy0 = y0 + (y1 - y0) * v / m, sy1 = y0 + (y1 - y0) * (v + 1) / m;
                  const double sx = 0.5 * (sx0 + sx1), sy = 0.5 * (sy0 + sy1);
                  if (g.inside(sx, sy)) add(p, sx, sy, g.solidAngle(p, sx0, sx1, sy0, sy1), L);
                }
            }
          }
      }
    }
  });
  for (size_t k = 0; k < count * 3; ++k) {
    double sum = 0;
    for (const auto& a : acc) sum += a[k];
    out[k] = float(sum * env.scale);
  }
  return out;
}

}  // namespace pprt
