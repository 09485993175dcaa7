// Interreflection against closed forms (issue 18, item 4): a spherical cavity under a constant sky,
// a white furnace under both back-face rules, and the IR operator A against an independent
// brute-force form factor, reciprocity, closed-form room form factors and rotation invariance.
// Every tolerance below comes from the measured convergence stated next to it (Release, PoCL CPU).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <random>

#include "pprt/pprt.h"
#include "sphere/cells.h"
#include "engine_device.h"
#include "support.h"
#include "transport/bake.h"
#include "device/cl_device.h"
#include "visibility/visibility.h"
#include "api_util.h"
#include "tools/reference.h"

using namespace pprt;
using pprt_test::Mesh;

namespace {

std::shared_ptr<ClDevice> testDevice() { return pprt_test::engineDevice(); }

BakeResult bakeScene(const SceneData& s, int level, int bounces, bool adaptive, double threshold,
                     BackFaceRule rule = BackFaceRule::Shading) {
  BakeOptions o;
  o.level = level;
  o.bounces = bounces;
  o.adaptive = adaptive;
  o.threshold = threshold;
  o.threads = 2;
  o.backFaces = rule;
  return runBake(testDevice(), std::make_shared<SceneData>(s), o, {});
}

std::vector<float> constantLight(int level, float value) { return std::vector<float>(size_t(3 * cellCount(level)), value); }

Vec3 position(const Mesh& m, uint32_t v) { return Vec3(m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]); }

// The inside of an icosphere with the triangles whose centroid lies within capDegrees of +Y removed,
// wound inward. removedFraction: removed flat area / total flat area.
Mesh cavity(int subdivisions, double capDegrees, double* removedFraction) {
  Mesh ball = pprt_test::icosphere(subdivisions, 1.0);
  Mesh m;
  m.positions = ball.positions;
  double removed = 0, total = 0;
  const double cosCap = std::cos(capDegrees * kPi / 180.0);
  for (size_t t = 0; t < ball.triangles.size(); t += 3) {
    const Vec3 p0 = position(ball, ball.triangles[t]), p1 = position(ball, ball.triangles[t + 1]),
               p2 = position(ball, ball.triangles[t + 2]);
    const double area = 0.5 * length(cross(p1 - p0, p2 - p0));
    total += area;
    const Vec3 c = (p0 + p1 + p2) / 3.0;
    if (c.y / length(c) > cosCap) {
      removed += area;
      continue;
    }
    m.triangles.insert(m.triangles.end(), {ball.triangles[t], ball.triangles[t + 2], ball.triangles[t + 1]});
  }
  *removedFraction = removed / total;
  return m;
}

struct Stats {
  double mean = 0, worst = 0, rms = 0, minimum = 1e300, maximum = -1e300;
};
Stats relativeErrors(const std::vector<float>& rgb, const SceneData& s, double exact) {
  Stats st;
  size_t n = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    if (!s.referenced.empty() && !s.referenced[v]) continue;
    const double e = double(rgb[3 * v]) / exact - 1.0;
    st.mean += e;
    st.rms += e * e;
    st.worst = std::max(st.worst, std::fabs(e));
    st.minimum = std::min(st.minimum, e);
    st.maximum = std::max(st.maximum, e);
    ++n;
  }
  st.mean /= double(n);
  st.rms = std::sqrt(st.rms / double(n));
  return st;
}

}  // namespace

// ---- independent geometry for the form-factor checks (no Embree, no pprt visibility code) --------

namespace {

struct Hit {
  bool hit = false;
  uint32_t prim = 0;
  double t = 0, u = 0, v = 0;
};

// Nearest hit of the ray o + t d (t > 0) over every triangle, Moller-Trumbore in double; u, v as
// Embree's (hit = (1-u-v) p0 + u p1 + v p2).
Hit intersectAll(const SceneData& s, const Vec3& o, const Vec3& d) {
  Hit best;
  best.t = 1e300;
  const float* P = s.positions.data();
  for (size_t t = 0; t < s.triangleCount(); ++t) {
    const uint32_t* f = &s.triangles[3 * t];
    const Vec3 p0(P[3 * f[0]], P[3 * f[0] + 1], P[3 * f[0] + 2]), p1(P[3 * f[1]], P[3 * f[1] + 1], P[3 * f[1] + 2]),
        p2(P[3 * f[2]], P[3 * f[2] + 1], P[3 * f[2] + 2]);
    const Vec3 e1 = p1 - p0, e2 = p2 - p0, q = cross(d, e2);
    const double det = dot(e1, q);
    if (std::fabs(det) < 1e-300) continue;
    const double inv = 1.0 / det;
    const Vec3 r = o - p0;
    const double u = dot(r, q) * inv;
    if (u < 0 || u > 1) continue;
    const Vec3 qq = cross(r, e1);
    const double v = dot(d, qq) * inv;
    if (v < 0 || u + v > 1) continue;
    const double tt = dot(e2, qq) * inv;
    if (tt > 0 && tt < best.t) {
      best = {true, uint32_t(t), tt, u, v};
    }
  }
  return best;
}

Vec3 vertexNormal(const SceneData& s, uint32_t v) { return Vec3(s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]); }

// The side test of either rule at a hit (true: the hit reflects).
bool frontHit(const SceneData& s, const Hit& h, const Vec3& d, BackFaceRule rule) {
  const uint32_t* f = &s.triangles[3 * size_t(h.prim)];
  if (rule == BackFaceRule::Winding) {
    const float* P = s.positions.data();
    const Vec3 p0(P[3 * f[0]], P[3 * f[0] + 1], P[3 * f[0] + 2]), p1(P[3 * f[1]], P[3 * f[1] + 1], P[3 * f[1] + 2]),
        p2(P[3 * f[2]], P[3 * f[2] + 1], P[3 * f[2] + 2]);
    return dot(cross(p1 - p0, p2 - p0), d) < 0;
  }
  const Vec3 sn = vertexNormal(s, f[0]) * (1 - h.u - h.v) + vertexNormal(s, f[1]) * h.u + vertexNormal(s, f[2]) * h.v;
  return dot(sn, d) < 0;
}

// Dense A (V x V, row-major) from the engine's sparse rows.
std::vector<double> denseA(const SparseRows& A, size_t nv) {
  std::vector<double> out(nv * nv, 0.0);
  for (size_t r = 0; r < A.rows(); ++r)
    for (uint32_t e = A.rowPtr[r]; e < A.rowPtr[r + 1]; ++e) out[size_t(A.rowVertex[r]) * nv + A.cols[e]] += A.vals[e];
  return out;
}

// Adds the hit's F/pi-weighted barycentrics to row v of a dense A.
void addHit(const SceneData& s, const Hit& h, double w, std::vector<double>& a, size_t v) {
  const size_t nv = s.vertexCount();
  const uint32_t* f = &s.triangles[3 * size_t(h.prim)];
  a[v * nv + f[0]] += w * (1 - h.u - h.v);
  a[v * nv + f[1]] += w * h.u;
  a[v * nv + f[2]] += w * h.v;
}

// (a) The engine's estimator, recomputed: one ray per cell above the horizon through the direction
// the engine traces (the cell's sample, lifted near the horizon), from the engine's ray origin,
// weight F(N, j)/pi times the hit's barycentrics, front hits only.
std::vector<double> bruteEstimatorA(const SceneData& s, const SceneBvh& bvh, int level, BackFaceRule rule) {
  const CellLevel& cl = cellLevel(level);
  const size_t nv = s.vertexCount();
  std::vector<double> a(nv * nv, 0.0);
  for (size_t v = 0; v < nv; ++v) {
    const Vec3 n = vertexNormal(s, uint32_t(v));
    const Vec3 o = bvh.origin(v) + bvh.centre();
    for (int64_t j = 0; j < cl.count; ++j) {
      if (horizonClass(cl, j, n) == Horizon::Below) continue;
      const Vec3 d = traceDirection(cl.samples[size_t(j)], n);
      const Hit h = intersectAll(s, o, d);
      if (!h.hit || !frontHit(s, h, d, rule)) continue;
      addHit(s, h, clippedCosine(cl, j, n) / kPi, a, v);
    }
  }
  return a;
}

// (b) The true operator: (1/pi) integral over the hemisphere of cos * barycentrics of the front hit,
// by m x m jittered samples on each cube face (dw = da db / |d|^3), no cells at all.
std::vector<double> bruteTrueA(const SceneData& s, const SceneBvh& bvh, int m, uint32_t seed, BackFaceRule rule) {
  const size_t nv = s.vertexCount();
  std::vector<double> a(nv * nv, 0.0);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double side = 2.0 / m;
  for (size_t v = 0; v < nv; ++v) {
    const Vec3 n = vertexNormal(s, uint32_t(v));
    const Vec3 o = bvh.origin(v) + bvh.centre();
    for (int face = 0; face < 6; ++face)
      for (int i = 0; i < m; ++i)
        for (int k = 0; k < m; ++k) {
          const double ua = -1 + side * (i + uni(rng)), ub = -1 + side * (k + uni(rng));
          const Vec3 raw = faceDirection(face, ua, ub);
          const double len = length(raw);
          const Vec3 d = raw / len;
          const double c = dot(n, d);
          if (c <= 0) continue;
          const Hit h = intersectAll(s, o, d);
          if (!h.hit || !frontHit(s, h, d, rule)) continue;
          addHit(s, h, c * side * side / (len * len * len) / kPi, a, v);
        }
  }
  return a;
}

Mesh rotate(Mesh m, const double R[3][3]) {
  for (size_t i = 0; i < m.positions.size(); i += 3) {
    const double p[3] = {m.positions[i], m.positions[i + 1], m.positions[i + 2]};
    for (int r = 0; r < 3; ++r) m.positions[i + size_t(r)] = float(R[r][0] * p[0] + R[r][1] * p[1] + R[r][2] * p[2]);
  }
  return m;
}

// A lat-long map of a radiance function (texel centres' directions from the layout's own mapping).
EnvironmentMap mapOf(const std::function<double(const Vec3&)>& L, int width) {
  EnvironmentMap env;
  env.layout = EnvLayout::LatLong;
  env.width = width;
  env.height = width / 2;
  env.path = "function";
  env.rgb.resize(size_t(3) * size_t(env.width) * size_t(env.height));
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      const double l = L(normalize(environmentPixelDirection(env, x, y)));
      float* p = &env.rgb[(size_t(y) * size_t(env.width) + size_t(x)) * 3];
      p[0] = p[1] = p[2] = float(l);
    }
  return env;
}

// Howell's catalogue: two directly opposed parallel rectangles a x b at distance c (C-11), and two
// perpendicular rectangles sharing an edge of length l, from the one of width w to the one of
// height h (C-14).
double ffParallel(double a, double b, double c) {
  const double X = a / c, Y = b / c;
  const double x1 = std::sqrt(1 + X * X), y1 = std::sqrt(1 + Y * Y);
  return 2 / (kPi * X * Y) *
         (std::log(std::sqrt((1 + X * X) * (1 + Y * Y) / (1 + X * X + Y * Y))) + X * y1 * std::atan(X / y1) +
          Y * x1 * std::atan(Y / x1) - X * std::atan(X) - Y * std::atan(Y));
}
double ffPerpendicular(double l, double w, double h) {
  const double W = w / l, H = h / l, W2 = W * W, H2 = H * H, S = std::sqrt(H2 + W2);
  const double logTerm = std::log((1 + W2) * (1 + H2) / (1 + W2 + H2)) +
                         W2 * std::log(W2 * (1 + W2 + H2) / ((1 + W2) * (W2 + H2))) +
                         H2 * std::log(H2 * (1 + H2 + W2) / ((1 + H2) * (H2 + W2)));
  return 1 / (kPi * W) * (W * std::atan(1 / W) + H * std::atan(1 / H) - S * std::atan(1 / S) + 0.25 * logTerm);
}


}  // namespace

// ---- 1. spherical cavity ------------------------------------------------------------------------
//
// The inside of a unit sphere, a cap of half-angle C removed, normals inward, under a constant sky
// L = 1. Every point of a sphere sees every area element dA of it with the form factor
// dA / (4 pi R^2), so the radiance is uniform: B0 = rho f, and bounce k adds B0 (rho (1 - f))^k.
// f is the mesh's removed flat area over its total flat area, not (1 - cos C) / 2: the cap is cut
// triangle by triangle, so its rim is jagged and the removed area differs from the cap's by a ring
// of triangles (icosphere 3, C = 30 deg: f = 0.06974 against 0.06699, 4%), while the area ratio of
// the faceted surfaces approximates the sphere's to second order in the facet size (what remains is
// the faceting floor measured below).
//
// Measured with the winding rule (bias = mean over vertices of B/closed form - 1; rms = its RMS):
//   icosphere 2 (162 vertices), C = 60, rho = 0.9, levels 2..5:
//     1 bounce:  bias -0.0009 -0.0052 +0.0131 +0.0131   rms 0.064 0.041 0.039 0.038
//     4 bounces: bias -0.0030 -0.0055 +0.0066 +0.0067   rms 0.024 0.016 0.015 0.015
//     adaptive:  bias -0.0014 -0.0028 +0.0037 +0.0037   rms 0.014 0.0093 0.0088 0.0086
//   icosphere 2, C = 30, rho = 0.99: 1 bounce +0.0084 -0.0136 +0.0101 +0.0190, adaptive (~150
//     bounces) +0.0002 -0.0024 +0.0005 +0.0016
//   icosphere 3 (642 vertices), C = 60, rho = 0.99, levels 2..4: 1 bounce -0.0052 -0.0110 +0.0026,
//     adaptive -0.0003 -0.0006 +0.0001; C = 30, rho = 0.5: 1 bounce -0.0099 -0.0156 +0.0046,
//     adaptive -0.0111 -0.0155 +0.0039
// The signed mean is not monotone in the level: at levels 2-3 it is the one-ray-per-cell estimate of
// the hole's cosine-weighted solid angle (cells straddling the rim, either sign), from level 4 on
// the faceting floor (the faceted mesh's mean escape is 0.07823 on icosphere 2 at level 5, +2.7%
// over its area fraction 0.07618; 0.07019 on icosphere 3, +0.6% over 0.06974; it falls ~4x per
// subdivision, as the sagitta). The per-vertex RMS falls with every level up to 4 in every case;
// at level 5 icosphere 2 has reached its faceting floor (C = 30, rho = 0.99: rms 0.0226 -> 0.0239
// with 4 bounces, 0.0014 -> 0.0020 adaptive, while it still falls with 1 bounce). Near
// rho = 1 the adaptive series' bias is ~10x smaller: B = rho f / (1 - rho (1 - f)) -> 1 as
// rho -> 1 whatever f, so an error in the escape estimate largely cancels.
// The bounds: |bias| <= 0.025 everywhere (max measured 0.019), <= 0.006 on icosphere 3 at level 4
// (max 0.0046), <= 0.003 for the adaptive series at rho = 0.99 (max 0.0024), and the RMS strictly
// falling with the level up to level 4.
//
// The default (shading-normal) rule loses energy here: hits on the flat facets near the vertex
// land below the blended normal (the facets lie inside the sphere) and reflect nothing: 18% of the
// occluded rays at level 3 on icosphere 3, ~0.8% of each bounce's energy, which the series
// amplifies by ~1 / (1 - rho (1 - f)) (~12 at rho = 0.99, C = 30: -9.2% at level 4). Measured
// below at C = 60, rho = 0.99, level 3, adaptive: shading -0.047, winding -0.0006.

TEST_CASE("interreflection: a spherical cavity under a constant sky converges to its closed form", "[interreflection]") {
  struct Case {
    int subdivisions;
    double cap;
    float rho;
    int firstLevel, lastLevel;
  };
  const Case cases[] = {{2, 60, 0.9f, 2, 5}, {2, 30, 0.99f, 2, 5}, {3, 60, 0.99f, 2, 4}, {3, 30, 0.5f, 2, 4}};
  for (const Case& c : cases) {
    double f = 0;
    const Mesh m = cavity(c.subdivisions, c.cap, &f);
    const SceneData s = pprt_test::toScene(m, c.rho);
    const double r = double(c.rho);
    for (int bounces : {1, 4, -1}) {
      const bool adaptive = bounces < 0;
      double exact = 0;
      if (adaptive)
        exact = r * f / (1 - r * (1 - f));  // threshold 1e-7: the tail left is < 1e-5 of this
      else
        for (int k = 0; k <= bounces; ++k) exact += r * f * std::pow(r * (1 - f), k);
      double lastRms = 1e300;
      for (int level = c.firstLevel; level <= c.lastLevel; ++level) {
        BakeResult b = bakeScene(s, level, adaptive ? 1000 : bounces, adaptive, 1e-7, BackFaceRule::Winding);
        const std::vector<float> rgb = relightHost(*b.transport, constantLight(level, 1.0f));
        const Stats st = relativeErrors(rgb, s, exact);
        INFO("icosphere " << c.subdivisions << ", cap " << c.cap << " deg (f = " << f << "), rho " << r << ", level " << level
                          << ", bounces " << (adaptive ? std::string("adaptive") : std::to_string(bounces)) << " (ran "
                          << b.levels[0].bouncesRun << "): bias " << st.mean << ", rms " << st.rms);
        CHECK(b.levels[0].backFaceHits == 0);  // from inside a closed-up sphere every hit is a front hit by winding
        CHECK(std::fabs(st.mean) <= 0.025);
        if (c.subdivisions == 3 && level == 4) CHECK(std::fabs(st.mean) <= 0.006);
        if (adaptive && c.rho > 0.98f) CHECK(std::fabs(st.mean) <= 0.003);
        if (level <= 4) CHECK(st.rms < lastRms);
        lastRms = st.rms;
      }
    }
  }
  // The default rule on the same cavity (see above).
  double f = 0;
  const SceneData s = pprt_test::toScene(cavity(3, 60, &f), 0.99f);
  const double exact = 0.99 * f / (1 - 0.99 * (1 - f));
  BakeResult shading = bakeScene(s, 3, 1000, true, 1e-7, BackFaceRule::Shading);
  BakeResult winding = bakeScene(s, 3, 1000, true, 1e-7, BackFaceRule::Winding);
  const Stats sh = relativeErrors(relightHost(*shading.transport, constantLight(3, 1.0f)), s, exact);
  const Stats wi = relativeErrors(relightHost(*winding.transport, constantLight(3, 1.0f)), s, exact);
  const double backFraction = double(shading.levels[0].backFaceHits) / double(shading.levels[0].occludedRays);
  INFO("shading rule: bias " << sh.mean << ", back faces " << backFraction << " of occluded rays; winding: bias " << wi.mean);
  CHECK(backFraction > 0.05);
  CHECK(sh.mean < -0.02);
  CHECK(std::fabs(wi.mean) * 10 < std::fabs(sh.mean));
}

// ---- 2. white furnace ---------------------------------------------------------------------------
//
// A closed, consistently wound torus (concave, genus 1), albedo 1, constant sky L = 1: once every
// bounce is summed the radiance is L everywhere. The torus's grid angles are jittered here; the
// regular grid, where every 1-ring is point-symmetric, has a test of its own below.
//
// Measured (48 x 24 jittered torus, 1152 vertices, adaptive threshold 1e-7):
//   winding: back-face hits 0; every vertex within 1e-6 of 1 at levels 2 and 3 (float rounding);
//            the reference tracer under the winding rule: exactly 1 (every path escapes).
//   shading: 4.5% (level 2) and 3.8% (level 3) of the occluded rays hit back faces by the shading
//            normal; mean -0.084% / -0.063%, worst vertex -4.2% / -1.5%; the reference tracer
//            under the shading rule: mean 0.99911 +- 0.00011 (64 paths, 40 bounces).
TEST_CASE("interreflection: white furnace on a closed torus: the winding rule conserves energy, the shading rule does not",
          "[interreflection][furnace]") {
  const SceneData s = pprt_test::toScene(pprt_test::torus(1.0, 0.45, 48, 24, 0.25), 1.0f);
  for (int level : {2, 3}) {
    BakeResult w = bakeScene(s, level, 1000, true, 1e-7, BackFaceRule::Winding);
    BakeResult sh = bakeScene(s, level, 1000, true, 1e-7, BackFaceRule::Shading);
    const Stats ws = relativeErrors(relightHost(*w.transport, constantLight(level, 1.0f)), s, 1.0);
    const Stats ss = relativeErrors(relightHost(*sh.transport, constantLight(level, 1.0f)), s, 1.0);
    const double backFraction = double(sh.levels[0].backFaceHits) / double(sh.levels[0].occludedRays);
    INFO("level " << level << ": winding worst " << ws.worst << " (bounces " << w.levels[0].bouncesRun << "); shading mean "
                  << ss.mean << ", worst " << ss.minimum << ", back faces " << backFraction << " of occluded rays");
    CHECK(w.levels[0].backFaceHits == 0);
    CHECK(w.levels[0].occludedRays > 0);
    CHECK(ws.worst < 1e-5);  // measured < 1e-6
    // The shading rule: a real loss, bounded (measured above).
    CHECK(sh.levels[0].backFaceHits > 0);
    CHECK(ss.maximum <= 1e-6);
    CHECK(ss.mean < -1e-4);
    CHECK(ss.mean > -0.005);
    CHECK(ss.minimum > -0.1);
  }
  // The reference tracer under both rules.
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = 40;
  o.samples = 64;
  o.threads = 2;
  const RadianceFunction one = [](const Vec3&) { return std::array<double, 3>{1, 1, 1}; };
  o.backFaces = BackFaceRule::Winding;
  ReferenceResult rw = computeReference(s, bvh, nullptr, one, o);
  o.backFaces = BackFaceRule::Shading;
  ReferenceResult rs = computeReference(s, bvh, nullptr, one, o);
  double worstW = 0, meanS = 0, varS = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    worstW = std::max(worstW, std::fabs(rw.value(0, o.bounces, v, 0) - 1));
    meanS += rs.value(0, o.bounces, v, 0);
    varS += std::pow(rs.error(0, o.bounces, v, 0), 2);
  }
  meanS /= double(s.vertexCount());
  const double seS = std::sqrt(varS) / double(s.vertexCount());
  INFO("reference: winding worst " << worstW << ", back faces " << rw.backFaceHits << "; shading mean " << meanS << " +- " << seS
                                   << ", back faces " << rs.backFaceHits);
  CHECK(rw.backFaceHits == 0);
  CHECK(worstW < 1e-9);
  CHECK(rs.backFaceHits > 0);
  CHECK(meanS < 1 - 3 * seS);
}

// On the regular grid every vertex's 1-ring is point-symmetric, so SceneBvh's inset of the ray
// origin toward the ring's centroid is rounding noise, whose direction can be the normal's own:
// it cancelled the lift on 8 vertices (origin on the vertex, rays hitting its own triangles at
// t ~ 0, radiance 0.70-0.99 under either rule) and cost up to 7e-4 on 13 more, before the inset
// was skipped where it is under 1e-6 of the ring's size. Measured since: every vertex within 1e-6.
TEST_CASE("interreflection: white furnace on the regular torus grid (point-symmetric 1-rings)", "[interreflection][furnace]") {
  const SceneData s = pprt_test::toScene(pprt_test::torus(1.0, 0.45, 48, 24), 1.0f);
  BakeResult w = bakeScene(s, 2, 1000, true, 1e-7, BackFaceRule::Winding);
  const Stats ws = relativeErrors(relightHost(*w.transport, constantLight(2, 1.0f)), s, 1.0);
  INFO("regular torus, winding rule, level 2: worst " << ws.worst << ", mean " << ws.mean);
  CHECK(w.levels[0].backFaceHits == 0);
  CHECK(ws.worst < 1e-5);
}

// ---- 3. form factors ----------------------------------------------------------------------------
//
// A's rows (the engine's merged sparse operator) on a small scene (sphere over a plane, 67
// vertices, 112 triangles) against brute force in double with a ray-triangle test of its own:
//   (a) the engine's estimator, recomputed: the same one ray per cell, through the same direction
//       and from the same origin, weight F/pi: measured max |difference| per entry 5.4e-8, 6.4e-8,
//       6.4e-8 at levels 1-3 under either rule (float weights and Embree's float barycentrics).
//   (b) the true operator, (1/pi) integral of cos * barycentrics over the hemisphere by 64 x 64
//       jittered samples per cube face (no cells): the engine's L1 row error relative to the rows'
//       mass, measured 0.548, 0.179, 0.065, 0.0176 at levels 1-4 (about 3x per level), 0.0062 at
//       level 5 where it reaches the brute force's own noise (two samplings, 64^2 and 48^2 per face,
//       differ by 0.0062): levels 1-4 are checked, each at least 2.5x below the previous.
TEST_CASE("interreflection: A equals an independent brute-force form factor", "[interreflection][formfactor]") {
  const Mesh m = pprt_test::merge(pprt_test::plane(1.5, 4), pprt_test::translate(pprt_test::icosphere(1, 0.5), 0.0, 0.6, 0.0));
  const SceneData s = pprt_test::toScene(m, 0.8f);
  const size_t nv = s.vertexCount();
  SceneBvh bvh(testDevice()->embree(), s);
  const std::vector<double> truth = bruteTrueA(s, bvh, 64, 1, BackFaceRule::Shading);
  double mass = 0;
  for (double x : truth) mass += x;
  double previous = 1e300;
  for (int level = 1; level <= 4; ++level) {
    for (BackFaceRule rule : {BackFaceRule::Shading, BackFaceRule::Winding}) {
      VisibilityOptions vo;
      vo.level = level;
      vo.threads = 2;
      vo.backFaces = rule;
      Visibility vis = computeVisibility(s, bvh, vo);
      const std::vector<double> engine = denseA(vis.A, nv);
      if (level <= 3) {
        const std::vector<double> estimator = bruteEstimatorA(s, bvh, level, rule);
        double worst = 0;
        for (size_t i = 0; i < engine.size(); ++i) worst = std::max(worst, std::fabs(engine[i] - estimator[i]));
        INFO("level " << level << ", " << backFaceRuleName(rule) << ": max |A - brute-force estimator| " << worst);
        CHECK(worst < 1e-6);
      }
      if (rule == BackFaceRule::Shading) {
        double l1 = 0;
        for (size_t i = 0; i < engine.size(); ++i) l1 += std::fabs(engine[i] - truth[i]);
        const double rel = l1 / mass;
        INFO("level " << level << ": L1 error against the true operator, relative " << rel);
        CHECK(rel * 2.5 < previous);
        if (level == 4) CHECK(rel < 0.03);
        previous = rel;
      }
    }
  }
}

// Reciprocity and closed forms in a closed room (Lx x Ly x Lz = 2 x 1 x 3 box seen from inside,
// 12 x 12 quads a face). The exchange between faces P and Q, E(P->Q) = sum over P's vertices of
// their area share times sum over Q's columns of A, estimates A_P F_PQ, so E(P->Q) = E(Q->P)
// (reciprocity) and E(P->Q) / A_P is Howell's closed form. Measured at levels 2..5:
//   floor->ceiling 0.45855 0.46939 0.47369 0.47333 (closed form 0.47558), reciprocity -2.3e-2 -8.1e-3
//     4.5e-4 -4.2e-4; floor->wall 0.16038 0.16103 0.15933 0.15944 (0.15950), wall->floor 0.35350
//     0.32385 0.31786 0.31764 (0.31900), reciprocity -9.3e-2 -5.5e-3 2.5e-3 3.9e-3.
// What remains from level 4 on (~0.4%) is the mesh's quadrature of the faces by their vertices, not
// the cells: with 6 x 6 quads it was 1.8% (floor->ceiling) and reciprocity 1.7%, 4x more (O(h^2)).
TEST_CASE("interreflection: reciprocity and closed-form form factors in a closed rectangular room", "[interreflection][formfactor]") {
  const double Lx = 2, Ly = 1, Lz = 3;
  // Sanity of the closed forms: the cube's 0.19982 (opposite faces) and 0.20004 (adjacent).
  REQUIRE(ffParallel(1, 1, 1) == Approx(0.19982).margin(1e-5));
  REQUIRE(ffPerpendicular(1, 1, 1) == Approx(0.20004).margin(1e-5));
  Mesh m = pprt_test::box(1.0, 12, /*inward=*/true);
  for (size_t i = 0; i < m.positions.size(); i += 3) {
    m.positions[i] = float(m.positions[i] * Lx);
    m.positions[i + 1] = float(m.positions[i + 1] * Ly);
    m.positions[i + 2] = float(m.positions[i + 2] * Lz);
  }
  const SceneData s = pprt_test::toScene(m, 0.8f);
  const size_t nv = s.vertexCount();
  // Each vertex's face (2 axis + (normal > 0)) and area share (a third of its triangles').
  std::vector<int> faceOf(nv);
  std::vector<double> area(nv, 0.0);
  for (size_t v = 0; v < nv; ++v) {
    const Vec3 n = vertexNormal(s, uint32_t(v));
    const double c[3] = {n.x, n.y, n.z};
    int axis = 0;
    for (int k = 1; k < 3; ++k)
      if (std::fabs(c[k]) > std::fabs(c[axis])) axis = k;
    faceOf[v] = 2 * axis + (c[axis] > 0 ? 1 : 0);
  }
  for (size_t t = 0; t < s.triangleCount(); ++t) {
    const uint32_t* f = &s.triangles[3 * t];
    const Vec3 p0(s.positions[3 * f[0]], s.positions[3 * f[0] + 1], s.positions[3 * f[0] + 2]);
    const Vec3 p1(s.positions[3 * f[1]], s.positions[3 * f[1] + 1], s.positions[3 * f[1] + 2]);
    const Vec3 p2(s.positions[3 * f[2]], s.positions[3 * f[2] + 1], s.positions[3 * f[2] + 2]);
    const double a = 0.5 * length(cross(p1 - p0, p2 - p0));
    for (int k = 0; k < 3; ++k) area[f[k]] += a / 3;
  }
  const int floorF = 3, ceilF = 2, wallF = 0;  // normals +Y (floor), -Y (ceiling), -X (the wall x = +Lx/2)
  SceneBvh bvh(testDevice()->embree(), s);
  double lastFc = 1e300, lastWf = 1e300;
  for (int level = 2; level <= 5; ++level) {
    VisibilityOptions vo;
    vo.level = level;
    vo.threads = 2;
    Visibility vis = computeVisibility(s, bvh, vo);
    double E[6][6] = {}, faceArea[6] = {};
    for (size_t v = 0; v < nv; ++v) faceArea[faceOf[v]] += area[v];
    for (size_t r = 0; r < vis.A.rows(); ++r) {
      const uint32_t v = vis.A.rowVertex[r];
      for (uint32_t e = vis.A.rowPtr[r]; e < vis.A.rowPtr[r + 1]; ++e) E[faceOf[v]][faceOf[vis.A.cols[e]]] += area[v] * vis.A.vals[e];
    }
    const double fc = E[floorF][ceilF] / faceArea[floorF], wf = E[wallF][floorF] / faceArea[wallF];
    const double fw = E[floorF][wallF] / faceArea[floorF];
    const double recipFc = E[floorF][ceilF] / E[ceilF][floorF] - 1, recipFw = E[floorF][wallF] / E[wallF][floorF] - 1;
    const double errFc = std::fabs(fc / ffParallel(Lx, Lz, Ly) - 1), errWf = std::fabs(wf / ffPerpendicular(Lz, Ly, Lx) - 1);
    const double errFw = std::fabs(fw / ffPerpendicular(Lz, Lx, Ly) - 1);
    INFO("level " << level << ": floor->ceiling " << fc << " (rel. error " << errFc << ", reciprocity " << recipFc << "), floor->wall "
                  << fw << " (" << errFw << "), wall->floor " << wf << " (" << errWf << ", reciprocity " << recipFw << ")");
    CHECK(vis.backFaceHits == 0);
    if (level >= 4) {
      CHECK(std::fabs(recipFc) < 0.002);  // measured 4.5e-4, 4.2e-4
      CHECK(std::fabs(recipFw) < 0.008);  // measured 2.5e-3, 3.9e-3
      CHECK(errFc < 0.008);               // measured 4.0e-3, 4.7e-3
      CHECK(errFw < 0.004);               // measured 1.1e-3, 3.8e-4
      CHECK(errWf < 0.008);               // measured 3.6e-3, 4.3e-3
    } else {
      CHECK(errFc < lastFc);  // levels 2 -> 3 (the cells dominate there)
      CHECK(errWf < lastWf);
    }
    lastFc = errFc;
    lastWf = errWf;
  }
}

// Rotating the mesh and the sky together (37 degrees about (1, 2, 3)) leaves the radiance unchanged
// up to the cells, which stay fixed in the world: sphere over a plane, smooth sky (a gradient and a
// cos^4 lobe), 2 bounces. Measured relative RMS difference over vertices at levels 1..4: 0.0372,
// 0.0171, 0.0073, 0.0020 (worst vertex 0.21, 0.16, 0.063, 0.020): checked to fall at least 2x per
// level and to be below 0.004 at level 4.
TEST_CASE("interreflection: rotating the mesh and the sky together leaves the radiance unchanged", "[interreflection]") {
  const Mesh base = pprt_test::merge(pprt_test::plane(2.0, 10), pprt_test::translate(pprt_test::icosphere(2, 0.6), 0.0, 0.65, 0.0));
  const Vec3 k = normalize(Vec3(1, 2, 3));
  const double th = 37 * kPi / 180, c = std::cos(th), sn = std::sin(th), kk[3] = {k.x, k.y, k.z};
  double R[3][3];  // Rodrigues: c I + (1 - c) k k^T + s [k]x
  const double K[3][3] = {{0, -kk[2], kk[1]}, {kk[2], 0, -kk[0]}, {-kk[1], kk[0], 0}};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R[i][j] = (i == j ? c : 0) + (1 - c) * kk[i] * kk[j] + sn * K[i][j];
  const Vec3 lobe = normalize(Vec3(0.4, 0.8, 0.3));
  auto sky = [lobe](const Vec3& d) { return 0.3 + 0.2 * (d.y + 1) + std::pow(std::max(0.0, dot(d, lobe)), 4); };
  auto rotatedSky = [&](const Vec3& d) {  // sky(R^T d)
    return sky(Vec3(R[0][0] * d.x + R[1][0] * d.y + R[2][0] * d.z, R[0][1] * d.x + R[1][1] * d.y + R[2][1] * d.z,
                    R[0][2] * d.x + R[1][2] * d.y + R[2][2] * d.z));
  };
  const EnvironmentMap env0 = mapOf(sky, 512), env1 = mapOf(rotatedSky, 512);
  const SceneData s0 = pprt_test::toScene(base, 0.8f), s1 = pprt_test::toScene(rotate(base, R), 0.8f);
  double previous = 1e300;
  for (int level = 1; level <= 4; ++level) {
    BakeResult b0 = bakeScene(s0, level, 2, false, 0), b1 = bakeScene(s1, level, 2, false, 0);
    const std::vector<float> r0 = relightHost(*b0.transport, projectEnvironment(env0, level));
    const std::vector<float> r1 = relightHost(*b1.transport, projectEnvironment(env1, level));
    double e2 = 0, mean = 0;
    for (size_t v = 0; v < s0.vertexCount(); ++v) {
      const double d = double(r1[3 * v]) - double(r0[3 * v]);
      e2 += d * d;
      mean += r0[3 * v];
    }
    const double n = double(s0.vertexCount()), rel = std::sqrt(e2 / n) / (mean / n);
    INFO("level " << level << ": relative RMS difference " << rel);
    CHECK(rel * 2 < previous);
    if (level == 4) CHECK(rel < 0.004);
    previous = rel;
  }
}

// ---- the option through the C API ---------------------------------------------------------------

TEST_CASE("interreflection: back_faces through the C API; the default is the shading rule, bit for bit", "[interreflection][api]") {
  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  const SceneData torusScene = pprt_test::toScene(pprt_test::torus(1.0, 0.45, 24, 12, 0.25), 1.0f);
  PPRTScene scene = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, torusScene.positions.data(), torusScene.vertexCount(), torusScene.triangles.data(),
                                 torusScene.triangleCount(), nullptr, &scene) == PPRT_ERROR_NONE);
  auto run = [&](const char* rule, std::vector<float>* out, std::string* report) {
    PPRTBake b = nullptr;
    REQUIRE(pprtNewBake(scene, &b) == PPRT_ERROR_NONE);
    REQUIRE(pprtSetBakeInt(b, "level", 2) == PPRT_ERROR_NONE);
    if (rule) REQUIRE(pprtSetBakeString(b, "back_faces", rule) == PPRT_ERROR_NONE);
    REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
    PPRTTransport t = nullptr;
    REQUIRE(pprtExecuteBake(b, &t) == PPRT_ERROR_NONE);
    int64_t count = 0, v = 0, cells = 0, ch = 0;
    REQUIRE(pprtGetTransportInt(t, "vertices", &v) == PPRT_ERROR_NONE);
    REQUIRE(pprtGetTransportInt(t, "cells", &cells) == PPRT_ERROR_NONE);
    REQUIRE(pprtGetTransportInt(t, "channels", &ch) == PPRT_ERROR_NONE);
    count = v * cells * ch;
    out->resize(size_t(count));
    REQUIRE(pprtReadTransport(t, out->data(), out->size()) == PPRT_ERROR_NONE);
    const char* js = nullptr;
    REQUIRE(pprtGetBakeReport(b, &js) == PPRT_ERROR_NONE);
    *report = js;
    pprtReleaseTransport(t);
    pprtReleaseBake(b);
  };
  std::vector<float> byDefault, shading, winding;
  std::string r0, r1, r2;
  run(nullptr, &byDefault, &r0);
  run("shading", &shading, &r1);
  run("winding", &winding, &r2);
  REQUIRE(byDefault.size() == shading.size());
  CHECK(std::memcmp(byDefault.data(), shading.data(), byDefault.size() * sizeof(float)) == 0);
  CHECK(std::memcmp(byDefault.data(), winding.data(), byDefault.size() * sizeof(float)) != 0);  // this torus has shading back faces
  CHECK(r0.find("\"back_faces\": \"shading\"") != std::string::npos);
  CHECK(r2.find("\"back_faces\": \"winding\"") != std::string::npos);
  // A bad value is refused on set, by name.
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(scene, &b) == PPRT_ERROR_NONE);
  CHECK(pprtSetBakeString(b, "back_faces", "both") == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(dev).find("back_faces") != std::string::npos);
  pprtReleaseBake(b);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}
