// The reference path tracer (lib/reference): analytic cases (a convex mesh under a constant sky is
// exact; a plane under a cosine-lobe sky gives the closed-form irradiance), standard errors that
// describe the actual error, error ~ 1/sqrt(spp), determinism, agreement with the bake where the
// bake's own errors are small, and the C API.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

#include "pprt/pprt.h"
#include "sphere/cells.h"
#include "engine_device.h"
#include "support.h"
#include "transport/bake.h"
#include "api_util.h"
#include "device/cl_device.h"
#include "tools/pprt_tools.h"
#include "tools/reference.h"

using namespace pprt;
using pprt_test::Mesh;

namespace {

std::shared_ptr<ClDevice> testDevice() { return pprt_test::engineDevice(); }

ReferenceResult trace(const SceneData& s, const RadianceFunction& fn, int bounces, int64_t spp, uint64_t seed = 1,
                      int threads = 2) {
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = bounces;
  o.samples = spp;
  o.seed = seed;
  o.threads = threads;
  return computeReference(s, bvh, nullptr, fn, o);
}

SceneData sphereOnPlane() {
  Mesh m = pprt_test::merge(pprt_test::plane(2.0, 10), pprt_test::translate(pprt_test::icosphere(2, 0.6), 0.0, 0.65, 0.0));
  return pprt_test::toScene(m, 0.8f);
}

// A smooth lat-long sky (OpenEXR convention): a broad lobe, a gradient and a tint; no sun, so a
// few dozen paths give a usable variance.
EnvironmentMap smoothSky() {
  EnvironmentMap env;
  env.layout = EnvLayout::LatLong;
  env.width = 256;
  env.height = 128;
  env.path = "smooth sky";
  env.rgb.resize(size_t(3) * env.width * env.height);
  const Vec3 lobe = normalize(Vec3(0.4, 0.8, 0.3));
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      double lon = (0.5 - double(x) / (env.width - 1)) * 2 * kPi, lat = (0.5 - double(y) / (env.height - 1)) * kPi;
      Vec3 d(std::sin(lon) * std::cos(lat), std::sin(lat), std::cos(lon) * std::cos(lat));
      double l = 0.3 + 0.2 * (d.y + 1) + std::pow(std::max(0.0, dot(d, lobe)), 8);
      float* p = &env.rgb[(size_t(y) * env.width + x) * 3];
      p[0] = float(l);
      p[1] = float(0.9 * l);
      p[2] = float(0.7 * l + 0.1);
    }
  return env;
}

// Integral over the sphere of max(0, a.w) max(0, b.w) for unit a, b at angle gamma.
double clippedCosineProduct(double gamma) { return 2.0 / 3.0 * ((kPi - gamma) * std::cos(gamma) + std::sin(gamma)); }

struct Check {
  double rmsError = 0, rmsStdError = 0, meanError = 0, within3 = 0;
};
// Against an exact per-vertex value (luminance channel), over valid vertices.
Check against(const ReferenceResult& r, int cap, const std::function<double(size_t)>& exact) {
  Check c;
  double se2 = 0, e2 = 0, e = 0;
  size_t n = 0, in = 0;
  for (size_t v = 0; v < r.vertices; ++v) {
    if (!r.valid[v]) continue;
    double err = r.value(0, cap, v, 3) - exact(v);
    double se = r.error(0, cap, v, 3);
    e += err;
    e2 += err * err;
    se2 += se * se;
    in += std::fabs(err) <= 3 * se;
    ++n;
  }
  c.rmsError = std::sqrt(e2 / double(n));
  c.rmsStdError = std::sqrt(se2 / double(n));
  c.meanError = e / double(n);
  c.within3 = double(in) / double(n);
  return c;
}

}  // namespace

TEST_CASE("reference: a convex mesh under a constant sky is exactly rho * L0 with zero error", "[reference]") {
  SceneData s = pprt_test::toScene(pprt_test::icosphere(3), 0.7f);
  EnvironmentMap env = loadEnvironment("constant:1,2,3");
  SceneBvh bvh(testDevice()->embree(), s);
  for (int bounces : {0, 3}) {
    ReferenceOptions o;
    o.bounces = bounces;
    o.samples = 64;
    o.threads = 2;
    o.cellLevels = {0, 3};
    ReferenceResult r = computeReference(s, bvh, &env, RadianceFunction(), o);
    CHECK(r.backFaceHits == 0);
    CHECK(r.raysTraced == int64_t(s.vertexCount()) * 64);  // every path escapes at once
    double worst = 0, worstSe = 0;
    for (int l = 0; l < r.lightings; ++l)
      for (int cap = 0; cap <= bounces; ++cap)
        for (size_t v = 0; v < s.vertexCount(); ++v)
          for (int c = 0; c < 3; ++c) {
            worst = std::max(worst, std::fabs(r.value(l, cap, v, c) / (0.7 * (c + 1)) - 1.0));
            worstSe = std::max(worstSe, r.error(l, cap, v, c));
            worstSe = std::max(worstSe, r.diffError[r.index(l, cap, v, c)]);
          }
    INFO("bounces " << bounces);
    CHECK(worst < 1e-6);  // the constant map is stored in float: 0.7 * 3 is exact only to float rounding
    CHECK(worstSe < 1e-12);
  }
}

TEST_CASE("reference: a closed box seen from inside is black; a plane under a cosine-lobe sky is closed form",
          "[reference]") {
  SECTION("closed box") {
    SceneData s = pprt_test::toScene(pprt_test::box(2.0, 3, /*inward=*/true), 0.9f);
    ReferenceResult r = trace(s, [](const Vec3&) { return std::array<double, 3>{5, 5, 5}; }, 4, 16);
    CHECK(*std::max_element(r.mean.begin(), r.mean.end()) == 0.0);
    CHECK(r.raysTraced == int64_t(s.vertexCount()) * 16 * 5);  // every path runs to the cap
  }
  SECTION("plane, L = max(0, w.y)^n: E = 2 pi / (n + 2), L_out = 2 rho / (n + 2)") {
    SceneData s = pprt_test::toScene(pprt_test::plane(1.0, 20), 0.6f);
    for (int n : {1, 2, 4}) {
      auto sky = [n](const Vec3& w) {
        double l = std::pow(std::max(0.0, w.y), n);
        return std::array<double, 3>{l, l, l};
      };
      ReferenceResult r = trace(s, sky, 2, 256, uint64_t(n));
      const double exact = 2.0 * 0.6 / (n + 2);
      Check c = against(r, 2, [&](size_t) { return exact; });
      INFO("n " << n << ": rms error " << c.rmsError << ", rms standard error " << c.rmsStdError << ", mean error "
                << c.meanError << ", within 3 se " << c.within3);
      CHECK(std::fabs(c.meanError) < 5 * c.rmsStdError / std::sqrt(double(s.vertexCount())));
      CHECK(c.rmsError / c.rmsStdError > 0.85);
      CHECK(c.rmsError / c.rmsStdError < 1.15);
      CHECK(c.within3 > 0.98);
    }
  }
  SECTION("plane, tilted lobe L = max(0, w.a), angle gamma to the normal: E = 2/3 ((pi - gamma) cos gamma + sin gamma)") {
    SceneData s = pprt_test::toScene(pprt_test::plane(1.0, 20), 0.6f);
    for (double gamma : {0.4, 1.2, 2.0}) {
      const Vec3 a(std::sin(gamma), std::cos(gamma), 0.0);
      auto sky = [a](const Vec3& w) {
        double l = std::max(0.0, dot(w, a));
        return std::array<double, 3>{l, 2 * l, 3 * l};
      };
      ReferenceResult r = trace(s, sky, 0, 256, 7);
      const double exact = 0.6 / kPi * clippedCosineProduct(gamma);
      for (int ch = 0; ch < 3; ++ch) {
        double sum = 0;
        for (size_t v = 0; v < s.vertexCount(); ++v) sum += r.value(0, 0, v, ch);
        CHECK(sum / double(s.vertexCount()) == Approx(exact * (ch + 1)).epsilon(0.01));
      }
      Check c = against(r, 0, [&](size_t) { return exact * (0.2126 + 2 * 0.7152 + 3 * 0.0722); });
      INFO("gamma " << gamma << ": rms error " << c.rmsError << ", rms se " << c.rmsStdError);
      CHECK(std::fabs(c.meanError) < 5 * c.rmsStdError / std::sqrt(double(s.vertexCount())));
      CHECK(c.within3 > 0.98);
    }
  }
}

namespace {
// Lat-long map (OpenEXR convention) of f at the texel centres.
EnvironmentMap latLongOf(int width, const std::function<std::array<double, 3>(const Vec3&)>& f) {
  EnvironmentMap env;
  env.layout = EnvLayout::LatLong;
  env.width = width;
  env.height = width / 2;
  env.path = "function";
  env.rgb.resize(size_t(3) * env.width * env.height);
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      double lon = (0.5 - double(x) / (env.width - 1)) * 2 * kPi, lat = (0.5 - double(y) / (env.height - 1)) * kPi;
      auto v = f(Vec3(std::sin(lon) * std::cos(lat), std::sin(lat), std::cos(lon) * std::cos(lat)));
      for (int k = 0; k < 3; ++k) env.rgb[(size_t(y) * env.width + x) * 3 + size_t(k)] = float(v[size_t(k)]);
    }
  return env;
}
}  // namespace

TEST_CASE("reference: MIS is exact in expectation on a map of a cosine lobe and agrees with cosine sampling",
          "[reference]") {
  SECTION("plane under a map of max(0, w.a)^8 (sharp), tilted") {
    SceneData s = pprt_test::toScene(pprt_test::plane(1.0, 20), 0.6f);
    const Vec3 a = normalize(Vec3(0.3, 1.0, -0.2));
    auto lobe = [a](const Vec3& w) {
      double l = std::pow(std::max(0.0, dot(w, a)), 8);
      return std::array<double, 3>{l, l, l};
    };
    EnvironmentMap env = latLongOf(1024, lobe);
    SceneBvh bvh(testDevice()->embree(), s);
    // Exact for the function (the map's bilinear error is ~1e-4 here): the plane sees the whole lobe
    // above it except the part below its horizon, which is small for this tilt: integrate it with
    // the cosine estimator on the function at a high count.
    ReferenceResult exactRun = trace(s, lobe, 0, 1 << 14, 5);
    double exact = 0;
    for (size_t v = 0; v < s.vertexCount(); ++v) exact += exactRun.value(0, 0, v, 3);
    exact /= double(s.vertexCount());
    for (ReferenceSampling mode : {ReferenceSampling::Mis, ReferenceSampling::Cosine}) {
      ReferenceOptions o;
      o.bounces = 1;
      o.samples = 256;
      o.threads = 2;
      o.sampling = mode;
      ReferenceResult r = computeReference(s, bvh, &env, RadianceFunction(), o);
      CHECK(r.sampling == mode);
      Check c = against(r, 1, [&](size_t) { return exact; });
      INFO((mode == ReferenceSampling::Mis ? "MIS" : "cosine") << ": mean error " << c.meanError << " of " << exact
                                                               << ", rms se " << c.rmsStdError);
      CHECK(std::fabs(c.meanError) < 5 * c.rmsStdError / std::sqrt(double(s.vertexCount())) + 2e-4 * exact);
      CHECK(c.within3 > 0.97);
      if (mode == ReferenceSampling::Mis) CHECK(c.rmsStdError < 0.2 * exact);
    }
  }
  SECTION("sphere on a plane (shadow rays, interreflection) under a smooth sky: MIS = cosine") {
    SceneData s = sphereOnPlane();
    EnvironmentMap env = smoothSky();
    SceneBvh bvh(testDevice()->embree(), s);
    ReferenceOptions o;
    o.bounces = 2;
    o.threads = 2;
    o.samples = 256;
    o.sampling = ReferenceSampling::Mis;
    ReferenceResult mis = computeReference(s, bvh, &env, RadianceFunction(), o);
    o.samples = 2048;
    o.sampling = ReferenceSampling::Cosine;
    o.seed = 2;
    ReferenceResult cosine = computeReference(s, bvh, &env, RadianceFunction(), o);
    for (int cap : {0, 2}) {
      double diff = 0, var = 0, z2 = 0;
      size_t n = 0;
      for (size_t v = 0; v < s.vertexCount(); ++v) {
        double sa = mis.error(0, cap, v, 3), sb = cosine.error(0, cap, v, 3);
        double d = mis.value(0, cap, v, 3) - cosine.value(0, cap, v, 3);
        diff += d;
        var += sa * sa + sb * sb;
        z2 += d * d / (sa * sa + sb * sb);
        ++n;
      }
      double z = diff / std::sqrt(var), zRms = std::sqrt(z2 / double(n));
      INFO("cap " << cap << ": aggregate z " << z << ", per-vertex z rms " << zRms);
      CHECK(std::fabs(z) < 4.0);
      CHECK(zRms > 0.8);
      CHECK(zRms < 1.25);
    }
  }
  SECTION("plane under the default sky (a small bright sun): MIS against the exact cell integral") {
    // The sun makes the cosine estimator heavy-tailed (its mean and variance are then unreliable at
    // any affordable count); MIS is checked against sum_j L_j F(N, j) with level-7 cell means and
    // exact clipped-cosine weights, equal to the map's integral up to the texel-vs-bilinear
    // difference (~1e-3).
    SceneData s = pprt_test::toScene(pprt_test::plane(1.0, 20), 0.5f);
    EnvironmentMap env = defaultSky();
    const int level = 7;
    const CellLevel& cl = cellLevel(level);
    std::vector<float> light = projectEnvironment(env, level);
    double exact = 0;
    for (int64_t j = 0; j < cl.count; ++j) {
      const float* L = &light[size_t(3 * j)];
      exact += luminance(L[0], L[1], L[2]) * clippedCosine(cl, j, Vec3(0, 1, 0));
    }
    exact *= 0.5 / kPi;
    SceneBvh bvh(testDevice()->embree(), s);
    ReferenceOptions o;
    o.bounces = 0;
    o.threads = 2;
    o.samples = 256;
    ReferenceResult mis = computeReference(s, bvh, &env, RadianceFunction(), o);
    REQUIRE(mis.sampling == ReferenceSampling::Mis);
    Check c = against(mis, 0, [&](size_t) { return exact; });
    INFO("mean error " << c.meanError << " of " << exact << ", rms se " << c.rmsStdError << ", rms error " << c.rmsError);
    CHECK(std::fabs(c.meanError) < 5 * c.rmsStdError / std::sqrt(double(s.vertexCount())) + 2e-3 * exact);
    CHECK(c.rmsError / c.rmsStdError == Approx(1.0).epsilon(0.15));
    CHECK(c.rmsStdError < 0.05 * exact);
  }
}

TEST_CASE("reference: the error shrinks like 1/sqrt(spp)", "[reference]") {
  SceneData s = pprt_test::toScene(pprt_test::plane(1.0, 30), 0.5f);
  const Vec3 a = normalize(Vec3(0.5, 1.0, 0.2));
  auto sky = [a](const Vec3& w) {
    double l = std::pow(std::max(0.0, dot(w, a)), 3);
    return std::array<double, 3>{l, l, l};
  };
  // The exact value: integral of max(0, a.w)^3 (w.y) over the upper hemisphere, by the plane's own
  // closed form is not simple; use the reference's mean over all vertices at a high sample count.
  ReferenceResult hi = trace(s, sky, 0, 4096, 99);
  double exact = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v) exact += hi.value(0, 0, v, 3);
  exact /= double(s.vertexCount());  // its error: ~1/sqrt(961 * 4096) relative to one path's spread
  Check c64 = against(trace(s, sky, 0, 64, 1), 0, [&](size_t) { return exact; });
  Check c256 = against(trace(s, sky, 0, 256, 2), 0, [&](size_t) { return exact; });
  Check c1024 = against(trace(s, sky, 0, 1024, 3), 0, [&](size_t) { return exact; });
  INFO("rms error 64: " << c64.rmsError << ", 256: " << c256.rmsError << ", 1024: " << c1024.rmsError);
  CHECK(c64.rmsError / c256.rmsError == Approx(2.0).epsilon(0.1));
  CHECK(c256.rmsError / c1024.rmsError == Approx(2.0).epsilon(0.1));
  // The reported standard errors follow the same law and match the measured error.
  CHECK(c64.rmsStdError / c256.rmsStdError == Approx(2.0).epsilon(0.05));
  CHECK(c256.rmsError / c256.rmsStdError == Approx(1.0).epsilon(0.1));
}

TEST_CASE("reference: an integrating sphere (inside of a sphere, a cap open to a constant sky) is closed form",
          "[reference]") {
  // Inside a sphere every point sees every area element with the same form factor dA / (4 pi R^2),
  // so with the open cap of area fraction f under L0 = 1 the radiance is uniform:
  // L_b = rho f sum_{k=0..b} (rho (1 - f))^k. The mesh is an icosphere (faceting costs ~0.3%).
  Mesh ball = pprt_test::icosphere(4, 1.0);
  Mesh m;
  m.positions = ball.positions;
  double removed = 0, total = 0;
  for (size_t t = 0; t < ball.triangles.size(); t += 3) {
    Vec3 p[3];
    for (int k = 0; k < 3; ++k) {
      const float* q = &ball.positions[3 * ball.triangles[t + k]];
      p[k] = Vec3(q[0], q[1], q[2]);
    }
    double area = 0.5 * length(cross(p[1] - p[0], p[2] - p[0]));
    total += area;
    Vec3 c = (p[0] + p[1] + p[2]) / 3.0;
    if (c.y / length(c) > 0.95) {
      removed += area;
      continue;
    }
    m.triangles.insert(m.triangles.end(), {ball.triangles[t], ball.triangles[t + 2], ball.triangles[t + 1]});  // inward
  }
  const double f = removed / total, rho = 0.9;
  SceneData s = pprt_test::toScene(m, float(rho));
  ReferenceResult r = trace(s, [](const Vec3&) { return std::array<double, 3>{1, 1, 1}; }, 24, 96);
  for (int cap : {0, 1, 4, 24}) {
    double exact = 0;
    for (int k = 0; k <= cap; ++k) exact += double(float(rho)) * f * std::pow(double(float(rho)) * (1 - f), k);
    double mean = 0, var = 0;
    size_t n = 0;
    for (size_t v = 0; v < s.vertexCount(); ++v)
      if (r.valid[v]) {
        mean += r.value(0, cap, v, 3);
        var += std::pow(r.error(0, cap, v, 3), 2);
        ++n;
      }
    mean /= double(n);
    double se = std::sqrt(var) / double(n);
    INFO("cap " << cap << ": reference " << mean << " +- " << se << ", closed form " << exact << " (f = " << f << ")");
    CHECK(std::fabs(mean - exact) < 4 * se + 0.005 * exact);
  }
}

TEST_CASE("reference: bit-identical on 1 and 2 threads and across runs", "[reference]") {
  SceneData s = sphereOnPlane();
  EnvironmentMap env = defaultSky();  // with its sun: the noisy case
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = 3;
  o.samples = 16;
  o.cellLevels = {2};
  std::vector<ReferenceResult> runs;
  for (int threads : {1, 2, 2}) {
    o.threads = threads;
    runs.push_back(computeReference(s, bvh, &env, RadianceFunction(), o));
  }
  for (size_t i = 1; i < runs.size(); ++i) {
    REQUIRE(runs[i].mean.size() == runs[0].mean.size());
    CHECK(std::memcmp(runs[i].mean.data(), runs[0].mean.data(), runs[0].mean.size() * sizeof(double)) == 0);
    CHECK(std::memcmp(runs[i].stdError.data(), runs[0].stdError.data(), runs[0].stdError.size() * sizeof(double)) == 0);
    CHECK(runs[i].raysTraced == runs[0].raysTraced);
  }
  // Another seed gives other samples.
  o.seed = 2;
  ReferenceResult other = computeReference(s, bvh, &env, RadianceFunction(), o);
  CHECK(std::memcmp(other.mean.data(), runs[0].mean.data(), other.mean.size() * sizeof(double)) != 0);
}

TEST_CASE("reference: caps share their paths; cell-mean and interpolation probes are consistent", "[reference]") {
  SceneData s = sphereOnPlane();
  EnvironmentMap env = smoothSky();
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = 3;
  o.samples = 64;
  o.threads = 2;
  o.cellLevels = {1, 4};
  ReferenceResult r = computeReference(s, bvh, &env, RadianceFunction(), o);
  REQUIRE(r.lightings == 3);
  size_t increasing = 0, total = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    if (!r.valid[v]) continue;
    ++total;
    bool ok = true;
    for (int cap = 1; cap <= 3; ++cap) ok &= r.value(0, cap, v, 3) >= r.value(0, cap - 1, v, 3);
    increasing += ok;
    // The truncation difference of the top cap is exactly 0.
    CHECK(r.diffError[r.index(0, 3, v, 3)] == 0.0);
  }
  CHECK(increasing == total);  // adding a bounce never removes energy (on the same paths)
  // Finer cells approach the point lookup.
  ErrorStats coarse = referenceDifference(r, 1, 3), fine = referenceDifference(r, 2, 3);
  INFO("lighting resolution: level 1 " << coarse.relRmse << ", level 4 " << fine.relRmse);
  CHECK(fine.relRmseRaw < coarse.relRmseRaw);

  // The interpolation probe: on a convex mesh (nothing hit) it equals the point lighting exactly.
  SceneData ball = pprt_test::toScene(pprt_test::icosphere(2), 0.8f);
  SceneBvh ballBvh(testDevice()->embree(), ball);
  ReferenceOptions po = o;
  po.cellLevels.clear();
  ReferenceResult first = computeReference(ball, ballBvh, &env, RadianceFunction(), po);
  std::vector<double> from = first.point();
  po.interpolateFrom = &from;
  ReferenceResult probe = computeReference(ball, ballBvh, &env, RadianceFunction(), po);
  REQUIRE(probe.interpolationSlot() == 1);
  for (size_t v = 0; v < ball.vertexCount(); ++v)
    for (int cap = 0; cap <= 3; ++cap) CHECK(probe.value(1, cap, v, 3) == probe.value(0, cap, v, 3));
  // On a sphere over a plane it is not exact, and it converges as the mesh is refined (the bake's
  // vertex-interpolation error); with the same paths the traced slot is unchanged.
  double previous = 1e300;
  for (int refine : {0, 1}) {
    Mesh m = pprt_test::merge(pprt_test::plane(2.0, 10 << (2 * refine)),
                              pprt_test::translate(pprt_test::icosphere(2 + refine, 0.6), 0.0, 0.65, 0.0));
    SceneData sc = pprt_test::toScene(m, 0.8f);
    SceneBvh scBvh(testDevice()->embree(), sc);
    ReferenceOptions io;
    io.bounces = 3;
    io.samples = 128;
    io.threads = 2;
    ReferenceResult base = computeReference(sc, scBvh, &env, RadianceFunction(), io);
    std::vector<double> baseFrom = base.point();
    io.interpolateFrom = &baseFrom;
    ReferenceResult withProbe = computeReference(sc, scBvh, &env, RadianceFunction(), io);
    CHECK(std::memcmp(withProbe.mean.data(), base.mean.data(), base.mean.size() * sizeof(double)) == 0);
    ErrorStats interp = referenceDifference(withProbe, 1, 3);
    INFO("vertex interpolation, sphere on plane, refinement " << refine << ": " << interp.relRmse << " (raw "
                                                               << interp.relRmseRaw << ")");
    CHECK(interp.relRmseRaw < previous);
    CHECK(interp.relRmseRaw < 0.25);
    previous = interp.relRmseRaw;
  }
}

TEST_CASE("reference: the bake agrees where its own errors are small", "[reference][transport]") {
  // A constant sky: no lighting-resolution error; what is left is one visibility ray per cell and
  // vertex interpolation in IR, both small at level 4 on this smooth scene.
  SceneData s = sphereOnPlane();
  EnvironmentMap env = loadEnvironment("constant:1,1,1");
  BakeOptions bo;
  bo.level = 4;
  bo.bounces = 2;
  bo.adaptive = false;
  bo.threads = 2;
  BakeResult b = runBake(testDevice(), std::make_shared<SceneData>(s), bo, {});
  std::vector<float> bakeRgb = relightHost(*b.transport, projectEnvironment(env, 4));
  SceneBvh bvh(testDevice()->embree(), s);
  ReferenceOptions o;
  o.bounces = 2;
  o.samples = 1024;
  o.threads = 2;
  ReferenceResult r = computeReference(s, bvh, &env, RadianceFunction(), o);
  ErrorStats e = compareToReference(bakeRgb, r, 0, 2);
  INFO("rel RMSE " << e.relRmse << " (raw " << e.relRmseRaw << "), bias " << e.bias << ", p99 " << e.p99 << ", outside 3 se "
                   << e.outside3Sigma);
  CHECK(e.relRmse < 0.025);
  CHECK(std::fabs(e.bias) < 0.008);
}

TEST_CASE("reference: C API and the scene radiance PLY", "[reference][api]") {
  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  Mesh m = pprt_test::icosphere(2);
  PPRTScene scene = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                 m.triangles.size() / 3, nullptr, &scene) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetSceneAlbedo(scene, 0.5f, 0.25f, 1.0f) == PPRT_ERROR_NONE);
  PPRTEnvironment env = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "constant:2,2,2", &env) == PPRT_ERROR_NONE);
  const size_t n = m.positions.size();
  std::vector<float> rgb(n, -1.0f), se(n, -1.0f);
  CHECK(pprtReferenceRadiance(scene, env, 1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(), n) == PPRT_ERROR_INVALID_OPERATION);
  REQUIRE(pprtCommitEnvironment(env) == PPRT_ERROR_NONE);
  CHECK(pprtReferenceRadiance(nullptr, env, 1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(), n) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReferenceRadiance(scene, nullptr, 1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(), n) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReferenceRadiance(scene, env, 1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, nullptr, se.data(), n) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReferenceRadiance(scene, env, 1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(), n - 3) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReferenceRadiance(scene, env, -1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(), n) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReferenceRadiance(scene, env, 1, 1, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(), n) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReferenceRadiance(scene, env, 1, 8, 1, PPRTReferenceSampling(7), 0, rgb.data(), se.data(), n) ==
        PPRT_ERROR_INVALID_ARGUMENT);
  // MIS needs an image map to sample.
  CHECK(pprtReferenceRadiance(scene, env, 1, 8, 1, PPRT_REFERENCE_SAMPLING_MIS, 0, rgb.data(), se.data(), n) ==
        PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(!pprt_test::errorMessage(dev).empty());
  CHECK(rgb[0] == -1.0f);  // untouched on failure
  REQUIRE(pprtReferenceRadiance(scene, env, 1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), se.data(), n) == PPRT_ERROR_NONE);
  for (size_t v = 0; v < n / 3; ++v) {
    CHECK(rgb[3 * v] == Approx(1.0).epsilon(1e-6));
    CHECK(rgb[3 * v + 1] == Approx(0.5).epsilon(1e-6));
    CHECK(rgb[3 * v + 2] == Approx(2.0).epsilon(1e-6));
    CHECK(se[3 * v] < 1e-6f);
  }
  REQUIRE(pprtReferenceRadiance(scene, env, 1, 8, 1, PPRT_REFERENCE_SAMPLING_AUTO, 0, rgb.data(), nullptr, n) == PPRT_ERROR_NONE);
  std::string path = pprt_test::tempDir() + "/ref.ply";
  CHECK(pprtSaveSceneRadiancePLY(scene, rgb.data(), n - 1, path.c_str()) == PPRT_ERROR_INVALID_ARGUMENT);
  std::vector<float> bad = rgb;
  bad[4] = NAN;
  CHECK(pprtSaveSceneRadiancePLY(scene, bad.data(), n, path.c_str()) == PPRT_ERROR_INVALID_ARGUMENT);
  REQUIRE(pprtSaveSceneRadiancePLY(scene, rgb.data(), n, path.c_str()) == PPRT_ERROR_NONE);
  std::ifstream in(path, std::ios::binary);
  std::string header;
  std::getline(in, header);
  CHECK(header == "ply");
  CHECK(pprtReleaseEnvironment(env) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseScene(scene) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseDevice(dev) == PPRT_ERROR_NONE);
}

