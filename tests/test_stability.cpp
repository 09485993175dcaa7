// Numerical-stability stress suite (issue 7): high albedo in a nearly closed box, scale and
// translation invariance, broken geometry, dynamic range (float kernels vs double host), and
// determinism. Every case runs in the core suite but the bunny's ([data]).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "pprt/pprt.h"
#include "sphere/cells.h"
#include "engine_device.h"
#include "support.h"
#include "transport/bake.h"
#include "visibility/visibility.h"
#include "api_util.h"
#include "tools/pprt_tools.h"
#include "tools/reference.h"

using namespace pprt;
using pprt_test::Mesh;

namespace {

std::shared_ptr<ClDevice> testDevice() { return pprt_test::engineDevice(); }

BakeResult bake(const SceneData& s, int level, int bounces, bool adaptive = true, int threads = 2, double threshold = 1e-3) {
  BakeOptions o;
  o.level = level;
  o.bounces = bounces;
  o.adaptive = adaptive;
  o.threads = threads;
  o.threshold = threshold;
  return runBake(testDevice(), std::make_shared<SceneData>(s), o, {});
}

std::vector<float> readAll(const Transport& t) {
  std::vector<float> v(t.floatCount());
  t.read(v.data());
  return v;
}

std::vector<float> constantLight(int level, float value) { return std::vector<float>(size_t(3 * cellCount(level)), value); }

bool allFinite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

// A box seen from inside with a square hole of half-size `hole` in the middle of its top face.
Mesh openBox(double size, int n, double hole) { return pprt_test::openBox(size, n, hole, /*inward=*/true); }

SceneData sphereOnPlane(float albedo = 0.8f) {
  Mesh m = pprt_test::merge(pprt_test::plane(2.0, 10), pprt_test::translate(pprt_test::icosphere(2, 0.6), 0.0, 0.65, 0.0));
  return pprt_test::toScene(m, albedo);
}

struct BoxResult {
  double maxRadiance = 0, energyLeft = 0;
  int bouncesRun = 0;
  bool finite = true;
};

// The high-albedo case: bakes the nearly closed box, relights it under a constant sky L0 = 1 and
// checks the bounds. Returns what it found for the caller's report.
BoxResult highAlbedoBox(float rho, int level, int cap) {
  SceneData s = pprt_test::toScene(openBox(2.0, 8, 0.26), rho);
  BakeResult r = bake(s, level, cap, /*adaptive=*/true, 2, 1e-4);
  const LevelReport& rep = r.levels[0];
  BoxResult out;
  out.bouncesRun = rep.bouncesRun;
  std::vector<float> t = readAll(*r.transport);
  std::vector<float> rgb = relightHost(*r.transport, constantLight(level, 1.0f));
  out.finite = allFinite(t) && allFinite(rgb);
  for (double e : rep.bounceEnergy) out.finite &= std::isfinite(e);
  out.maxRadiance = *std::max_element(rgb.begin(), rgb.end());
  // The energy a capped series leaves out, from the last ratio of bounce energies (a geometric tail).
  const auto& e = rep.bounceEnergy;
  if (rep.bouncesRun == cap && e.size() >= 2 && e[e.size() - 2] > 0) {
    double q = e.back() / e[e.size() - 2];
    double total = 0;
    for (double x : e) total += x;
    out.energyLeft = q < 1 ? e.back() * q / (1 - q) / total : HUGE_VAL;
  }
  // Bounds under L0 = 1: a convex combination of rho * (sky or other surfaces), so at most rho;
  // and the geometric series rho + rho^2 + ... + rho^(b+1) of the bounces run.
  double series = 0;
  for (int b = 0; b <= rep.bouncesRun; ++b) series += std::pow(double(rho), b + 1);
  INFO("albedo " << rho << ": max radiance " << out.maxRadiance << ", bounces " << rep.bouncesRun << " (cap " << cap
                 << "), series bound " << series);
  CHECK(out.finite);
  CHECK(out.maxRadiance <= rho * (1 + 1e-5));
  CHECK(out.maxRadiance <= series * (1 + 1e-5));
  // Every bounce adds energy (nothing negative). The total need not shrink at every bounce (a vertex
  // can be seen by many), but its ratio tends to the spectral radius of diag(rho) A, at most rho.
  for (size_t b = 1; b < e.size(); ++b) CHECK(e[b] >= 0);
  if (e.size() >= 3) {
    double q = e.back() / e[e.size() - 2];
    INFO("last ratio of bounce energies " << q);
    CHECK(q <= rho * (1 + 1e-3));
  }
  return out;
}

}  // namespace

// ---- high albedo ------------------------------------------------------------------------------

TEST_CASE("stability: albedo 0.9 .. 1.0 in a nearly closed box converges or stops at the cap, bounded, finite",
          "[stability]") {
  for (float rho : {0.9f, 0.99f, 0.999f, 1.0f}) {
    BoxResult r = highAlbedoBox(rho, 3, 48);
    if (r.bouncesRun == 48)
      WARN("albedo " << rho << ": stopped at the bounce cap 48; the bounces left would add about " << 100 * r.energyLeft
                     << "% to the energy so far (geometric tail of the last bounce ratio)");
  }
}

TEST_CASE("stability: the nearly closed box against the reference path tracer", "[stability][reference]") {
  // Albedo 0.9, 24 bounces in both; constant sky (no lighting-resolution error).
  const float rho = 0.9f;
  const int bounces = 24, level = 3;
  SceneData s = pprt_test::toScene(openBox(2.0, 8, 0.26), rho);
  BakeResult b = bake(s, level, bounces, /*adaptive=*/false);
  std::vector<float> rgb = relightHost(*b.transport, constantLight(level, 1.0f));
  EnvironmentMap env = loadEnvironment("constant:1,1,1");
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = bounces;
  o.samples = 64;
  o.threads = 2;
  ReferenceResult ref = computeReference(s, bvh, &env, RadianceFunction(), o);
  ErrorStats e = compareToReference(rgb, ref, 0, bounces);
  WARN("nearly closed box, albedo 0.9, 24 bounces, level 3: bake vs reference relative RMSE " << e.relRmse << " (raw "
       << e.relRmseRaw << "), bias " << e.bias << ", mean reference " << e.meanReference);
  CHECK(std::isfinite(e.rmse));
  // A stability check, not an accuracy one: 24 bounces at albedo 0.9 stay finite and near the path
  // tracer. Level 3 in a box lit through a 1% hole is coarse, and the series amplifies the
  // per-bounce discretisation error about 1/(1 - rho (1 - escape)) ~ 9 times (measured: -7% bias at
  // level 3). The bias of a many-bounce series is held to a closed form, level by level, by the
  // spherical cavity in tests/test_interreflection.cpp.
  CHECK(e.relRmse < 0.15);
}

TEST_CASE("stability: albedo 1.0 with hundreds of bounces stays finite and bounded", "[stability]") {
  BoxResult r = highAlbedoBox(1.0f, 4, 400);
  WARN("albedo 1.0, 400 bounces at level 4: max radiance " << r.maxRadiance << ", the bounces left would add about "
                                                            << 100 * r.energyLeft << "%");
}

// ---- scale and translation ----------------------------------------------------------------------

namespace {

// The sphere on the plane with coordinates on a 1/128 grid, so that a translation by 1e5 (where a
// float's spacing is 1/128) keeps every coordinate exact.
Mesh gridScene() {
  Mesh m = pprt_test::merge(pprt_test::plane(2.0, 10), pprt_test::translate(pprt_test::icosphere(2, 0.6), 0.0, 0.65, 0.0));
  for (float& p : m.positions) p = float(std::round(double(p) * 128.0) / 128.0);
  return m;
}

struct Difference {
  double maxRel = 0, rmsRel = 0;
};
Difference relativeDifference(const std::vector<float>& a, const std::vector<float>& b) {
  Difference d;
  double sum = 0, ref = 0;
  for (size_t i = 0; i < a.size(); ++i) ref += std::fabs(double(b[i]));
  ref /= double(a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    double e = std::fabs(double(a[i]) - double(b[i]));
    d.maxRel = std::max(d.maxRel, e / std::max(std::fabs(double(b[i])), 1e-3 * ref));
    sum += e * e;
  }
  d.rmsRel = std::sqrt(sum / double(a.size())) / ref;
  return d;
}

}  // namespace

TEST_CASE("stability: the scene scaled by 1e-4 and 1e4 and translated by 1e5 gives the same result", "[stability]") {
  // The BVH, the ray origins and their 1-ring inset are computed relative to the bounding box's
  // centre, so a translation the coordinates carry exactly gives the same bits (19 of 849 values
  // differed while the inset was summed at 1e5). Scaling by a non-power of two rounds every
  // coordinate (relative 6e-8), which can flip a grazing ray: per vertex at most about one cell's
  // weight (F/pi of a level-3 cell <= 1/100 of the radiance, 1e-2), RMS over vertices 1e-3.
  const Mesh base = gridScene();
  EnvironmentMap sky = defaultSky();
  const int level = 3;
  std::vector<float> light = projectEnvironment(sky, level);
  auto run = [&](const Mesh& m) {
    SceneData s = pprt_test::toScene(m, 0.8f);
    return relightHost(*bake(s, level, 2).transport, light);
  };
  auto runRef = [&](const Mesh& m) {
    SceneData s = pprt_test::toScene(m, 0.8f);
    SceneBvh bvh(testDevice()->embree(), s);
    ReferenceOptions o;
    o.bounces = 2;
    o.samples = 16;
    o.threads = 2;
    return computeReference(s, bvh, &sky, RadianceFunction(), o).rgb(0, 2);
  };
  const std::vector<float> a = run(base), refA = runRef(base);
  REQUIRE(allFinite(a));
  SECTION("translated by 1e5") {
    Mesh moved = pprt_test::translate(base, 1e5, 1e5, -1e5);
    const std::vector<float> m = run(moved);
    size_t differ = 0;
    for (size_t i = 0; i < a.size(); ++i) differ += m[i] != a[i];
    INFO("bake: " << differ << " of " << a.size() << " values differ after the translation");
    CHECK(differ == 0);  // every coordinate is exact at 1e5, and the BVH and ray origins are centred
    Difference d = relativeDifference(m, a);
    Difference dr = relativeDifference(runRef(moved), refA);
    INFO("bake: max relative " << d.maxRel << ", rms " << d.rmsRel << "; reference: max " << dr.maxRel << ", rms "
                               << dr.rmsRel);
    CHECK(d.maxRel < 1e-2);
    CHECK(d.rmsRel < 1e-3);
    CHECK(dr.maxRel < 1e-2);
    CHECK(dr.rmsRel < 1e-3);
  }
  for (double factor : {1e-4, 1e4}) {
    DYNAMIC_SECTION("scaled by " << factor) {
      Mesh scaled = pprt_test::scale(base, factor);
      Difference d = relativeDifference(run(scaled), a);
      Difference dr = relativeDifference(runRef(scaled), refA);
      INFO("bake: max relative " << d.maxRel << ", rms " << d.rmsRel << "; reference: max " << dr.maxRel << ", rms "
                                 << dr.rmsRel);
      CHECK(d.maxRel < 1e-2);
      CHECK(d.rmsRel < 1e-3);
      CHECK(dr.maxRel < 1e-2);
      CHECK(dr.rmsRel < 1e-3);
    }
  }
}

namespace {

// A closed scan-like mesh scaled by 1e-4 and 1e4, and (made 100x larger) translated by 1e5.
void checkScaledAndTranslated(const Mesh& base, const char* what) {
  EnvironmentMap sky = defaultSky();
  std::vector<float> light = projectEnvironment(sky, 4);
  auto run = [&](const Mesh& m) { return relightHost(*bake(pprt_test::toScene(m, 0.8f), 4, 2).transport, light); };
  std::vector<float> a = run(base);
  for (double factor : {1e-4, 1e4}) {
    Difference d = relativeDifference(run(pprt_test::scale(base, factor)), a);
    INFO(what << " scaled by " << factor << ": max " << d.maxRel << ", rms " << d.rmsRel);
    CHECK(d.rmsRel < 1e-3);
  }
  // Translated by 1e5 (the bunny is 0.15 across: float spacing there is 1/128, so the geometry
  // itself changes; only finiteness and a loose agreement are expected).
  std::vector<float> moved = run(pprt_test::translate(pprt_test::scale(base, 100.0), 1e5, 0, 0));
  std::vector<float> big = run(pprt_test::scale(base, 100.0));
  Difference d = relativeDifference(moved, big);
  INFO(what << " x100 translated by 1e5: max " << d.maxRel << ", rms " << d.rmsRel);
  CHECK(allFinite(moved));
  CHECK(d.rmsRel < 0.05);
}

}  // namespace

TEST_CASE("stability: a bumpy sphere the bunny's size scaled and translated", "[stability]") {
  checkScaledAndTranslated(pprt_test::scale(pprt_test::bumpy(3, false), 0.075), "bumpy sphere");
}

TEST_CASE("stability: the bunny scaled and translated", "[stability][data]") {
  SceneData s0 = loadScene(pprt_test::dataFile("meshes/bun_zipper_res4.ply"));
  checkScaledAndTranslated(Mesh{s0.positions, s0.triangles}, "bunny");
}

// ---- broken geometry ----------------------------------------------------------------------------

TEST_CASE("stability: degenerate, sliver and zero-area triangles, duplicates, non-manifold edges, undefined "
          "normals: reported, never NaN",
          "[stability]") {
  Mesh m = pprt_test::merge(pprt_test::plane(2.0, 6), pprt_test::translate(pprt_test::icosphere(1, 0.5), 0, 0.6, 0));
  auto add = [&](std::vector<float> p, std::vector<uint32_t> t) {
    uint32_t base = uint32_t(m.positions.size() / 3);
    m.positions.insert(m.positions.end(), p.begin(), p.end());
    for (uint32_t i : t) m.triangles.push_back(base + i);
  };
  // Zero area (collinear) and a repeated index: dropped and counted as degenerate.
  add({0.1f, 1.5f, 0.1f, 0.2f, 1.5f, 0.1f, 0.3f, 1.5f, 0.1f}, {0, 1, 2});
  add({0.5f, 1.5f, 0.5f, 0.6f, 1.5f, 0.5f}, {0, 1, 1});
  // A sliver: 1e-7 high over 1 long.
  add({-1.0f, 1.2f, -1.0f, 0.0f, 1.2f, -1.0f, -0.5f, 1.2f + 1e-7f, -1.0f}, {0, 1, 2});
  // Duplicate vertices: a coincident copy of one plane triangle with its own vertices.
  add({m.positions[0], m.positions[1], m.positions[2], m.positions[3], m.positions[4], m.positions[5], m.positions[21],
       m.positions[22], m.positions[23]},
      {0, 1, 2});
  // A non-manifold edge: three triangles (fins) on one edge above the plane.
  add({1.2f, 0.2f, 1.2f, 1.2f, 0.6f, 1.2f, 1.5f, 0.4f, 1.2f, 1.2f, 0.4f, 1.5f, 0.9f, 0.4f, 1.2f}, {0, 1, 2, 0, 1, 3, 0, 1, 4});
  // Undefined normals: two back-to-back triangles (their face normals cancel at every vertex).
  add({-1.2f, 0.3f, 1.2f, -0.8f, 0.3f, 1.2f, -1.0f, 0.7f, 1.2f}, {0, 1, 2, 0, 2, 1});
  // Unreferenced vertex.
  add({5.0f, 5.0f, 5.0f}, {});
  SceneData s = pprt_test::toScene(m, 0.8f);
  CHECK(s.degenerateTriangles == 2);
  CHECK(s.unreferencedVertices >= 1 + 3 + 2);  // the lone vertex and the dropped triangles' corners
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    Vec3 n(s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]);
    CHECK(std::isfinite(length(n)));
    if (s.referenced[v]) CHECK(std::fabs(length(n) - 1.0) < 1e-5);
  }
  EnvironmentMap sky = defaultSky();
  for (int level : {0, 2}) {
    BakeResult r = bake(s, level, 3);
    std::vector<float> t = readAll(*r.transport);
    CHECK(allFinite(t));
    std::vector<float> rgb = relightHost(*r.transport, projectEnvironment(sky, level));
    CHECK(allFinite(rgb));
    for (size_t v = 0; v < s.vertexCount(); ++v)
      if (!s.referenced[v]) CHECK(rgb[3 * v] == 0.0f);
    nlohmann::json j = nlohmann::json::parse(r.reportJson);
    CHECK(j["degenerate_triangles"] == 2);
    CHECK(j["unreferenced_vertices"] == s.unreferencedVertices);
  }
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = 3;
  o.samples = 16;
  o.threads = 2;
  ReferenceResult ref = computeReference(s, bvh, &sky, RadianceFunction(), o);
  CHECK(std::all_of(ref.mean.begin(), ref.mean.end(), [](double x) { return std::isfinite(x); }));
  CHECK(std::all_of(ref.stdError.begin(), ref.stdError.end(), [](double x) { return std::isfinite(x); }));
  // Through the public API: load, bake, relight and write the PLY (which refuses non-finite values).
  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  PPRTScene scene = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                 m.triangles.size() / 3, nullptr, &scene) == PPRT_ERROR_NONE);
  int64_t degenerate = -1;
  CHECK(pprtGetSceneInt(scene, "degenerate_triangles", &degenerate) == PPRT_ERROR_NONE);
  CHECK(degenerate == 2);
  PPRTEnvironment env = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "sky", &env) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(env) == PPRT_ERROR_NONE);
  std::vector<float> rgb(m.positions.size()), se(m.positions.size());
  PPRTError status = pprtReferenceRadiance(scene, env, 2, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(),
                                           rgb.size());
  INFO(pprt_test::errorMessage(dev));
  REQUIRE(status == PPRT_ERROR_NONE);
  CHECK(allFinite(rgb));
  CHECK(allFinite(se));
  std::string path = pprt_test::tempDir() + "/broken.ply";
  CHECK(pprtSaveSceneRadiancePLY(scene, rgb.data(), rgb.size(), path.c_str()) == PPRT_ERROR_NONE);
  pprtReleaseEnvironment(env);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}

// ---- dynamic range ------------------------------------------------------------------------------

namespace {

// Double-precision host transport: DS then IR bounces from the same visibility (docs/design.md, "What is computed").
std::vector<double> hostTransport(const SceneData& s, const Visibility& vis, int bounces) {
  const CellLevel& cl = cellLevel(vis.level);
  const size_t nv = s.vertexCount(), cells = size_t(cl.count);
  std::vector<double> total(nv * cells, 0.0), term(nv * cells, 0.0);
  for (size_t v = 0; v < nv; ++v) {
    Vec3 n(s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]);
    if (dot(n, n) == 0) continue;
    for (size_t j = 0; j < cells; ++j) {
      bool blocked = (vis.occludedMask[v * vis.wordsPerRow + j / 32] >> (j % 32)) & 1u;
      if (!blocked) term[v * cells + j] = s.albedo[3 * v] * clippedCosine(cl, int64_t(j), n) / kPi;
    }
  }
  total = term;
  for (int b = 1; b <= bounces; ++b) {
    std::vector<double> next(nv * cells, 0.0);
    const SparseRows& A = vis.A;
    for (size_t r = 0; r < A.rows(); ++r) {
      uint32_t v = A.rowVertex[r];
      double* dst = &next[v * cells];
      for (uint32_t e = A.rowPtr[r]; e < A.rowPtr[r + 1]; ++e) {
        const double* src = &term[size_t(A.cols[e]) * cells];
        for (size_t j = 0; j < cells; ++j) dst[j] += double(A.vals[e]) * src[j];
      }
      for (size_t j = 0; j < cells; ++j) dst[j] *= s.albedo[3 * v];
    }
    term.swap(next);
    for (size_t i = 0; i < total.size(); ++i) total[i] += term[i];
  }
  return total;
}

// A lat-long map of a 1e-3 sky with one texel (a tiny sun, 1e6) at the given pixel.
EnvironmentMap sunAndSky(int width, int sunX, int sunY) {
  EnvironmentMap env;
  env.layout = EnvLayout::LatLong;
  env.width = width;
  env.height = width / 2;
  env.path = "sun and sky";
  env.rgb.assign(size_t(3) * env.width * env.height, 1e-3f);
  for (int k = 0; k < 3; ++k) env.rgb[(size_t(sunY) * env.width + sunX) * 3 + size_t(k)] = 1e6f;
  return env;
}

}  // namespace

TEST_CASE("stability: a 1e6 sun beside a 1e-3 sky: float kernels vs a double host computation", "[stability]") {
  SceneData s = sphereOnPlane(0.8f);
  const int level = 3, bounces = 3;
  EnvironmentMap env = sunAndSky(256, 100, 40);  // about 35 degrees up
  std::vector<float> light = projectEnvironment(env, level);
  double lmax = 0, lmin = HUGE_VAL;
  for (float l : light) {
    CHECK(std::isfinite(l));
    lmax = std::max(lmax, double(l));
    lmin = std::min(lmin, double(l));
  }
  INFO("cell radiance from " << lmin << " to " << lmax);
  CHECK(lmax / lmin > 1e5);
  // The projection conserves the sun's energy (double accumulation over texels).
  const CellLevel& cl = cellLevel(level);
  double energy = 0;
  for (int64_t j = 0; j < cl.count; ++j) energy += double(light[size_t(3 * j)]) * cl.solidAngle[size_t(j)];
  std::vector<float> fine = projectEnvironment(env, 6);
  const CellLevel& cf = cellLevel(6);
  double energyFine = 0;
  for (int64_t j = 0; j < cf.count; ++j) energyFine += double(fine[size_t(3 * j)]) * cf.solidAngle[size_t(j)];
  CHECK(energy == Approx(energyFine).epsilon(1e-5));

  BakeResult r = bake(s, level, bounces, /*adaptive=*/false);
  std::vector<float> rgb = relightHost(*r.transport, light);
  std::vector<float> t = readAll(*r.transport);
  SceneBvh bvh(testDevice()->embree(), s);
  VisibilityOptions vo;
  vo.level = level;
  vo.threads = 2;
  Visibility vis = computeVisibility(s, bvh, vo);
  std::vector<double> host = hostTransport(s, vis, bounces);
  const size_t nv = s.vertexCount(), cells = size_t(cl.count);
  double worstRelight = 0, worstPipeline = 0, smallest = HUGE_VAL, largest = 0;
  for (size_t v = 0; v < nv; ++v) {
    if (!s.referenced[v]) continue;
    // The kernel's relight of its own float transport, against the same sum in double.
    double kernelSum = 0, hostSum = 0;
    for (size_t j = 0; j < cells; ++j) {
      kernelSum += double(t[v * cells + j]) * double(light[3 * j]);
      hostSum += host[v * cells + j] * double(light[3 * j]);
    }
    double got = rgb[3 * v];
    smallest = std::min(smallest, hostSum);
    largest = std::max(largest, hostSum);
    worstRelight = std::max(worstRelight, std::fabs(got - kernelSum) / kernelSum);
    // The whole float pipeline (DS, IR, relight) against double from the same visibility.
    worstPipeline = std::max(worstPipeline, std::fabs(got - hostSum) / hostSum);
  }
  WARN("dynamic range: vertex radiance from " << smallest << " to " << largest << "; max relative error: float relight "
                                               << worstRelight << ", float DS+IR+relight vs double " << worstPipeline);
  // Bounds: the relight's float sums of positive terms (2.3e-7 measured); the whole pipeline is
  // limited by F in float on horizon-straddling cells (~1e-5 of a cell's solid angle, as in
  // test_transport), which the 1e6 sun turns into up to ~1e-4 of a vertex's radiance.
  CHECK(smallest > 0);
  CHECK(worstRelight < 1e-5);
  CHECK(worstPipeline < 3e-4);
}

// ---- determinism --------------------------------------------------------------------------------

TEST_CASE("stability: bit-identical across 1 and 2 threads and repeated runs (bake, relight, reference)",
          "[stability]") {
  SceneData s = sphereOnPlane(0.8f);
  for (size_t v = 0; v < s.vertexCount(); ++v) s.albedo[3 * v + 2] = 0.3f + 0.5f * float(v % 5) / 5.0f;  // RGB
  EnvironmentMap sky = defaultSky();
  // Progressive, every level.
  auto levels = [&](int threads) {
    BakeOptions o;
    o.level = 3;
    o.bounces = 3;
    o.progressive = true;
    o.threads = threads;
    std::vector<std::vector<float>> out;
    BakeCallbacks cb;
    cb.onLevel = [&](const std::shared_ptr<Transport>& t, const LevelReport&) {
      out.push_back(readAll(*t));
      out.push_back(relightHost(*t, projectEnvironment(sky, int(t->level))));
      return true;
    };
    runBake(testDevice(), std::make_shared<SceneData>(s), o, cb);
    return out;
  };
  auto a = levels(1), b = levels(2), c = levels(2);
  REQUIRE(a.size() == 8);
  REQUIRE(b.size() == a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    INFO("output " << i);
    CHECK(std::memcmp(a[i].data(), b[i].data(), a[i].size() * sizeof(float)) == 0);
    CHECK(std::memcmp(b[i].data(), c[i].data(), b[i].size() * sizeof(float)) == 0);
  }
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = 2;
  o.samples = 16;
  o.threads = 1;
  ReferenceResult r1 = computeReference(s, bvh, &sky, RadianceFunction(), o);
  o.threads = 2;
  ReferenceResult r2 = computeReference(s, bvh, &sky, RadianceFunction(), o);
  CHECK(std::memcmp(r1.mean.data(), r2.mean.data(), r1.mean.size() * sizeof(double)) == 0);
}


