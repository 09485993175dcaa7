// Projection of an environment map onto the direction cells (docs/design.md, "Environment maps"): L_j = (1/Omega_j) times the
// integral of the map over cell j, the map being piecewise constant on its texels.
//
// How: every texel (split into k x k sub-texels when texels are not small against the cells) is
// taken as the spherical quad through its corners. A quad whose four corners lie in one cell lies
// wholly in it (cells and quads are convex), so it adds its exact solid angle there. A quad that
// straddles cells is clipped against each candidate cell's four great-circle edges and its exact
// solid angle is shared in proportion to the clipped areas. For cube and cross texels (bounded by
// great circles) this is the exact overlap; lat-long texels have parallels for top and bottom edges,
// so the shares are off by slivers of <~1e-4 of a texel along cell boundaries; probe texels are
// not bounded by great circles either. Probe texels cut by the disc's rim are point-sampled (4 x 4
// per sub-texel): the weight there is ~1e-3 of a texel's. Measured total-power error on the data
// maps (tests/test_envmap.cpp): cube and cross 1e-8, lat-long and probe 1e-6.
//
// Normalisation: at the finest level F the accumulated weight W_j (sum of the shares) equals the
// analytic Omega_j up to those slivers; L_j = S_j / W_j there (the mean over what the cell holds, so a
// constant map gives that constant exactly), and coarser levels are Omega-weighted sums of their
// children, L_p = sum_c L_c Omega_c / Omega_p, so nesting holds exactly. Total power at every level is
// then sum_j S_j Omega_j / W_j, which differs from the texel integral sum_t L_t Omega_t only by the
// sliver error. F = max(requested level, 5), so levels 0..5 always come from the same pass.
#include <algorithm>
#include <cmath>
#include <exception>
#include <mutex>
#include <string>
#include <thread>

#include "envmap/envmap.h"
#include "envmap/layout.h"
#include "sphere/cells.h"

namespace pprt {

namespace {

using envmap_detail::Geometry;
using envmap_detail::Patch;
using envmap_detail::Rotation;

constexpr int kBaseLevel = 5;
// Fixed work split, merged in order: results do not depend on the number of threads.
constexpr int kChunks = 4;
constexpr int kThreads = 2;

struct Poly {
  Vec3 v[16];
  int n = 0;
};

// Sutherland-Hodgman against the half-space dot(x, normal) >= 0. Intersections lie on the chords,
// whose radial projections are the great-circle edges, so the clipped polygon is exact on the sphere.
void clip(const Poly& in, const Vec3& normal, Poly* out) {
  out->n = 0;
  for (int i = 0; i < in.n; ++i) {
    const Vec3& p = in.v[i];
    const Vec3& q = in.v[(i + 1) % in.n];
    const double dp = dot(p, normal), dq = dot(q, normal);
    if (dp >= 0) out->v[out->n++] = p;
    if ((dp >= 0) != (dq >= 0)) out->v[out->n++] = p + (q - p) * (dp / (dp - dq));
  }
}

// Solid angle of a spherical triangle with (not necessarily unit) vertex vectors, signed
// (Van Oosterom & Strackee 1983).
double triangleSolidAngle(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double la = length(a), lb = length(b), lc = length(c);
  const double num = dot(a, cross(b - a, c - a));
  const double den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
  return 2 * std::atan2(num, den);
}

double polySolidAngle(const Poly& p) {
  double s = 0;
  for (int i = 1; i + 1 < p.n; ++i) s += triangleSolidAngle(p.v[0], p.v[i], p.v[i + 1]);
  return std::fabs(s);
}

struct Corner {
  Vec3 d;            // world frame, unit
  int64_t cell = 0;  // level-F cell
  bool in = true;    // inside the probe's disc
};

class Projector {
public:
  Projector(const EnvironmentMap& env, int level)
      : env_(env), g_(env), rot_(env.rotateDegrees), level_(level), cells_(cellLevel(level)) {
    n_ = 1 << level;
    perFace_ = int64_t(n_) * n_;
    for (int f = 0; f < 6; ++f) {
      faceN_[f] = faceDirection(f, 0, 0);
      faceA_[f] = faceDirection(f, 1, 0) - faceN_[f];
      faceB_[f] = faceDirection(f, 0, 1) - faceN_[f];
    }
    // Each cell's four edges as inward great-circle plane normals.
    planes_.resize(size_t(cells_.count) * 4);
    double minOmega = 4 * kPi;
    for (int64_t j = 0; j < cells_.count; ++j) {
      const Vec3* c = &cells_.corners[size_t(4 * j)];
      const Vec3 centre = c[0] + c[1] + c[2] + c[3];
      for (int e = 0; e < 4; ++e) {
        Vec3 nrm = cross(c[e], c[(e + 1) % 4]);
        if (dot(nrm, centre) < 0) nrm = -nrm;
        planes_[size_t(4 * j + e)] = nrm;
      }
      minOmega = std::min(minOmega, cells_.solidAngle[size_t(j)]);
    }
    // Sub-texels of at most a quarter of the smallest cell's solid angle (half its width): the
    // lat-long slivers shrink with the square of the sub-texel size, and small maps still put
    // many sub-texels in every cell.
    k_ = int(std::ceil(2 * std::sqrt(g_.maxTexelSolidAngle() / minOmega) - 1e-9));
    k_ = std::clamp(k_, 1, 64);
    for (int p = 0; p < g_.patchCount(); ++p) {
      const Patch& pt = g_.patch(p);
      std::vector<double> xs(size_t(pt.nx) * k_ + 1);
      for (int i = 0; i < pt.nx; ++i) {
        const double a = std::max(i - 0.5, pt.lo), b = std::min(i + 0.5, pt.hi);
        for (int m = 0; m <= k_; ++m) xs[size_t(i * k_ + m)] = a + (b - a) * m / k_;
      }
      xs_.push_back(std::move(xs));
      for (int j = 0; j < pt.ny; ++j) rows_.push_back({p, j});
    }
  }

  // S (rgb) and W per level-F cell, 4 doubles a cell.
  std::vector<double> accumulate() {
    std::vector<std::vector<double>> acc(kChunks);
    auto work = [&](int t, int threads) {
      for (int c = t; c < kChunks; c += threads) {
        acc[size_t(c)].assign(size_t(cells_.count) * 4, 0.0);
        const size_t r0 = rows_.size() * size_t(c) / kChunks, r1 = rows_.size() * size_t(c + 1) / kChunks;
        runRows(r0, r1, acc[size_t(c)].data());
      }
    };
    const int threads = std::max(1, std::min<int>(kThreads, int(std::thread::hardware_concurrency())));
    std::vector<std::thread> pool;
    std::exception_ptr error;
    std::mutex m;
    for (int t = 1; t < threads; ++t)
      pool.emplace_back([&, t] {
        try {
          work(t, threads);
        } catch (...) {
          std::lock_guard<std::mutex> lock(m);
          error = std::current_exception();
        }
      });
    try {
      work(0, threads);
    } catch (...) {
      std::lock_guard<std::mutex> lock(m);
      error = std::current_exception();
    }
    for (auto& th : pool) th.join();
    if (error) std::rethrow_exception(error);
    std::vector<double> total(size_t(cells_.count) * 4, 0.0);
    for (const auto& a : acc)
      for (size_t i = 0; i < total.size(); ++i) total[i] += a[i];
    return total;
  }

private:
  struct Row {
    int patch, j;
  };

  void cornerRow(int p, double y, std::vector<Corner>* out) const {
    const std::vector<double>& xs = xs_[size_t(p)];
    out->resize(xs.size());
    for (size_t m = 0; m < xs.size(); ++m) {
      Corner& c = (*out)[m];
      c.d = rot_.toWorld(g_.direction(p, xs[m], y));
      c.cell = directionToCell(level_, c.d);
      c.in = g_.inside(xs[m], y);
    }
  }

  void runRows(size_t r0, size_t r1, double* acc) const {
    std::vector<Corner> top, bottom;
    int lastPatch = -1, lastRow = -1;
    for (size_t r = r0; r < r1; ++r) {
      const int p = rows_[r].patch, j = rows_[r].j;
      const Patch& pt = g_.patch(p);
      const std::vector<double>& xs = xs_[size_t(p)];
      const double ya = std::max(j - 0.5, pt.loY), yb = std::min(j + 0.5, pt.hiY);
      for (int q = 0; q < k_; ++q) {
        const double y0 = ya + (yb - ya) * q / k_, y1 = ya + (yb - ya) * (q + 1) / k_;
        // The bottom corner row of the previous sub-row is this one's top row.
        if (q > 0 || (lastPatch == p && lastRow == j - 1)) std::swap(top, bottom);
        else cornerRow(p, y0, &top);
        cornerRow(p, y1, &bottom);
        for (int i = 0; i < pt.nx; ++i) {
          const float* t = &env_.rgb[3 * (size_t(pt.y0 + j) * size_t(env_.width) + size_t(pt.x0 + i))];
          const double L[3] = {t[0], t[1], t[2]};
          for (int m = 0; m < k_; ++m) {
            const size_t a = size_t(i * k_ + m);
            const Corner* c[4] = {&top[a], &top[a + 1], &bottom[a + 1], &bottom[a]};
            subTexel(p, xs[a], xs[a + 1], y0, y1, c, L, acc);
          }
        }
      }
      lastPatch = p;
      lastRow = j;
    }
  }

  static void add(double* acc, int64_t cell, double w, const double L[3]) {
    double* s = acc + 4 * cell;
    s[0] += w * L[0];
    s[1] += w * L[1];
    s[2] += w * L[2];
    s[3] += w;
  }

  void subTexel(int p, double x0, double x1, double y0, double y1, const Corner* const c[4], const double L[3],
                double* acc) const {
    const int inside = int(c[0]->in) + int(c[1]->in) + int(c[2]->in) + int(c[3]->in);
    if (inside == 0) return;  // outside the probe's disc
    if (inside < 4) {
      // Cut by the probe's rim: point samples, each with its own weight.
      constexpr int m = 4;
      for (int v = 0; v < m; ++v)
        for (int u = 0; u < m; ++u) {
          const double sx0 = x0 + (x1 - x0) * u / m, sx1 = x0 + (x1 - x0) * (u + 1) / m;
          const double sy0 = y0 + (y1 - y0) * v / m, sy1 = y0 + (y1 - y0) * (v + 1) / m;
          const double sx = 0.5 * (sx0 + sx1), sy = 0.5 * (sy0 + sy1);
          if (!g_.inside(sx, sy)) continue;
          const Vec3 d = rot_.toWorld(g_.direction(p, sx, sy));
          add(acc, directionToCell(level_, d), g_.solidAngle(p, sx0, sx1, sy0, sy1), L);
        }
      return;
    }
    const double omega = g_.solidAngle(p, x0, x1, y0, y1);
    if (c[0]->cell == c[1]->cell && c[0]->cell == c[2]->cell && c[0]->cell == c[3]->cell) {
      add(acc, c[0]->cell, omega, L);
      return;
    }
    split(c, omega, L, acc);
  }

  // Shares omega among the cells the quad overlaps, in proportion to the exact overlaps.
  void split(const Corner* const c[4], double omega, const double L[3], double* acc) const {
    Poly quad;
    quad.n = 4;
    for (int e = 0; e < 4; ++e) quad.v[e] = c[e]->d;
    int faces[4], nf = 0;
    for (int e = 0; e < 4; ++e) {
      const int f = int(c[e]->cell / perFace_);
      if (std::find(faces, faces + nf, f) == faces + nf) faces[nf++] = f;
    }
    // Candidates: the cells under the quad's bounding box in each face's coordinates (per face, the
    // quad clipped to that face's pyramid), found by sampling the box at half the cell width.
    int64_t cand[64];
    int nc = 0;
    auto addCandidate = [&](int64_t j) {
      if (nc < 64 && std::find(cand, cand + nc, j) == cand + nc) cand[nc++] = j;
    };
    for (int fi = 0; fi < nf; ++fi) {
      const int f = faces[fi];
      Poly onFace = quad, tmp;
      if (nf > 1) {
        const Vec3 pl[4] = {faceN_[f] - faceA_[f], faceN_[f] + faceA_[f], faceN_[f] - faceB_[f], faceN_[f] + faceB_[f]};
        for (const Vec3& n : pl) {
          clip(onFace, n, &tmp);
          onFace = tmp;
        }
      }
      if (onFace.n == 0) continue;
      double amin = 1, amax = -1, bmin = 1, bmax = -1;
      for (int i = 0; i < onFace.n; ++i) {
        const double t = dot(onFace.v[i], faceN_[f]);
        if (!(t > 0)) continue;
        const double a = dot(onFace.v[i], faceA_[f]) / t, b = dot(onFace.v[i], faceB_[f]) / t;
        amin = std::min(amin, a);
        amax = std::max(amax, a);
        bmin = std::min(bmin, b);
        bmax = std::max(bmax, b);
      }
      if (amin > amax) continue;
      constexpr double lim = 1 - 1e-9;  // strictly inside the face, so the sample stays on it
      amin = std::clamp(amin, -lim, lim);
      amax = std::clamp(amax, -lim, lim);
      bmin = std::clamp(bmin, -lim, lim);
      bmax = std::clamp(bmax, -lim, lim);
      const double half = 1.0 / n_;
      const int na = std::clamp(int(std::ceil((amax - amin) / half)), 1, 7);
      const int nb = std::clamp(int(std::ceil((bmax - bmin) / half)), 1, 7);
      for (int ib = 0; ib <= nb; ++ib)
        for (int ia = 0; ia <= na; ++ia) {
          const double a = amin + (amax - amin) * ia / na, b = bmin + (bmax - bmin) * ib / nb;
          addCandidate(directionToCell(level_, faceDirection(f, a, b)));
        }
    }
    double area[64], total = 0;
    for (int i = 0; i < nc; ++i) {
      Poly a = quad, b;
      for (int e = 0; e < 4 && a.n > 0; ++e) {
        clip(a, planes_[size_t(4 * cand[i] + e)], &b);
        a = b;
      }
      area[i] = a.n >= 3 ? polySolidAngle(a) : 0.0;
      total += area[i];
    }
    if (!(total > 0)) {
      // A degenerate quad: its centre decides.
      add(acc, directionToCell(level_, normalize(quad.v[0] + quad.v[1] + quad.v[2] + quad.v[3])), omega, L);
      return;
    }
    for (int i = 0; i < nc; ++i)
      if (area[i] > 0) add(acc, cand[i], omega * area[i] / total, L);
  }

  const EnvironmentMap& env_;
  Geometry g_;
  Rotation rot_;
  int level_;
  const CellLevel& cells_;
  int n_ = 1;
  int64_t perFace_ = 1;
  int k_ = 1;
  Vec3 faceN_[6], faceA_[6], faceB_[6];
  std::vector<Vec3> planes_;
  std::vector<std::vector<double>> xs_;
  std::vector<Row> rows_;
};

} // namespace

std::vector<std::vector<float>> projectEnvironmentLevels(const EnvironmentMap& env, int maxLevel) {
  if (maxLevel < 0 || maxLevel > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT,
         "projectEnvironment: level " + std::to_string(maxLevel) + " is not in 0.." + std::to_string(kMaxLevel));
  if (!std::isfinite(env.scale) || env.scale < 0)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "environment scale must be finite and non-negative");
  if (!std::isfinite(env.rotateDegrees)) fail(PPRT_ERROR_INVALID_ARGUMENT, "environment rotation must be finite");
  std::vector<std::vector<float>> out(size_t(maxLevel) + 1);
  if (env.layout == EnvLayout::Constant) {
    for (int r = 0; r <= maxLevel; ++r) {
      out[size_t(r)].resize(size_t(cellCount(r)) * 3);
      for (size_t i = 0; i < out[size_t(r)].size(); ++i) out[size_t(r)][i] = float(env.constant[i % 3] * env.scale);
    }
    return out;
  }
  const int F = std::max(maxLevel, kBaseLevel);
  std::vector<double> sw = Projector(env, F).accumulate();

  // sums[r]: L_j * Omega_j (rgb) per level-r cell, from level F down.
  const CellLevel& fine = cellLevel(F);
  std::vector<double> sums(size_t(fine.count) * 3);
  Geometry g(env);
  const Rotation rot(env.rotateDegrees);
  for (int64_t j = 0; j < fine.count; ++j) {
    const double* s = &sw[size_t(4 * j)];
    double L[3];
    if (s[3] > 0) {
      for (int c = 0; c < 3; ++c) L[c] = s[c] / s[3];
    } else {
      // No texel reached this cell (a very fine level on a small map): the map at its centre.
      const Vec3* k = &fine.corners[size_t(4 * j)];
      const auto v = envmap_detail::lookupMap(env, g, rot.toMap(normalize(k[0] + k[1] + k[2] + k[3])));
      for (int c = 0; c < 3; ++c) L[c] = v[size_t(c)];
    }
    for (int c = 0; c < 3; ++c) sums[size_t(3 * j + c)] = L[c] * fine.solidAngle[size_t(j)];
  }
  for (int r = F; r >= 0; --r) {
    const CellLevel& cl = cellLevel(r);
    if (r < F) {
      // Children of cell j are 4j..4j+3.
      std::vector<double> parent(size_t(cl.count) * 3);
      for (int64_t j = 0; j < cl.count; ++j)
        for (int c = 0; c < 3; ++c)
          parent[size_t(3 * j + c)] = sums[size_t(3 * (4 * j) + c)] + sums[size_t(3 * (4 * j + 1) + c)] +
                                      sums[size_t(3 * (4 * j + 2) + c)] + sums[size_t(3 * (4 * j + 3) + c)];
      sums.swap(parent);
    }
    if (r <= maxLevel) {
      std::vector<float>& o = out[size_t(r)];
      o.resize(size_t(cl.count) * 3);
      for (int64_t j = 0; j < cl.count; ++j)
        for (int c = 0; c < 3; ++c)
          o[size_t(3 * j + c)] = float(sums[size_t(3 * j + c)] / cl.solidAngle[size_t(j)] * env.scale);
    }
  }
  return out;
}

std::vector<float> projectEnvironment(const EnvironmentMap& env, int level) {
  if (level < 0 || level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT,
         "projectEnvironment: level " + std::to_string(level) + " is not in 0..." + std::to_string(kMaxLevel));
  auto levels = projectEnvironmentLevels(env, std::max(level, kBaseLevel));
  return std::move(levels[size_t(level)]);
}

} // namespace pprt
