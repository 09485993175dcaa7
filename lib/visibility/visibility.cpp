#include "visibility/visibility.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <chrono>
#include <condition_variable>
#include <limits>
#include <exception>
#include <mutex>
#include <thread>

#include "core/sysinfo.h"

#ifdef __SSE__
#include <xmmintrin.h>
#endif

namespace pprt {

const char* backFaceRuleName(BackFaceRule rule) { return rule == BackFaceRule::Winding ? "winding" : "shading"; }

bool parseBackFaceRule(const std::string& name, BackFaceRule* rule) {
  if (name == "shading") *rule = BackFaceRule::Shading;
  else if (name == "winding") *rule = BackFaceRule::Winding;
  else return false;
  return true;
}

SceneBvh::SceneBvh(RTCDevice device, const SceneData& scene, RTCBuildQuality quality) {
  // Centre on the bounding box in double so a scene far from the origin keeps float precision.
  Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
  size_t nv = scene.vertexCount();
  for (size_t i = 0; i < nv; ++i) {
    if (!scene.referenced.empty() && !scene.referenced[i]) continue;
    for (int k = 0; k < 3; ++k) {
      double p = scene.positions[3 * i + k];
      (k == 0 ? lo.x : k == 1 ? lo.y : lo.z) = std::min(k == 0 ? lo.x : k == 1 ? lo.y : lo.z, p);
      (k == 0 ? hi.x : k == 1 ? hi.y : hi.z) = std::max(k == 0 ? hi.x : k == 1 ? hi.y : hi.z, p);
    }
  }
  if (lo.x > hi.x) lo = hi = Vec3();
  centre_ = (lo + hi) * 0.5;
  offset_ = 1e-5 * std::max(length(hi - lo), 1e-30);
  vertices_.resize(3 * nv + 1);  // Embree reads 16 bytes at a time: one spare float at the end
  for (size_t i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) vertices_[3 * i + k] = float(double(scene.positions[3 * i + k]) - centre_[k]);

  // Inset toward the 1-ring: the tangential part of (mean of incident triangle centroids - p),
  // scaled to the offset; then lifted by the offset along the normal. Summed relative to the centre,
  // so a translated scene (by an amount its coordinates carry exactly) gets the same origins.
  // Where the 1-ring is point-symmetric (a regular grid) the tangential part is rounding noise whose
  // direction is arbitrary, along the normal included, which could cancel the lift: it is used only
  // when it is more than 1e-6 of the ring's size.
  origins_.assign(3 * nv, 0.0);
  std::vector<double> ring(5 * nv, 0.0);  // centroid sum (3), count, sum of centroid distances
  auto rel = [&](uint32_t v, int k) { return double(scene.positions[3 * size_t(v) + size_t(k)]) - centre_[k]; };
  for (size_t t = 0; t < scene.triangleCount(); ++t) {
    const uint32_t* f = &scene.triangles[3 * t];
    double c[3];
    for (int k = 0; k < 3; ++k) {
      c[k] = (rel(f[0], k) + rel(f[1], k) + rel(f[2], k)) / 3.0;
      for (int i = 0; i < 3; ++i) ring[5 * f[i] + size_t(k)] += c[k];
    }
    for (int i = 0; i < 3; ++i) {
      ring[5 * f[i] + 3] += 1.0;
      ring[5 * f[i] + 4] += length(Vec3(c[0] - rel(f[i], 0), c[1] - rel(f[i], 1), c[2] - rel(f[i], 2)));
    }
  }
  for (size_t v = 0; v < nv; ++v) {
    const Vec3 p(rel(uint32_t(v), 0), rel(uint32_t(v), 1), rel(uint32_t(v), 2));
    Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
    Vec3 o = p + n * offset_;
    if (ring[5 * v + 3] > 0) {
      Vec3 d = Vec3(ring[5 * v], ring[5 * v + 1], ring[5 * v + 2]) / ring[5 * v + 3] - p;
      d = d - n * dot(d, n);
      const double size = ring[5 * v + 4] / ring[5 * v + 3];
      if (dot(d, d) > 1e-12 * size * size) o += normalize(d) * offset_;
    }
    origins_[3 * v] = o.x;
    origins_[3 * v + 1] = o.y;
    origins_[3 * v + 2] = o.z;
  }
  scene_ = rtcNewScene(device);
  if (!scene_) fail(PPRT_ERROR_EMBREE, "rtcNewScene failed");
  rtcSetSceneBuildQuality(scene_, quality);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices_.data(), 0,
                             3 * sizeof(float), nv);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, scene.triangles.data(), 0,
                             3 * sizeof(uint32_t), scene.triangleCount());
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene_, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene_);
  RTCError err = rtcGetDeviceError(device);
  if (err != RTC_ERROR_NONE) fail(PPRT_ERROR_EMBREE, "Embree scene build failed (error " + std::to_string(int(err)) + ")");
}

SceneBvh::~SceneBvh() {
  if (scene_) rtcReleaseScene(scene_);
}

namespace {

// The candidates a near-field point query hands over: every triangle of a leaf whose box meets the
// ball (~40 per vertex on the bunny), evaluated afterwards in one branch-free pass.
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
// Float and branch-free (the double, branchy version per triangle was ~80% of the near fields'
// 42 ms); its rounding, ~1e-6, is far below the 1e-3 margin computeNearField adds, and each case
// float could not decide (the origin on a corner or within ~1e-3 of an edge's line) gives 1.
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
    // The radius: the vertex's longest edge (bunny, level 3: 12% less trace time for 89 ms of one
    // thread to find the near fields, in the double evaluation; twice the edge saved 14% for 238 ms,
    // 0.7 times 9% for 69).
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
    // index triple and three scattered positions: ~30% less time).
    // Built by the same threads, each a share, before any query (a serial build with a zeroed
    // vector was ~5 ms of one core while the other idled).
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

const std::vector<SceneBvh::TriangleRecord>& SceneBvh::triangleRecords(const SceneData& scene) const {
  std::call_once(triangleRecordsOnce_, [&] {
    triangleRecords_.resize(scene.triangleCount());
    for (size_t t = 0; t < triangleRecords_.size(); ++t)
      for (int k = 0; k < 3; ++k) {
        const uint32_t v = scene.triangles[3 * t + size_t(k)];
        triangleRecords_[t].vertex[k] = v;
        for (int c = 0; c < 3; ++c) triangleRecords_[t].normal[3 * k + c] = scene.normals[3 * size_t(v) + size_t(c)];
      }
  });
  return triangleRecords_;
}

size_t Visibility::bytes() const {
  return rowStart.size() * sizeof(uint64_t) + entries.size() * sizeof(OccludedEntry) +
         occludedMask.size() * sizeof(uint32_t) + straddleCells.size() * 4 + straddleStart.size() * 4 +
         A.rowVertex.size() * 4 + A.rowPtr.size() * 4 +
         A.cols.size() * 4 + A.vals.size() * 4;
}

namespace {

// Each worker produces one VisibilityBlock per 64 vertices; blocks are joined in order, so the result
// does not depend on the number of threads or the schedule.
using Block = VisibilityBlock;

constexpr size_t kBlockVertices = 64;
const double kSinHorizonLift = std::sin(kHorizonLift);  // traceDirection moves samples below this

// std::allocator, but resize() leaves new elements of trivial types uninitialised: the pending-ray
// list is grown by a vertex's bound, written through a pointer and cut back (push_back's
// bookkeeping was the trace's hottest line of its own code at level 3, ~15% of its samples over
// all its vectors; this list is the busiest).
template <typename T>
struct UninitAllocator : std::allocator<T> {
  template <typename U>
  struct rebind {
    using other = UninitAllocator<U>;
  };
  UninitAllocator() = default;
  template <typename U>
  UninitAllocator(const UninitAllocator<U>&) noexcept {}
  template <typename U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

// An occluded cell of one vertex, and where the cell lies relative to its horizon.
struct CellHit {
  uint32_t cell, prim;
  float u, v;
  Horizon side;
};

// A level's cells by face coordinates, for classifyCells: the faces' directions c0 + a ca + b cb
// (faceDirection), and each cell's lower corner (a0, b0) by its index within its face (Morton).
struct FaceGrid {
  Vec3 c0[6], ca[6], cb[6];
  std::vector<float> a0, b0;
  float side = 2.0f;  // a cell's side in face coordinates
  explicit FaceGrid(int level) {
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
};

// Classifies every cell of a level against the horizon of n: cls[j] = the Horizon of cell j. Over a
// face, n . w = alpha + beta a + gamma b for w = c0 + a ca + b cb, linear with the sign of the
// normalised direction's dot product, so over a cell (a rectangle of the face) its extremes lie at
// corners. A cell whose extremes clear the margin is above, below or across, decided in float,
// branch-free, for the whole face at once (the vertex-by-vertex walk down a cell quadtree it
// replaces was branch-bound: ~34 of 52 ms of classification per trace thread at level 3). A cell with a
// corner within the margin gets horizonClass, which decides from the stored corners in double. So
// every cell gets the class horizonClass gives it (float rounding here is ~1e-6, far below the
// margin).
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

}  // namespace

Visibility computeVisibility(const SceneData& scene, const SceneBvh& bvh, const VisibilityOptions& options) {
  Timer timer;
  const CellLevel& cl = cellLevel(options.level);
  const Visibility* prev = options.previous;
  if (prev && (prev->level != options.level - 1 || prev->rowStart.size() != scene.vertexCount() + 1))
    fail(PPRT_ERROR_INVALID_OPERATION, "visibility reuse needs the previous level of the same scene");

  const size_t nv = scene.vertexCount();
  const int64_t cells = cl.count;
  Visibility vis;
  vis.level = options.level;
  vis.cells = cells;
  vis.wordsPerRow = uint32_t((cells + 31) / 32);
  vis.occludedMask.assign(nv * vis.wordsPerRow, 0u);

  const size_t nblocks = (nv + kBlockVertices - 1) / kBlockVertices;
  std::vector<Block> blocks(nblocks);
  std::atomic<size_t> nextBlock{0};
  std::atomic<int64_t> verticesDone{0};
  std::atomic<bool> cancelled{false};
  const float* nrm = scene.normals.data();
  using TriangleRecord = SceneBvh::TriangleRecord;
  const std::vector<TriangleRecord>& triRecords = bvh.triangleRecords(scene);
  const bool keepEntries = options.keepEntries;
  // Per parent cell, its child that keeps the parent's sample (the one ray a level reuses per
  // parent; cellLevel builds the samples nested, so each parent has exactly one).
  std::vector<uint32_t> reusedChild;
  if (prev) {
    reusedChild.assign(size_t(cells / 4), UINT32_MAX);
    for (int64_t j = 0; j < cells; ++j)
      if (!cl.isNewSample(j)) {
        if (reusedChild[size_t(j / 4)] != UINT32_MAX) fail(PPRT_ERROR_INVALID_OPERATION, "cell level: two reused samples in one parent");
        reusedChild[size_t(j / 4)] = uint32_t(j);
      }
    for (uint32_t c : reusedChild)
      if (c == UINT32_MAX) fail(PPRT_ERROR_INVALID_OPERATION, "cell level: a parent without a reused sample");
  }
  const int hitPacketMin = prev ? options.closestHitParentMin : options.closestHitPacketMin;
  // Near fields are found for every vertex at once: not for a cluster task's part of the mesh.
  const bool wholeMesh = options.vertexBegin == 0 && options.vertexEnd >= nv;
  const bool nearField = options.nearField && options.level > 0 && wholeMesh;
  if (nearField) bvh.prepareNearFields(scene, std::max(1, options.threads));
  // spatialBlocks: the blocks take the vertices in the scene's spatial order, and the join puts the
  // rows back in vertex order (see VisibilityOptions).
  const uint32_t* blockOrder =
      options.spatialBlocks && wholeMesh && scene.spatialOrder.size() == nv ? scene.spatialOrder.data() : nullptr;
  auto vertexAt = [blockOrder](size_t i) { return blockOrder ? size_t(blockOrder[i]) : i; };

  auto workBody = [&]() {
    RTCIntersectContext ctx;
    std::vector<std::pair<uint32_t, float>> pairs;
    const FaceGrid grid(options.level);
    std::vector<uint8_t> cls(static_cast<size_t>(cells)), parentBlocked(static_cast<size_t>(cells / 4) + 1, 0);
    std::vector<uint32_t> straddleScratch(static_cast<size_t>(cells));
    // Per block: the rays to trace and the hits, each in (vertex, cell) order; vertex = index in the block.
    struct PendingRay {  // 8 bytes: a block's rays are written once and read once, ~28M at level 4
      uint32_t cell;
      uint8_t vertex;  // < kBlockVertices
      uint8_t side;    // a Horizon
      uint8_t parentBlocked;  // the parent cell's ray (previous level) was blocked: this one likely is
    };
    static_assert(sizeof(PendingRay) == 8, "PendingRay is 8 bytes");
    static_assert(kBlockVertices <= 256, "PendingRay::vertex is one byte");
    struct BlockHit {
      uint32_t vertex;
      CellHit hit;
    };
    struct TracedHit {
      BlockHit hit;
      double dx, dy, dz;  // the ray direction, for the back-face test
      uint32_t tri[3];    // the hit triangle's vertices, copied by the back-face pass
    };
    std::vector<PendingRay, UninitAllocator<PendingRay>> pending;
    std::vector<BlockHit> reusedHits;
    std::vector<TracedHit> tracedHits;
    // One packet for all of this thread's queries: the fields Embree only reads and that never
    // change are set once (Embree writes tfar and, for a closest-hit query, the hit).
    alignas(64) int valid[16];
    alignas(64) RTCRayHit16 hitPacket;
    RTCRay16& packet = hitPacket.ray;
    for (int l = 0; l < 16; ++l) {
      packet.mask[l] = 0xffffffffu;
      packet.flags[l] = 0;
      packet.time[l] = 0.0f;
      packet.id[l] = 0;
    }
    struct {
      double x, y, z;
    } dirs[16];  // each packet's ray directions in double, for the back-face test of its hits
    float blockOriginsF[kBlockVertices][3];
    auto normalOf = [&](size_t v) { return Vec3(nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]); };
    Vec3 blockNormals[kBlockVertices], blockOrigins[kBlockVertices];
    float blockNearRadius[kBlockVertices], blockNearSine[kBlockVertices];
    for (size_t k = 0; k < kBlockVertices; ++k) {
      blockNearRadius[k] = 0.0f;
      blockNearSine[k] = 2.0f;
    }
    // A row of A merges its (column, weight) pairs per column, each column's weights summed in the
    // order the pairs were made: a dense per-thread accumulator (no sort) for all but huge meshes,
    // where a stable sort of the pairs gives the same sums.
    const bool dense = nv <= options.denseMergeMaxVertices;
    // The row's columns are marked in a bitmap, and the bitmap's non-zero words in a second one, and
    // read back in order through both: the same sorted columns as sorting them (the sort of ~190
    // columns per row was ~2.5% of a level-4 trace's profile; scanning every word between the lowest
    // and the highest marked one, ~290 words for ~70 columns at level 3, ~3%).
    std::vector<double> rowAcc(dense ? nv : 0, 0.0);
    std::vector<uint64_t> rowSeen(dense ? (nv + 63) / 64 : 0, 0);
    std::vector<uint64_t> rowSeenWords(dense ? (rowSeen.size() + 63) / 64 : 0, 0);
    size_t seenLo = SIZE_MAX, seenHi = 0;  // the lowest and highest non-zero word of rowSeenWords
    for (;;) {
      size_t b = nextBlock.fetch_add(1);
      if (b >= nblocks || cancelled.load(std::memory_order_relaxed)) return;
      Block& blk = blocks[b];
      size_t v0 = b * kBlockVertices, v1 = std::min(nv, v0 + kBlockVertices);
      const size_t rangeBegin = options.vertexBegin, rangeEnd = std::min(nv, options.vertexEnd);
      blk.entryCount.assign(v1 - v0, 0);
      blk.straddleCount.assign(v1 - v0, 0);
      pending.clear();
      reusedHits.clear();
      tracedHits.clear();
      for (size_t i = v0; i < v1; ++i) {
        const size_t v = vertexAt(i);
        blockNormals[i - v0] = normalOf(v);
        blockOrigins[i - v0] = bvh.origin(v);
      }
      if (nearField)
        for (size_t i = v0; i < v1; ++i) {
          const size_t v = vertexAt(i);
          blockNearRadius[i - v0] = bvh.nearRadius(v);
          blockNearSine[i - v0] = bvh.nearSine(v);
        }
      // 1. Per vertex, classify the cells: below the horizon (no ray), reused from the parent
      // level, or to be traced.
      for (size_t i = v0; i < v1; ++i) {
        const size_t v = vertexAt(i);
        const Vec3 n = normalOf(v);
        if ((!scene.referenced.empty() && !scene.referenced[v]) || dot(n, n) == 0) continue;
        if (v < rangeBegin || v >= rangeEnd) continue;
        const uint32_t local = uint32_t(i - v0);
        const OccludedEntry* pe = nullptr;
        const OccludedEntry* pend = nullptr;
        if (prev) {
          pe = prev->entries.data() + prev->rowStart[v];
          pend = prev->entries.data() + prev->rowStart[v + 1];
        }
        classifyCells(cl, grid, n, cls.data());
        // Every cell in order, branch-free: each is written to the pending list and the straddle
        // list, and kept (the write pointer advanced) only when it belongs there.
        const size_t pendingBefore = pending.size();
        pending.resize(pendingBefore + size_t(cells));
        PendingRay* out = pending.data() + pendingBefore;
        uint32_t straddles = 0;
        int64_t below = 0;
        const uint8_t traceBelow = options.skipHorizon ? 0 : 1;
        if (!prev) {
          for (uint32_t j0 = 0; j0 < uint32_t(cells); j0 += 4) {  // cells: a multiple of 6 * 4^level
            const uint32_t j1 = std::min(j0 + 4, uint32_t(cells));
            uint32_t quad = 0;
            std::memcpy(&quad, cls.data() + j0, j1 - j0);
            if (quad == 0 && !traceBelow) {
              below += j1 - j0;
              continue;
            }
            for (uint32_t j = j0; j < j1; ++j) {
              const uint8_t c = cls[j];
              *out = {j, uint8_t(local), c, 0};
              out += (c != 0) | traceBelow;
              straddleScratch[straddles] = j;
              straddles += c == 1;
              below += c == 0;
            }
          }
        } else {
          // Per parent cell (previous level): whether its ray was blocked, from the vertex's entries.
          for (const OccludedEntry* e = pe; e < pend; ++e) parentBlocked[e->cell] = 1;
          for (uint32_t parent = 0; parent < uint32_t(cells / 4); ++parent) {
            // A parent wholly below the horizon (about half of them) adds nothing but its count.
            uint32_t quad;
            std::memcpy(&quad, cls.data() + 4 * size_t(parent), 4);
            if (quad == 0 && !traceBelow) {
              below += 4;
              continue;
            }
            const uint8_t blocked = parentBlocked[parent];
            const uint32_t reused = reusedChild[parent];
            for (uint32_t j = 4 * parent; j < 4 * parent + 4; ++j) {
              const uint8_t c = cls[j];
              *out = {j, uint8_t(local), c, blocked};
              out += ((c != 0) | traceBelow) & (j != reused);
              straddleScratch[straddles] = j;
              straddles += c == 1;
              below += c == 0;
            }
            // The same sample, moved the same way: the parent cell's ray is this cell's ray.
            const uint8_t c = cls[reused];
            if (c != 0 || traceBelow) {
              ++blk.raysReused;
              if (blocked) {
                while (pe->cell < parent) ++pe;
                reusedHits.push_back({local, {reused, pe->prim, pe->u, pe->v, Horizon(c)}});
              }
            }
          }
          for (const OccludedEntry* e = prev->entries.data() + prev->rowStart[v]; e < pend; ++e) parentBlocked[e->cell] = 0;
        }
        pending.resize(size_t(out - pending.data()));
        if (options.skipHorizon) blk.cellsBelowHorizon += below;
        blk.straddleCells.insert(blk.straddleCells.end(), straddleScratch.data(), straddleScratch.data() + straddles);
        blk.straddleCount[local] = straddles;
      }
      // 2. Trace the block's rays in 16-ray occlusion packets (mostly one origin, neighbouring
      // directions; at coarse levels a packet spans several vertices, so it is still full), then a
      // closest-hit query only for the blocked rays, the only ones whose hit point matters. A packet
      // whose parent rays were mostly blocked (a progressive level) is likely mostly blocked too: it
      // gets one 16-ray closest-hit query instead, ~20% less Embree time at level 4. Embree gives
      // each ray the same answer either way (checked bit for bit on the bunny and the dragon: a ray
      // is blocked exactly when it has a closest hit, whatever the packet and whether single or
      // packet query), so the result does not depend on the prediction.
      blk.raysTraced += int64_t(pending.size());
      int lastBlocked = 0;  // blocked rays of the previous packet, if it started at the same vertex
      uint32_t lastVertex = ~0u;
      for (size_t k = 0; k < v1 - v0; ++k)
        for (int c = 0; c < 3; ++c) blockOriginsF[k][c] = float(blockOrigins[k][c]);
      for (size_t i = 0; i < pending.size(); i += 16) {
        int predictedBlocked = options.level == 0 && !prev ? 16 : prev || pending[i].vertex != lastVertex ? 0 : lastBlocked;
        lastVertex = pending[i].vertex;
        const int lanes = int(std::min<size_t>(16, pending.size() - i));
        for (int l = 0; l < lanes; ++l) {
          const PendingRay& pr = pending[i + size_t(l)];
          const Vec3& n = blockNormals[pr.vertex];
          // Most samples are well above the horizon and traced as they are.
          const Vec3& sample = cl.samples[pr.cell];
          const double h = dot(sample, n);
          const bool lifted = h < kSinHorizonLift;
          const Vec3 d = lifted ? traceDirection(sample, n) : sample;
          // In the free near field: start past it (SceneBvh::prepareNearFields). Not for a level-0
          // sample, so a progressive bake, which traces those at level 0 without near fields,
          // traces every direction exactly as a one-shot bake does.
          const double elevation = lifted ? dot(d, n) : h;
          float tnear = 0.0f;
          if (elevation > double(blockNearSine[pr.vertex]) && cl.sampleRank[pr.cell] != 0) {
            tnear = blockNearRadius[pr.vertex];
            ++blk.nearFieldRays;
          }
          dirs[l] = {d.x, d.y, d.z};
          valid[l] = -1;
          const float* origin = blockOriginsF[pr.vertex];
          packet.org_x[l] = origin[0];
          packet.org_y[l] = origin[1];
          packet.org_z[l] = origin[2];
          packet.dir_x[l] = float(d.x);
          packet.dir_y[l] = float(d.y);
          packet.dir_z[l] = float(d.z);
          packet.tnear[l] = tnear;
          packet.tfar[l] = std::numeric_limits<float>::infinity();
          predictedBlocked += pr.parentBlocked;
        }
        for (int l = lanes; l < 16; ++l) {  // a partial last packet: idle lanes, any finite ray
          valid[l] = 0;
          packet.org_x[l] = packet.org_y[l] = packet.org_z[l] = 0.0f;
          packet.dir_x[l] = packet.dir_y[l] = 0.0f;
          packet.dir_z[l] = 1.0f;
          packet.tnear[l] = 0.0f;
          packet.tfar[l] = std::numeric_limits<float>::infinity();
        }
        rtcInitIntersectContext(&ctx);
        lastBlocked = 0;
        if (predictedBlocked >= hitPacketMin) {
          for (int l = 0; l < 16; ++l) {
            hitPacket.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
            hitPacket.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
          }
          rtcIntersect16(valid, bvh.handle(), &ctx, &hitPacket);
          blk.hitPacketRays += std::count(valid, valid + 16, -1);
          for (int l = 0; l < 16; ++l) {
            if (!valid[l] || hitPacket.hit.geomID[l] == RTC_INVALID_GEOMETRY_ID) continue;
            ++lastBlocked;
            const PendingRay& pr = pending[i + size_t(l)];
            tracedHits.push_back({{pr.vertex, {pr.cell, hitPacket.hit.primID[l], hitPacket.hit.u[l], hitPacket.hit.v[l], Horizon(pr.side)}},
                                  dirs[l].x,
                                  dirs[l].y,
                                  dirs[l].z,
                                  {0, 0, 0}});
          }
          continue;
        }
        rtcOccluded16(valid, bvh.handle(), &ctx, &packet);
        for (int l = 0; l < 16; ++l) {
          if (!valid[l] || packet.tfar[l] >= 0.0f) continue;  // tfar = -inf marks a blocked ray
          ++lastBlocked;
          RTCRayHit rh;
          rh.ray.org_x = packet.org_x[l];
          rh.ray.org_y = packet.org_y[l];
          rh.ray.org_z = packet.org_z[l];
          rh.ray.dir_x = packet.dir_x[l];
          rh.ray.dir_y = packet.dir_y[l];
          rh.ray.dir_z = packet.dir_z[l];
          rh.ray.tnear = packet.tnear[l];
          rh.ray.tfar = std::numeric_limits<float>::infinity();
          rh.ray.mask = 0xffffffffu;
          rh.ray.flags = 0;
          rh.ray.time = 0.0f;
          rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
          rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
          rtcInitIntersectContext(&ctx);
          rtcIntersect1(bvh.handle(), &ctx, &rh);
          if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;  // grazing disagreement: treat as open
          const PendingRay& pr = pending[i + size_t(l)];
          tracedHits.push_back({{pr.vertex, {pr.cell, rh.hit.primID, rh.hit.u, rh.hit.v, Horizon(pr.side)}},
                                dirs[l].x,
                                dirs[l].y,
                                dirs[l].z,
                                {0, 0, 0}});
        }
      }
      // 2b. One-sided surfaces, judged by the shading normal at the hit (DESIGN §1). A pass of its
      // own, so the hit triangles' records are fetched many at a time rather than one after each
      // Embree call (that wait was a quarter of this function's time).
      if (options.backFaces == BackFaceRule::Winding) {
        // The energy-conserving rule: the side by the hit triangle's winding, its geometric normal
        // (p1 - p0) x (p2 - p0) in double from the stored positions (not Embree's Ng, whose sign
        // convention is Embree's); a hit from the side it points to is a front hit.
        const float* P = scene.positions.data();
        for (size_t k = 0; k < tracedHits.size(); ++k) {
          TracedHit& th = tracedHits[k];
          CellHit& h = th.hit.hit;
          const TriangleRecord& rec = triRecords[h.prim];
          for (int c = 0; c < 3; ++c) th.tri[c] = rec.vertex[c];
          double p[3][3];
          for (int i = 0; i < 3; ++i)
            for (int c = 0; c < 3; ++c) p[i][c] = double(P[3 * size_t(rec.vertex[i]) + size_t(c)]);
          const double e1[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
          const double e2[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
          const double ng[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
          if (!(ng[0] * th.dx + ng[1] * th.dy + ng[2] * th.dz < 0)) h.prim = kBackFace;
        }
      } else {
        for (size_t k = 0; k < tracedHits.size(); ++k) {
          if (k + 8 < tracedHits.size()) __builtin_prefetch(&triRecords[tracedHits[k + 8].hit.hit.prim]);
          TracedHit& th = tracedHits[k];
          CellHit& h = th.hit.hit;
          const TriangleRecord& rec = triRecords[h.prim];
          const float* tn = rec.normal;
          for (int c = 0; c < 3; ++c) th.tri[c] = rec.vertex[c];
          const double w0 = 1.0 - h.u - h.v, w1 = double(h.u), w2 = double(h.v);
          double sn[3];
          for (int c = 0; c < 3; ++c) sn[c] = double(tn[c]) * w0 + double(tn[3 + c]) * w1 + double(tn[6 + c]) * w2;
          if (!(sn[0] * th.dx + sn[1] * th.dy + sn[2] * th.dz < 0)) h.prim = kBackFace;
        }
      }
      // 3. Per vertex: emit I (sorted by cell: the reused and traced hits are each in (vertex, cell)
      // order), the mask and the row of A.
      size_t ri = 0, ti = 0;
      for (size_t i = v0; i < v1; ++i) {
        const size_t v = vertexAt(i);
        const uint32_t local = uint32_t(i - v0);
        const Vec3 n = normalOf(v);
        uint32_t* mask = vis.occludedMask.data() + v * vis.wordsPerRow;
        uint32_t entries = 0;
        pairs.clear();
        int64_t rowPairs = 0;
        auto addPair = [&](uint32_t col, float value) {
          ++rowPairs;
          if (!dense) {
            pairs.emplace_back(col, value);
            return;
          }
          const size_t word = col >> 6, top = word >> 6;
          rowSeen[word] |= uint64_t(1) << (col & 63);
          rowSeenWords[top] |= uint64_t(1) << (word & 63);
          seenLo = std::min(seenLo, top);
          seenHi = std::max(seenHi, top);
          rowAcc[col] += value;
        };
        for (;;) {
          const bool haveReused = ri < reusedHits.size() && reusedHits[ri].vertex == local;
          const bool haveTraced = ti < tracedHits.size() && tracedHits[ti].hit.vertex == local;
          if (!haveReused && !haveTraced) break;
          const bool takeReused =
              haveReused && (!haveTraced || reusedHits[ri].hit.cell < tracedHits[ti].hit.hit.cell);
          const uint32_t* t = takeReused ? nullptr : tracedHits[ti].tri;
          const CellHit& h = takeReused ? reusedHits[ri++].hit : tracedHits[ti++].hit.hit;
          const uint32_t j = h.cell;
          mask[j >> 5] |= 1u << (j & 31);
          ++blk.occludedRays;
          ++entries;
          if (keepEntries) blk.entries.push_back(OccludedEntry{j, h.prim, h.u, h.v});
          if (h.prim == kBackFace) {
            ++blk.backFaceHits;
            continue;
          }
          // F = N . W_j for a cell wholly above the horizon; the clipped polygon otherwise.
          const double* W = &cl.vectorIrradiance[3 * size_t(j)];
          const double F = h.side == Horizon::Above ? n.x * W[0] + n.y * W[1] + n.z * W[2] : clippedCosine(cl, j, n);
          const float w = float(F / kPi);
          if (!t) t = triRecords[h.prim].vertex;
          addPair(t[0], w * (1.0f - h.u - h.v));
          addPair(t[1], w * h.u);
          addPair(t[2], w * h.v);
        }
        blk.entryCount[local] = entries;
        if (rowPairs > 0) {
          // Merge duplicates: many rays of a vertex hit the same triangles.
          blk.A.nnzBeforeMerge += rowPairs;
          blk.A.rowVertex.push_back(uint32_t(v));
          if (dense) {
            for (size_t top = seenLo; top <= seenHi; ++top) {
              for (uint64_t words = rowSeenWords[top]; words != 0; words &= words - 1) {
                const size_t word = top * 64 + size_t(__builtin_ctzll(words));
                for (uint64_t bits = rowSeen[word]; bits != 0; bits &= bits - 1) {
                  const uint32_t col = uint32_t(word * 64 + size_t(__builtin_ctzll(bits)));
                  blk.A.cols.push_back(col);
                  blk.A.vals.push_back(float(rowAcc[col]));
                  rowAcc[col] = 0.0;
                }
                rowSeen[word] = 0;
              }
              rowSeenWords[top] = 0;
            }
            seenLo = SIZE_MAX;
            seenHi = 0;
          } else {
            std::stable_sort(pairs.begin(), pairs.end(), [](const std::pair<uint32_t, float>& a,
                                                            const std::pair<uint32_t, float>& b) { return a.first < b.first; });
            for (size_t i = 0; i < pairs.size();) {
              const uint32_t col = pairs[i].first;
              double sum = 0;
              for (; i < pairs.size() && pairs[i].first == col; ++i) sum += pairs[i].second;
              blk.A.cols.push_back(col);
              blk.A.vals.push_back(float(sum));
            }
          }
          blk.A.rowPtr.push_back(uint32_t(blk.A.cols.size()));
        }
      }
      verticesDone.fetch_add(int64_t(v1 - v0));
      if (options.raysTraced) options.raysTraced->fetch_add(blk.raysTraced);
    }
  };

  // Any exception in a worker (out of memory) stops the others and is rethrown after every thread
  // has been joined: a joinable thread left behind would abort the process.
  std::mutex errorLock;
  std::exception_ptr error;
  auto keep = [&](std::exception_ptr e) {
    std::lock_guard<std::mutex> g(errorLock);
    if (!error) error = e;
    cancelled = true;
  };
  auto work = [&]() {
    try {
      workBody();
    } catch (...) {
      keep(std::current_exception());
    }
  };
  int nthreads = std::max(1, options.threads);
  std::vector<std::thread> pool;
  for (int t = 1; t < nthreads; ++t) pool.emplace_back(work);
  if (options.progress) {
    // The calling thread reports progress while the pool traces, every 20 ms, and is woken as soon
    // as the last worker finishes (a plain sleep would add up to 20 ms to every level).
    std::mutex doneLock;
    std::condition_variable doneSignal;
    bool finished = false;
    std::thread last([&] {
      work();
      std::lock_guard<std::mutex> g(doneLock);
      finished = true;
      doneSignal.notify_one();
    });
    for (;;) {
      {
        std::unique_lock<std::mutex> g(doneLock);
        if (finished) break;
      }
      bool keepGoing = false;
      try {
        keepGoing = options.progress(verticesDone.load(), int64_t(nv));
      } catch (...) {
        keep(std::current_exception());
      }
      if (!keepGoing) {
        cancelled = true;
        break;
      }
      std::unique_lock<std::mutex> g(doneLock);
      doneSignal.wait_for(g, std::chrono::milliseconds(20), [&] { return finished; });
    }
    last.join();
  } else {
    work();
  }
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  if (cancelled) fail(PPRT_ERROR_CANCELLED, "bake cancelled during ray tracing");
  if (options.progress) options.progress(int64_t(nv), int64_t(nv));
  vis.traceMs = timer.ms();

  // Join the blocks in vertex order.
  Timer mergeTimer;
  joinBlocks(vis, nv, blocks.size(), [&blocks](size_t i) -> VisibilityBlock& { return blocks[i]; }, options.releaseMemory,
             blockOrder);
  blocks.clear();
  blocks.shrink_to_fit();
  vis.mergeMs = mergeTimer.ms();
  return vis;
}

void joinBlocks(Visibility& vis, size_t nv, size_t count, const std::function<VisibilityBlock&(size_t)>& block,
                bool releaseMemory, const uint32_t* order) {
  size_t totalEntries = 0, totalRows = 0, totalNnz = 0, totalStraddle = 0, totalMask = 0;
  bool masks = count > 0;
  for (size_t i = 0; i < count; ++i) {
    const VisibilityBlock& b = block(i);
    totalEntries += b.entries.size();
    totalRows += b.A.rows();
    totalNnz += b.A.nnz();
    totalStraddle += b.straddleCells.size();
    totalMask += b.mask.size();
    masks = masks && b.mask.size() == b.entryCount.size() * vis.wordsPerRow;
  }
  if (totalNnz >= 0xffffffffull) fail(PPRT_ERROR_OUT_OF_MEMORY, "IR operator exceeds 2^32 non-zeros; use a lower level");
  if (order && masks) fail(PPRT_ERROR_INVALID_OPERATION, "visibility blocks in an order carry no masks");
  // The vertex at position p of the blocks' concatenation.
  auto vertexAt = [order](size_t p) { return order ? size_t(order[p]) : p; };
  vis.rowStart.assign(nv + 1, 0);
  vis.straddleStart.assign(nv + 1, 0);
  size_t positions = 0;
  std::vector<size_t> blockStart(count);  // each block's first position
  for (size_t k = 0; k < count; ++k) {
    VisibilityBlock& b = block(k);
    blockStart[k] = positions;
    if (positions + b.entryCount.size() > nv) fail(PPRT_ERROR_INVALID_OPERATION, "visibility blocks cover more than the vertices");
    for (size_t i = 0; i < b.entryCount.size(); ++i, ++positions) {
      const size_t v = vertexAt(positions);
      vis.rowStart[v + 1] = b.entryCount[i];
      vis.straddleStart[v + 1] = b.straddleCount[i];
    }
    vis.A.nnzBeforeMerge += b.A.nnzBeforeMerge;
    vis.raysTraced += b.raysTraced;
    vis.raysReused += b.raysReused;
    vis.cellsBelowHorizon += b.cellsBelowHorizon;
    vis.occludedRays += b.occludedRays;
    vis.backFaceHits += b.backFaceHits;
    vis.hitPacketRays += b.hitPacketRays;
    vis.nearFieldRays += b.nearFieldRays;
  }
  for (size_t v = 0; v < nv; ++v) {
    vis.rowStart[v + 1] += vis.rowStart[v];
    vis.straddleStart[v + 1] += vis.straddleStart[v];
  }
  // In an order, A's rows go back to vertex order: each vertex's row and where it starts.
  std::vector<uint32_t> rowOfVertex;
  if (order) {
    std::vector<uint32_t> rowLength(nv, UINT32_MAX);
    for (size_t k = 0; k < count; ++k) {
      const SparseRows& a = block(k).A;
      for (size_t r = 0; r < a.rows(); ++r) rowLength[a.rowVertex[r]] = a.rowPtr[r + 1] - a.rowPtr[r];
    }
    rowOfVertex.assign(nv, UINT32_MAX);
    vis.A.rowVertex.reserve(totalRows);
    vis.A.rowPtr.assign(1, 0);
    vis.A.rowPtr.reserve(totalRows + 1);
    for (size_t v = 0; v < nv; ++v) {
      if (rowLength[v] == UINT32_MAX) continue;
      rowOfVertex[v] = uint32_t(vis.A.rowVertex.size());
      vis.A.rowVertex.push_back(uint32_t(v));
      vis.A.rowPtr.push_back(vis.A.rowPtr.back() + rowLength[v]);
    }
  }
  // The copies, four arrays taken by two threads, largest first (the join was one core's work while
  // the other idled; two fixed halves left one waiting ~6 ms at level 3): I's entries (and the
  // masks), A's columns (with its row starts), A's values, the straddle lists. Each hands back
  // what it copied as it goes (malloc keeps small freed blocks for reuse; every 16 MiB is returned).
  // In an order, each vertex's piece is copied to where its row starts.
  auto released = [releaseMemory](size_t& freed, size_t bytes) {
    freed += bytes;
    if (releaseMemory && freed > (size_t(16) << 20)) {
      releaseFreedMemory();
      freed = 0;
    }
  };
  // Copies block k's per-vertex pieces of src (sizes[i] for its i-th vertex) to dst at start[vertex].
  auto scatter = [&](size_t k, const auto* src, auto* dst, const std::vector<uint32_t>& sizes,
                     const auto& start) {
    size_t offset = 0;
    for (size_t i = 0; i < sizes.size(); ++i) {
      const size_t v = vertexAt(blockStart[k] + i);
      std::copy(src + offset, src + offset + sizes[i], dst + start[v]);
      offset += sizes[i];
    }
  };
  auto copyEntries = [&] {
    size_t freed = 0;
    if (order) {
      vis.entries.resize(totalEntries);
    } else {
      vis.entries.reserve(totalEntries);
      if (masks) vis.occludedMask.reserve(totalMask);
    }
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order) {
        // A level whose I nothing reuses counts its entries without storing them (keepEntries).
        if (!b.entries.empty()) scatter(k, b.entries.data(), vis.entries.data(), b.entryCount, vis.rowStart);
      } else {
        vis.entries.insert(vis.entries.end(), b.entries.begin(), b.entries.end());
        if (masks) vis.occludedMask.insert(vis.occludedMask.end(), b.mask.begin(), b.mask.end());
      }
      const size_t bytes = b.entries.size() * sizeof(OccludedEntry) + b.mask.size() * 4;
      std::vector<OccludedEntry>().swap(b.entries);
      std::vector<uint32_t>().swap(b.mask);
      released(freed, bytes);
    }
  };
  auto copyStraddles = [&] {
    size_t freed = 0;
    if (order)
      vis.straddleCells.resize(totalStraddle);
    else
      vis.straddleCells.reserve(totalStraddle);
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order)
        scatter(k, b.straddleCells.data(), vis.straddleCells.data(), b.straddleCount, vis.straddleStart);
      else
        vis.straddleCells.insert(vis.straddleCells.end(), b.straddleCells.begin(), b.straddleCells.end());
      const size_t bytes = b.straddleCells.size() * 4;
      std::vector<uint32_t>().swap(b.straddleCells);
      released(freed, bytes);
    }
  };
  // A's rows of block k (columns or values) to their vertices' rows.
  auto scatterRows = [&](const SparseRows& a, const auto* src, auto* dst) {
    for (size_t r = 0; r < a.rows(); ++r)
      std::copy(src + a.rowPtr[r], src + a.rowPtr[r + 1], dst + vis.A.rowPtr[rowOfVertex[a.rowVertex[r]]]);
  };
  auto copyColumns = [&] {
    size_t freed = 0;
    if (order) {
      vis.A.cols.resize(totalNnz);
    } else {
      vis.A.rowVertex.reserve(totalRows);
      vis.A.rowPtr.reserve(totalRows + 1);
      vis.A.cols.reserve(totalNnz);
      if (vis.A.rowPtr.empty()) vis.A.rowPtr.push_back(0);
    }
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order) {
        scatterRows(b.A, b.A.cols.data(), vis.A.cols.data());
      } else {
        const uint32_t base = uint32_t(vis.A.cols.size());
        vis.A.rowVertex.insert(vis.A.rowVertex.end(), b.A.rowVertex.begin(), b.A.rowVertex.end());
        for (size_t r = 1; r < b.A.rowPtr.size(); ++r) vis.A.rowPtr.push_back(base + b.A.rowPtr[r]);
        vis.A.cols.insert(vis.A.cols.end(), b.A.cols.begin(), b.A.cols.end());
      }
      const size_t bytes = b.A.cols.size() * 4;
      std::vector<uint32_t>().swap(b.A.cols);
      released(freed, bytes);
    }
  };
  auto copyValues = [&] {
    size_t freed = 0;
    if (order)
      vis.A.vals.resize(totalNnz);
    else
      vis.A.vals.reserve(totalNnz);
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order)
        scatterRows(b.A, b.A.vals.data(), vis.A.vals.data());
      else
        vis.A.vals.insert(vis.A.vals.end(), b.A.vals.begin(), b.A.vals.end());
      const size_t bytes = b.A.vals.size() * 4;
      std::vector<float>().swap(b.A.vals);
      released(freed, bytes);
    }
  };
  const std::function<void()> tasks[] = {copyEntries, copyColumns, copyValues, copyStraddles};
  std::atomic<size_t> nextTask{0};
  std::mutex errorLock;
  std::exception_ptr error;
  auto worker = [&] {
    for (size_t t; (t = nextTask.fetch_add(1)) < 4;) {
      try {
        tasks[t]();
      } catch (...) {
        std::lock_guard<std::mutex> g(errorLock);
        if (!error) error = std::current_exception();
      }
    }
  };
  std::thread helper(worker);
  worker();
  helper.join();
  if (error) std::rethrow_exception(error);
  // Every block's rows (their vertices and starts) are read by both A copies: released at the end.
  for (size_t k = 0; k < count; ++k) block(k) = VisibilityBlock();
  if (releaseMemory) releaseFreedMemory();
  vis.rowsWithOcclusion = 0;
  for (size_t i = 0; i < nv; ++i)
    if (vis.rowStart[i + 1] > vis.rowStart[i]) ++vis.rowsWithOcclusion;
}

Visibility mergeVisibility(std::vector<Visibility>& parts) {
  if (parts.empty()) fail(PPRT_ERROR_INVALID_ARGUMENT, "mergeVisibility: no parts");
  const size_t nv = parts[0].rowStart.size() - 1;
  Visibility out;
  out.level = parts[0].level;
  out.cells = parts[0].cells;
  out.wordsPerRow = parts[0].wordsPerRow;
  out.occludedMask.assign(nv * out.wordsPerRow, 0u);
  out.rowStart.assign(nv + 1, 0);
  out.straddleStart.assign(nv + 1, 0);
  // Owner of each vertex: the part whose row is non-empty (or whose straddle/mask says so).
  std::vector<int> owner(nv, -1);
  for (size_t p = 0; p < parts.size(); ++p) {
    const Visibility& v = parts[p];
    if (v.level != out.level || v.rowStart.size() != nv + 1)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "mergeVisibility: parts of different levels or scenes");
    for (size_t i = 0; i < nv; ++i)
      if (v.rowStart[i + 1] > v.rowStart[i] || v.straddleStart[i + 1] > v.straddleStart[i]) owner[i] = int(p);
  }
  std::vector<size_t> aCursor(parts.size(), 0);
  for (size_t i = 0; i < nv; ++i) {
    out.rowStart[i + 1] = out.rowStart[i];
    out.straddleStart[i + 1] = out.straddleStart[i];
    if (owner[i] < 0) continue;
    const Visibility& v = parts[size_t(owner[i])];
    out.entries.insert(out.entries.end(), v.entries.begin() + long(v.rowStart[i]), v.entries.begin() + long(v.rowStart[i + 1]));
    out.rowStart[i + 1] = out.entries.size();
    out.straddleCells.insert(out.straddleCells.end(), v.straddleCells.begin() + v.straddleStart[i],
                             v.straddleCells.begin() + v.straddleStart[i + 1]);
    out.straddleStart[i + 1] = uint32_t(out.straddleCells.size());
    std::copy(v.occludedMask.begin() + long(i * out.wordsPerRow), v.occludedMask.begin() + long((i + 1) * out.wordsPerRow),
              out.occludedMask.begin() + long(i * out.wordsPerRow));
  }
  // A rows are sorted by vertex in every part: merge them in vertex order.
  for (;;) {
    int best = -1;
    for (size_t p = 0; p < parts.size(); ++p)
      if (aCursor[p] < parts[p].A.rows() &&
          (best < 0 || parts[p].A.rowVertex[aCursor[p]] < parts[size_t(best)].A.rowVertex[aCursor[size_t(best)]]))
        best = int(p);
    if (best < 0) break;
    const SparseRows& a = parts[size_t(best)].A;
    size_t r = aCursor[size_t(best)]++;
    out.A.rowVertex.push_back(a.rowVertex[r]);
    out.A.cols.insert(out.A.cols.end(), a.cols.begin() + a.rowPtr[r], a.cols.begin() + a.rowPtr[r + 1]);
    out.A.vals.insert(out.A.vals.end(), a.vals.begin() + a.rowPtr[r], a.vals.begin() + a.rowPtr[r + 1]);
    out.A.rowPtr.push_back(uint32_t(out.A.cols.size()));
  }
  for (auto& p : parts) {
    out.A.nnzBeforeMerge += p.A.nnzBeforeMerge;
    out.raysTraced += p.raysTraced;
    out.raysReused += p.raysReused;
    out.cellsBelowHorizon += p.cellsBelowHorizon;
    out.occludedRays += p.occludedRays;
    out.backFaceHits += p.backFaceHits;
    out.hitPacketRays += p.hitPacketRays;
    out.nearFieldRays += p.nearFieldRays;
    out.traceMs = std::max(out.traceMs, p.traceMs);
  }
  for (size_t i = 0; i < nv; ++i)
    if (out.rowStart[i + 1] > out.rowStart[i]) ++out.rowsWithOcclusion;
  return out;
}

} // namespace pprt
