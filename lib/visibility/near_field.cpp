// The free near field of each vertex's rays (SceneBvh::prepareNearFields, bvh.h): a radius (the
// vertex's longest edge) and the highest sine above the tangent plane at which a triangle within
// it is seen; a ray above that sine can start at the radius.
#include "visibility/bvh.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <thread>

#ifdef __SSE__
#include <xmmintrin.h>
#endif

namespace pprt {

namespace {

// The candidates a near-field point query hands over: every triangle of a leaf whose box meets the
// ball, evaluated afterwards in one branch-free pass.
bool collectNearTriangle(RTCPointQueryFunctionArguments* args) {
  static_cast<std::vector<uint32_t>*>(args->userPtr)->push_back(args->primID);
  return false;
}

// Four floats, and four lane masks (-1 or 0), with GCC's vector extensions (SSE on x86-64).
typedef float F4 __attribute__((vector_size(16)));
typedef int32_t M4 __attribute__((vector_size(16)));
inline F4 sqrt4(F4 x) {
#ifdef __SSE__
  return F4(_mm_sqrt_ps(__m128(x)));
#else
  for (int i = 0; i < 4; ++i) x[i] = std::sqrt(x[i]);
  return x;
#endif
}
inline F4 max4(F4 a, F4 b) { return a > b ? a : b; }
inline F4 splat4(float x) { return F4{x, x, x, x}; }

// The largest n . u over the unit directions u from the origin to the points of a triangle, for
// four triangles at once, corners k = 0..2 given relative to the origin (p[k][c]: coordinate c of
// corner k): 0 for a triangle wholly at or below the tangent plane (no traced ray meets it), else
// the maximum over its central projection, the spherical triangle of the corner directions, where
// a linear function peaks at a corner, inside an edge's arc, or at n itself when n is inside.
// Float and branch-free (a double, branchy version per triangle dominated the near fields' time);
// its rounding, ~1e-6, is far below the 1e-3 margin computeNearField adds, and each case float
// could not decide (the origin on a corner or within ~1e-3 of an edge's line) gives 1.
F4 triangleSines(const F4 n[3], const F4 p[3][3]) {
  const F4 zero = splat4(0.0f), one = splat4(1.0f);
  F4 u[3][3];
  // reachesOne: n itself is in the projection, or float could not decide (then 1 is safe).
  M4 above = zero > one, reachesOne = zero > one;  // all false
  F4 best = splat4(-1.0f);
  for (int k = 0; k < 3; ++k) {
    const F4 h = p[k][0] * n[0] + p[k][1] * n[1] + p[k][2] * n[2];
    const F4 l = sqrt4(p[k][0] * p[k][0] + p[k][1] * p[k][1] + p[k][2] * p[k][2]);
    above |= h > zero;
    reachesOne |= ~(l > zero);
    const F4 inv = l > zero ? one / l : zero;
    for (int c = 0; c < 3; ++c) u[k][c] = p[k][c] * inv;
    best = max4(best, h * inv);
  }
  auto cross = [](const F4 a[3], const F4 b[3], F4 out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
  };
  auto dot = [](const F4 a[3], const F4 b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; };
  // n inside the projection: the line along n meets the triangle; in front of the origin when the
  // plane lies ahead along n (or n is parallel to it).
  F4 s[3], m[3][3];
  for (int k = 0; k < 3; ++k) {
    cross(u[k], u[(k + 1) % 3], m[k]);
    s[k] = dot(n, m[k]);
  }
  const M4 inside = ((s[0] >= zero) & (s[1] >= zero) & (s[2] >= zero)) | ((s[0] <= zero) & (s[1] <= zero) & (s[2] <= zero));
  F4 e[3], f[3], N[3];
  for (int c = 0; c < 3; ++c) {
    e[c] = p[1][c] - p[0][c];
    f[c] = p[2][c] - p[0][c];
  }
  cross(e, f, N);
  const F4 den = dot(N, n), num = dot(N, p[0]);
  reachesOne |= inside & ((den == zero) | (num * den > zero));
  for (int k = 0; k < 3; ++k) {
    const F4* a = u[k];
    const F4* b = u[(k + 1) % 3];
    const F4 ml = sqrt4(dot(m[k], m[k]));
    // A short arc (corners within 1e-3 rad) peaks within ~1e-7 of its corners; a nearly half great
    // circle (the origin near the edge's line) has a plane float cannot fix: 1.
    const M4 tiny = ~(ml > splat4(1e-3f));
    reachesOne |= tiny & (dot(a, b) < zero);
    const F4 mi = tiny ? zero : one / ml;
    F4 mm[3], q[3], aq[3], qb[3];
    for (int c = 0; c < 3; ++c) mm[c] = m[k][c] * mi;
    const F4 nm = dot(n, mm);
    for (int c = 0; c < 3; ++c) q[c] = n[c] - mm[c] * nm;
    // q between the corners on the arc: (a x q) . m >= 0 and (q x b) . m >= 0.
    cross(a, q, aq);
    cross(q, b, qb);
    const M4 onArc = ~tiny & (dot(aq, mm) >= zero) & (dot(qb, mm) >= zero);
    best = onArc ? max4(best, sqrt4(dot(q, q))) : best;
  }
  return above ? (reachesOne ? one : best) : zero;
}

}  // namespace

void SceneBvh::computeNearField(const SceneData& scene, size_t v, const double* corners, NearFieldScratch& scratch) const {
  // Margin in sine above the highest near triangle: keeps a ray said to be clear at least ~1e-3
  // of its distance away from every near triangle, far above float rounding.
  constexpr double kMargin = 1e-3;
  nearSine_[v] = 2.0f;
  const Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
  const double r = nearRadius_[v] / (1.0 - 1e-4);
  if (!(r > 0) || dot(n, n) == 0) return;
  const Vec3 o = origin(v);
  // Every triangle whose leaf box meets the ball (a superset of those within r).
  RTCPointQuery query;
  query.x = float(o.x);
  query.y = float(o.y);
  query.z = float(o.z);
  query.radius = float(r * 1.001);
  query.time = 0.0f;
  RTCPointQueryContext ctx;
  rtcInitPointQueryContext(&ctx);
  std::vector<uint32_t>& prims = scratch.prims;
  prims.clear();
  rtcPointQuery(scene_, &query, &ctx, collectNearTriangle, &prims);
  // Corners relative to the origin, subtracted in double (a corner ~1e-5 of the scene away from
  // the origin keeps its direction), then float, one array per corner coordinate.
  const size_t m = prims.size();
  scratch.corners.resize(9 * m);
  float* c = scratch.corners.data();
  for (size_t i = 0; i < m; ++i) {
    const double* t = corners + 9 * size_t(prims[i]);
    for (int k = 0; k < 3; ++k) {
      c[(3 * k) * m + i] = float(t[3 * k] - o.x);
      c[(3 * k + 1) * m + i] = float(t[3 * k + 1] - o.y);
      c[(3 * k + 2) * m + i] = float(t[3 * k + 2] - o.z);
    }
  }
  const F4 nv[3] = {splat4(float(n.x)), splat4(float(n.y)), splat4(float(n.z))};
  double high = 0.0;
  for (size_t i0 = 0; i0 < m; i0 += 4) {
    // Lanes past the last candidate: a point below the tangent plane, which counts 0.
    F4 p[3][3];
    for (int k = 0; k < 3; ++k)
      for (int cc = 0; cc < 3; ++cc)
        for (size_t l = 0; l < 4; ++l) p[k][cc][l] = i0 + l < m ? c[(3 * k + cc) * m + i0 + l] : -nv[cc][0];
    const F4 sines = triangleSines(nv, p);
    for (size_t l = 0; l < 4 && i0 + l < m; ++l) high = std::max(high, double(sines[l]));
  }
  if (high + kMargin < 1.0) nearSine_[v] = float(high + kMargin);
}

void SceneBvh::prepareNearFields(const SceneData& scene, int threads) const {
  std::call_once(nearFieldsOnce_, [&] {
    const size_t nv = scene.vertexCount();
    // The radius: the vertex's longest edge (a larger ball saves little more trace time for a much
    // longer search, a smaller one saves less).
    // Stored a little short: Embree measures t in units of the float direction's length (1 within
    // ~1e-7), and the segment [0, radius] must stay inside the ball searched.
    std::vector<double> longest(nv, 0.0);
    for (size_t t = 0; t < scene.triangleCount(); ++t) {
      const uint32_t* f = &scene.triangles[3 * t];
      for (int i = 0; i < 3; ++i) {
        const uint32_t a = f[i], b = f[(i + 1) % 3];
        double e2 = 0;
        for (int k = 0; k < 3; ++k) {
          const double d =
              double(scene.positions[3 * size_t(a) + size_t(k)]) - double(scene.positions[3 * size_t(b) + size_t(k)]);
          e2 += d * d;
        }
        longest[a] = std::max(longest[a], e2);
        longest[b] = std::max(longest[b], e2);
      }
    }
    nearRadius_.resize(nv);
    nearSine_.assign(nv, 2.0f);
    for (size_t v = 0; v < nv; ++v) nearRadius_[v] = float(std::sqrt(longest[v]) * (1.0 - 1e-4));
    // Each triangle's corners side by side (one record per triangle the query hands over, not an
    // index triple and three scattered positions).
    // Built by the same threads, each a share, before any query (a serial build kept the other
    // threads idle).
    const size_t nt = scene.triangleCount();
    std::unique_ptr<double[]> corners(new double[9 * std::max<size_t>(nt, 1)]);
    std::atomic<size_t> nextTriangle{0}, trianglesBuilt{0};
    // In the scene's spatial order: neighbouring vertices share most of their near triangles, which
    // then stay in cache.
    const std::vector<uint32_t>& order = scene.spatialOrder;
    const bool ordered = order.size() == nv;
    std::atomic<size_t> next{0};
    auto work = [&] {
      NearFieldScratch scratch;
      for (;;) {
        const size_t t0 = nextTriangle.fetch_add(4096);
        if (t0 >= nt) break;
        const size_t t1 = std::min(nt, t0 + 4096);
        for (size_t t = t0; t < t1; ++t)
          for (int k = 0; k < 3; ++k) {
            const size_t c = scene.triangles[3 * t + size_t(k)];
            for (int i = 0; i < 3; ++i)
              corners[9 * t + size_t(3 * k + i)] = double(scene.positions[3 * c + size_t(i)]) - centre_[i];
          }
        trianglesBuilt.fetch_add(t1 - t0);
      }
      while (trianglesBuilt.load() < nt) std::this_thread::yield();
      for (;;) {
        const size_t i0 = next.fetch_add(256);
        if (i0 >= nv) return;
        for (size_t i = i0; i < std::min(nv, i0 + 256); ++i)
          computeNearField(scene, ordered ? order[i] : i, corners.get(), scratch);
      }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(work);
    work();
    for (auto& t : pool) t.join();
  });
}

} // namespace pprt
