// SH exports (lib/sh, pprtProjectTransportSH, pprtProjectEnvironmentSH): the basis against its
// closed forms and an independent quadrature, the cell means against exact cell integrals, the SH
// dot product against relighting, environment projections against maps of known SH content, and
// the real probes against shared/data/reference/sh9_lighting.json.
#include <catch2/catch.hpp>

#include <ImfChannelList.h>
#include <ImfEnvmap.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>
#include <ImfStandardAttributes.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "api_util.h"
#include "pprt/pprt.h"
#include "pprt/pprt.hpp"
#include "sh/sh_basis.h"
#include "sphere/cells.h"
#include "support.h"

using namespace pprt;

namespace {

const double kPi4 = 4 * kPi;

// Closed forms of R&H 2001 / Sloan 2008 ("Stupid SH tricks", without the Condon-Shortley phase) for
// bands 0..3, written out independently of the recurrence.
std::vector<double> closedForms(double x, double y, double z) {
  const double k0 = std::sqrt(1 / kPi4), k1 = std::sqrt(3 / kPi4), k2 = std::sqrt(15 / kPi4),
               k20 = std::sqrt(5 / (16 * kPi)), k22 = std::sqrt(15 / (16 * kPi)), k33 = std::sqrt(35 / (32 * kPi)),
               k32 = std::sqrt(105 / kPi4), k31 = std::sqrt(21 / (32 * kPi)), k30 = std::sqrt(7 / (16 * kPi)),
               k32b = std::sqrt(105 / (16 * kPi));
  return {k0,
          k1 * y, k1 * z, k1 * x,
          k2 * x * y, k2 * y * z, k20 * (3 * z * z - 1), k2 * x * z, k22 * (x * x - y * y),
          k33 * y * (3 * x * x - y * y), k32 * x * y * z, k31 * y * (5 * z * z - 1), k30 * z * (5 * z * z - 3),
          k31 * x * (5 * z * z - 1), k32b * z * (x * x - y * y), k33 * x * (x * x - 3 * y * y)};
}

Vec3 randomDirection(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return normalize(Vec3(n(rng), n(rng), n(rng)));
}

// Gauss-Legendre nodes and weights on [-1, 1] by Newton's method on P_n (the test's own).
void gaussLegendre(int n, std::vector<double>* x, std::vector<double>* w) {
  x->resize(size_t(n));
  w->resize(size_t(n));
  for (int i = 0; i < n; ++i) {
    double t = std::cos(kPi * (i + 0.75) / (n + 0.5)), dp = 0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = t;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * t * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (t * p1 - p0) / (t * t - 1);
      const double step = p1 / dp;
      t -= step;
      if (std::fabs(step) < 1e-15) break;
    }
    (*x)[size_t(i)] = t;
    (*w)[size_t(i)] = 2 / ((1 - t * t) * dp * dp);
  }
}

struct Fixture {
  PPRTDevice dev = nullptr;
  Fixture() { REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE); }
  ~Fixture() { pprtReleaseDevice(dev); }
  std::string message() const { return pprt_test::errorMessage(dev); }
};

// A self-shadowing scene (bumps on a ground plane), baked: grey albedo or per-vertex RGB.
PPRTTransport bakeScene(PPRTDevice dev, int level, bool rgb) {
  const pprt_test::Mesh m = pprt_test::bumpy(1, true);
  const size_t nv = m.positions.size() / 3;
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, m.positions.data(), nv, m.triangles.data(), m.triangles.size() / 3, nullptr, &s) ==
          PPRT_ERROR_NONE);
  if (rgb) {
    std::vector<float> albedo(3 * nv);
    for (size_t v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) albedo[3 * v + size_t(c)] = float(0.3 + 0.2 * c + 0.1 * std::sin(double(v + c)));
    REQUIRE(pprtSetSceneVertexAlbedo(s, albedo.data()) == PPRT_ERROR_NONE);
  }
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "level", level) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "bounces", 2) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(b, &t) == PPRT_ERROR_NONE);
  pprtReleaseBake(b);
  pprtReleaseScene(s);
  return t;
}

int64_t transportInt(PPRTTransport t, const char* name) {
  int64_t v = 0;
  REQUIRE(pprtGetTransportInt(t, name, &v) == PPRT_ERROR_NONE);
  return v;
}

std::vector<float> transportSH(PPRTTransport t, int order) {
  std::vector<float> out(size_t(transportInt(t, "vertices")) * size_t(order * order) * 3);
  REQUIRE(pprtProjectTransportSH(t, order, out.data(), out.size()) == PPRT_ERROR_NONE);
  return out;
}

// A float lat-long OpenEXR (envmap attribute set) of radiance f(direction), each texel holding f at
// its centre's direction as OpenEXR's LatLongMap gives it.
void writeLatLong(const std::string& path, int w, int h, const std::function<std::array<double, 3>(const Vec3&)>& f) {
  std::vector<float> rgb(size_t(3) * w * h);
  const Imath::Box2i dw(Imath::V2i(0, 0), Imath::V2i(w - 1, h - 1));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Imath::V3f d = Imf::LatLongMap::direction(dw, Imath::V2f(float(x), float(y)));
      const auto v = f(normalize(Vec3(d.x, d.y, d.z)));
      for (int c = 0; c < 3; ++c) rgb[3 * (size_t(y) * w + x) + size_t(c)] = float(v[size_t(c)]);
    }
  Imf::Header header(w, h);
  Imf::addEnvmap(header, Imf::ENVMAP_LATLONG);
  const char* names[3] = {"R", "G", "B"};
  Imf::FrameBuffer fb;
  for (int c = 0; c < 3; ++c) {
    header.channels().insert(names[c], Imf::Channel(Imf::FLOAT));
    fb.insert(names[c], Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(rgb.data() + c), 3 * sizeof(float),
                                   size_t(3) * w * sizeof(float)));
  }
  Imf::OutputFile file(path.c_str(), header);
  file.setFrameBuffer(fb);
  file.writePixels(h);
}

PPRTEnvironment openEnvironment(PPRTDevice dev, const std::string& spec, double rotate = 0) {
  PPRTEnvironment e = nullptr;
  REQUIRE(pprtNewEnvironment(dev, spec.c_str(), &e) == PPRT_ERROR_NONE);
  if (rotate != 0) REQUIRE(pprtSetEnvironmentFloat(e, "rotate", rotate) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(e) == PPRT_ERROR_NONE);
  return e;
}

std::vector<float> environmentSH(PPRTEnvironment e, int order) {
  std::vector<float> out(size_t(order * order) * 3);
  REQUIRE(pprtProjectEnvironmentSH(e, order, out.data(), out.size()) == PPRT_ERROR_NONE);
  return out;
}

}  // namespace

TEST_CASE("the SH basis is R&H's real SH in the world frame, bands 0..3 as their closed forms", "[sh]") {
  std::mt19937 rng(7);
  std::vector<double> y(size_t(shCount(kMaxShOrder)));
  double worst = 0;
  for (int k = 0; k < 200; ++k) {
    const Vec3 d = randomDirection(rng);
    evalSH(kMaxShOrder, d, y.data());
    const std::vector<double> ref = closedForms(d.x, d.y, d.z);
    for (size_t i = 0; i < ref.size(); ++i) worst = std::max(worst, std::fabs(y[i] - ref[i]));
  }
  CHECK(worst < 1e-12);
  // The published 6-digit constants (R&H 2001, eq. 3), at directions that isolate them.
  evalSH(3, Vec3(0, 1, 0), y.data());
  CHECK(y[0] == Approx(0.282095).margin(1e-6));
  CHECK(y[1] == Approx(0.488603).margin(1e-6));  // Y1-1 = 0.488603 y: +Y up is R&H's y
  CHECK(y[8] == Approx(-0.546274).margin(1e-6));
  evalSH(3, Vec3(0, 0, 1), y.data());
  CHECK(y[2] == Approx(0.488603).margin(1e-6));
  CHECK(y[6] == Approx(2 * 0.315392).margin(1e-6));
  evalSH(3, normalize(Vec3(1, 0, 1)), y.data());
  CHECK(y[3] == Approx(0.488603 / std::sqrt(2.0)).margin(1e-6));
  CHECK(y[7] == Approx(1.092548 / 2).margin(1e-6));
  // A lower order is a prefix of a higher one.
  std::vector<double> low(4);
  const Vec3 d = randomDirection(rng);
  evalSH(2, d, low.data());
  evalSH(kMaxShOrder, d, y.data());
  for (size_t i = 0; i < 4; ++i) CHECK(low[i] == y[i]);
}

TEST_CASE("the SH basis is orthonormal up to order 10", "[sh]") {
  // Gauss-Legendre in z (16 nodes) times 40 equal steps in phi integrates the products of two band-9
  // functions (polynomials of degree 18) exactly.
  std::vector<double> zs, ws;
  gaussLegendre(16, &zs, &ws);
  const int n = shCount(kMaxShOrder), nphi = 40;
  std::vector<double> gram(static_cast<size_t>(n * n), 0.0), y(static_cast<size_t>(n));
  for (size_t a = 0; a < zs.size(); ++a)
    for (int p = 0; p < nphi; ++p) {
      const double phi = 2 * kPi * (p + 0.3) / nphi, r = std::sqrt(1 - zs[a] * zs[a]);
      evalSH(kMaxShOrder, Vec3(r * std::cos(phi), r * std::sin(phi), zs[a]), y.data());
      const double w = ws[a] * 2 * kPi / nphi;
      for (int i = 0; i < n; ++i)
        for (int k = 0; k < n; ++k) gram[size_t(i * n + k)] += w * y[size_t(i)] * y[size_t(k)];
    }
  double worst = 0;
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < n; ++k) worst = std::max(worst, std::fabs(gram[size_t(i * n + k)] - (i == k ? 1.0 : 0.0)));
  CHECK(worst < 1e-12);
}

TEST_CASE("cell means of band 1 are the cells' exact vector irradiance over their solid angle", "[sh]") {
  // W_j = integral over cell j of w dw, from Lambert's formula (lib/sphere): independent of the quadrature.
  const double c1 = std::sqrt(3 / kPi4);
  for (int level = 0; level <= 5; ++level) {
    const CellLevel& cl = cellLevel(level);
    const std::vector<float>& ybar = shCellMeans(level, 2);
    REQUIRE(ybar.size() == size_t(cl.count) * 4);
    double worst = 0;
    for (int64_t j = 0; j < cl.count; ++j) {
      const double* W = &cl.vectorIrradiance[size_t(3 * j)];
      const double omega = cl.solidAngle[size_t(j)];
      const float* y = &ybar[size_t(4 * j)];
      worst = std::max({worst, std::fabs(y[0] - std::sqrt(1 / kPi4)), std::fabs(y[1] - c1 * W[1] / omega),
                        std::fabs(y[2] - c1 * W[2] / omega), std::fabs(y[3] - c1 * W[0] / omega)});
    }
    INFO("level " << level);
    CHECK(worst < 1e-7);  // float rounding of values up to 0.49
  }
}

TEST_CASE("cell means integrate to the sphere's integral and nest across levels", "[sh]") {
  for (int order : {2, 5, 10}) {
    const int n = shCount(order);
    for (int level = 0; level <= 4; ++level) {
      const CellLevel& cl = cellLevel(level);
      const std::vector<float>& ybar = shCellMeans(level, order);
      // sum_j Ybar_ij Omega_j = integral of Y_i = sqrt(4 pi) delta_i0.
      double worst = 0;
      for (int i = 0; i < n; ++i) {
        double s = 0;
        for (int64_t j = 0; j < cl.count; ++j) s += double(ybar[size_t(j * n + i)]) * cl.solidAngle[size_t(j)];
        worst = std::max(worst, std::fabs(s - (i == 0 ? std::sqrt(kPi4) : 0.0)));
      }
      INFO("order " << order << " level " << level);
      CHECK(worst < 1e-6);
      if (level == 0) continue;
      // A parent's mean is the Omega-weighted mean of its children's (cells 4j..4j+3): the coarse
      // level (8 x 8 squares per face) and the fine one (squares per cell) are separate quadratures.
      const CellLevel& pl = cellLevel(level - 1);
      const std::vector<float>& pbar = shCellMeans(level - 1, order);
      double nest = 0;
      for (int64_t p = 0; p < pl.count; ++p)
        for (int i = 0; i < n; ++i) {
          double s = 0;
          for (int64_t c = 4 * p; c < 4 * p + 4; ++c) s += double(ybar[size_t(c * n + i)]) * cl.solidAngle[size_t(c)];
          nest = std::max(nest, std::fabs(s / pl.solidAngle[size_t(p)] - double(pbar[size_t(p * n + i)])));
        }
      CHECK(nest < 1e-6);
    }
  }
}

TEST_CASE("the SH dot product equals relighting the dense transport with the same band-limited light", "[sh]") {
  Fixture f;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (bool rgb : {false, true}) {
    const int level = 2;
    PPRTTransport t = bakeScene(f.dev, level, rgb);
    const size_t nv = size_t(transportInt(t, "vertices")), cells = size_t(transportInt(t, "cells"));
    const size_t channels = size_t(transportInt(t, "channels"));
    REQUIRE(channels == (rgb ? 3u : 1u));
    std::vector<float> T(channels * nv * cells);
    REQUIRE(pprtReadTransport(t, T.data(), T.size()) == PPRT_ERROR_NONE);
    for (int order : {2, 3, 10}) {
      const size_t n = size_t(shCount(order));
      std::vector<double> l(n * 3);
      for (double& v : l) v = u(rng);
      // The light's cell means, Lbar_j = sum_i l_i Ybar_ij.
      const std::vector<float>& ybar = shCellMeans(level, order);
      std::vector<float> light(cells * 3);
      for (size_t j = 0; j < cells; ++j)
        for (size_t c = 0; c < 3; ++c) {
          double s = 0;
          for (size_t i = 0; i < n; ++i) s += l[3 * i + c] * double(ybar[j * n + i]);
          light[3 * j + c] = float(s);
        }
      std::vector<float> relit(3 * nv);
      REQUIRE(pprtRelightArray(t, light.data(), light.size(), relit.data(), relit.size()) == PPRT_ERROR_NONE);
      const std::vector<float> sh = transportSH(t, order);
      double worst = 0, largest = 0;
      for (size_t v = 0; v < nv; ++v)
        for (size_t c = 0; c < 3; ++c) {
          double dotp = 0, scale = 0;
          for (size_t i = 0; i < n; ++i) dotp += double(sh[(v * n + i) * 3 + c]) * l[3 * i + c];
          const size_t cc = channels == 1 ? 0 : c;
          for (size_t j = 0; j < cells; ++j) scale += std::fabs(T[(cc * nv + v) * cells + j] * light[3 * j + c]);
          // Float rounding of both sums, relative to the sum of the magnitudes they add.
          worst = std::max(worst, std::fabs(dotp - relit[3 * v + c]) / std::max(scale, 1e-30));
          largest = std::max(largest, std::fabs(double(relit[3 * v + c])));
          if (channels == 1 && c > 0) REQUIRE(sh[(v * n) * 3 + c] == sh[(v * n) * 3]);
        }
      INFO((rgb ? "RGB" : "grey") << " transport, order " << order);
      CHECK(largest > 0.05);  // the light reaches the scene: the comparison is not of zeros
      CHECK(worst < 2e-6);
    }
    pprtReleaseTransport(t);
  }
}

TEST_CASE("an unoccluded vertex's SH transfer is the clamped cosine's (R&H 2001)", "[sh]") {
  // A convex mesh: T = rho/pi F(N, j), so t_i = rho/pi * sum_j F(N, j) Ybar_ij, which tends to
  // rho/pi * A_l * Y_i(N) with A_0 = pi, A_1 = 2pi/3, A_2 = pi/4 as the cells shrink; band 0 is exact
  // at any level (sum_j F = pi). Checks the frame: N's x, y, z land on coefficients 3, 1, 2.
  Fixture f;
  const pprt_test::Mesh m = pprt_test::icosphere(2);
  const size_t nv = m.positions.size() / 3;
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(f.dev, m.positions.data(), nv, m.triangles.data(), m.triangles.size() / 3, nullptr, &s) ==
          PPRT_ERROR_NONE);
  REQUIRE(pprtSetSceneAlbedo(s, 0.5f, 0.5f, 0.5f) == PPRT_ERROR_NONE);
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "level", 4) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(b, &t) == PPRT_ERROR_NONE);
  std::vector<float> normals(3 * nv);
  REQUIRE(pprtGetTransportFloats(t, "normals", normals.data(), normals.size()) == PPRT_ERROR_NONE);
  const std::vector<float> sh = transportSH(t, 3);
  double worst0 = 0, worst12 = 0;
  std::vector<double> y(9);
  for (size_t v = 0; v < nv; ++v) {
    evalSH(3, normalize(Vec3(normals[3 * v], normals[3 * v + 1], normals[3 * v + 2])), y.data());
    const float* tv = &sh[v * 9 * 3];
    worst0 = std::max(worst0, std::fabs(tv[0] - 0.5 * y[0]));
    for (int i = 1; i < 9; ++i) {
      const double a = i < 4 ? 2.0 / 3.0 : 0.25;  // A_l / pi
      worst12 = std::max(worst12, std::fabs(tv[3 * i] - 0.5 * a * y[size_t(i)]));
    }
  }
  CHECK(worst0 < 1e-6);
  // The level-4 cells' discretisation of the cosine lobe: per cell the covariance of N.w and Y_i,
  // ~Omega_j (cell width)^2 / 12, summed over a hemisphere, ~1e-3 of values up to 0.16 (measured 3.6e-4).
  CHECK(worst12 < 1e-3);
  pprtReleaseTransport(t);
  pprtReleaseBake(b);
  pprtReleaseScene(s);
}

TEST_CASE("the environment projection recovers the SH coefficients of a band-limited map", "[sh]") {
  Fixture f;
  const std::string dir = pprt_test::tempDir();
  const double c1 = std::sqrt(3 / kPi4), c2 = std::sqrt(15 / kPi4), c33 = std::sqrt(35 / (32 * kPi));
  // Per channel: 1 + 0.5 y;  1 + 0.25 x + 0.3 x z;  0.8 - 0.4 z + 0.2 x (x^2 - 3 y^2) (band 3).
  const std::string path = dir + "/band_limited.exr";
  writeLatLong(path, 512, 256, [](const Vec3& d) {
    return std::array<double, 3>{1 + 0.5 * d.y, 1 + 0.25 * d.x + 0.3 * d.x * d.z,
                                 0.8 - 0.4 * d.z + 0.2 * d.x * (d.x * d.x - 3 * d.y * d.y)};
  });
  const int order = 5;
  std::vector<double> expected(25 * 3, 0.0);
  const double s = std::sqrt(kPi4);
  expected[0] = s;
  expected[1] = s;
  expected[2] = 0.8 * s;
  expected[3 * 1 + 0] = 0.5 / c1;   // y = Y1 / c1
  expected[3 * 3 + 1] = 0.25 / c1;  // x = Y3 / c1
  expected[3 * 7 + 1] = 0.3 / c2;   // x z = Y7 / c2
  expected[3 * 2 + 2] = -0.4 / c1;  // z = Y2 / c1
  expected[3 * 15 + 2] = 0.2 / c33;
  PPRTEnvironment e = openEnvironment(f.dev, path);
  const std::vector<float> l = environmentSH(e, order);
  // The map holds L at texel centres, so its exact integral differs from the band-limited L's by the
  // midpoint rule's error on a texel (h = 2 pi / 511): ~h^2/24 l(l+1) relative, 8e-5 in band 3, so
  // ~3e-4 of coefficients up to 3.5 (measured 4e-5).
  double worst = 0;
  for (size_t k = 0; k < expected.size(); ++k) worst = std::max(worst, std::fabs(l[k] - expected[k]));
  CHECK(worst < 5e-4);
  pprtReleaseEnvironment(e);

  // Rotating the map by +90 degrees about +Y takes +Z to +X: the z coefficient moves to x (Y3).
  const std::string zmap = dir + "/z.exr";
  writeLatLong(zmap, 256, 128, [](const Vec3& d) { return std::array<double, 3>{1 + 0.5 * d.z, 1, 1}; });
  PPRTEnvironment r = openEnvironment(f.dev, zmap, 90);
  const std::vector<float> lr = environmentSH(r, 2);
  CHECK(lr[3 * 3] == Approx(0.5 / c1).margin(3e-3));
  CHECK(std::fabs(lr[3 * 2]) < 3e-3);
  CHECK(std::fabs(lr[3 * 1]) < 3e-3);
  pprtReleaseEnvironment(r);

  // A constant sky: exactly L sqrt(4 pi) in coefficient 0, scale applied.
  PPRTEnvironment k = nullptr;
  REQUIRE(pprtNewEnvironment(f.dev, "constant:1,2,3", &k) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetEnvironmentFloat(k, "scale", 2.0) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(k) == PPRT_ERROR_NONE);
  const std::vector<float> lk = environmentSH(k, 3);
  for (int c = 0; c < 3; ++c) CHECK(lk[size_t(c)] == Approx(2 * (c + 1) * s).epsilon(1e-6));
  for (size_t i = 3; i < lk.size(); ++i) CHECK(lk[i] == 0.0f);
  pprtReleaseEnvironment(k);
}

TEST_CASE("concurrent SH projections of one transport agree with a lone one", "[sh]") {
  // The first use of a (level, order) computes its cell means under the cache's lock; other threads
  // wait for it. Workers record, the main thread checks (Catch2 is not thread-safe).
  Fixture f;
  PPRTTransport t = bakeScene(f.dev, 3, false);
  const size_t nv = size_t(transportInt(t, "vertices"));
  std::vector<std::vector<float>> got(4, std::vector<float>(nv * 64 * 3));
  std::vector<PPRTError> codes(4, PPRT_ERROR_UNKNOWN);
  std::vector<std::thread> pool;
  for (size_t k = 0; k < got.size(); ++k)
    pool.emplace_back([&, k] { codes[k] = pprtProjectTransportSH(t, 8, got[k].data(), got[k].size()); });
  for (auto& th : pool) th.join();
  const std::vector<float> lone = transportSH(t, 8);
  for (size_t k = 0; k < got.size(); ++k) {
    CHECK(codes[k] == PPRT_ERROR_NONE);
    CHECK(got[k] == lone);
  }
  pprtReleaseTransport(t);
}

TEST_CASE("SH calls reject bad orders, counts and handles, naming the value", "[sh]") {
  Fixture f;
  PPRTTransport t = bakeScene(f.dev, 0, false);
  const size_t nv = size_t(transportInt(t, "vertices"));
  std::vector<float> buf(nv * 121 * 3);
  for (int order : {1, 11, 0, -3}) {
    CHECK(pprtProjectTransportSH(t, order, buf.data(), nv * size_t(std::max(order, 0) * std::max(order, 0)) * 3) ==
          PPRT_ERROR_INVALID_ARGUMENT);
    const std::string m = f.message();
    CHECK(m.find("SH order " + std::to_string(order)) != std::string::npos);
    CHECK(m.find("2..10") != std::string::npos);
  }
  CHECK(pprtProjectTransportSH(t, 3, buf.data(), nv * 9 * 3 - 1) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("expected vertices * order^2 * 3 = " + std::to_string(nv * 27)) != std::string::npos);
  CHECK(pprtProjectTransportSH(t, 3, nullptr, nv * 27) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("coeffs is NULL") != std::string::npos);
  CHECK(pprtProjectTransportSH(nullptr, 3, buf.data(), 27) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(nullptr).find("transport is NULL") != std::string::npos);

  PPRTEnvironment e = nullptr;
  REQUIRE(pprtNewEnvironment(f.dev, "constant:1,1,1", &e) == PPRT_ERROR_NONE);
  CHECK(pprtProjectEnvironmentSH(e, 3, buf.data(), 27) == PPRT_ERROR_INVALID_OPERATION);  // not committed
  CHECK(f.message().find("pprtCommitEnvironment") != std::string::npos);
  REQUIRE(pprtCommitEnvironment(e) == PPRT_ERROR_NONE);
  CHECK(pprtProjectEnvironmentSH(e, 11, buf.data(), 363) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("SH order 11") != std::string::npos);
  CHECK(pprtProjectEnvironmentSH(e, 3, buf.data(), 26) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("expected 27") != std::string::npos);
  pprtReleaseEnvironment(e);

  // pprt.hpp: the same results, and pprt::Exception with the code and message.
  pprtRetainTransport(t);
  pprtRetainDevice(f.dev);
  const pprt::TransportRef ref(t, f.dev);
  CHECK(ref.projectSH(3) == transportSH(t, 3));
  CHECK_THROWS_WITH(ref.projectSH(11), Catch::Contains("SH order 11 is not in 2..10"));
  const pprt::DeviceRef dref(f.dev);
  const pprt::EnvironmentRef env = dref.newEnvironment("constant:1,1,1");
  CHECK_THROWS_WITH(env.projectSH(3), Catch::Contains("pprtCommitEnvironment"));
  pprtCommitEnvironment(env.get());
  CHECK(env.projectSH(2) == environmentSH(env.get(), 2));
  try {
    env.projectSH(1);
    FAIL("order 1 accepted");
  } catch (const pprt::Exception& x) {
    CHECK(x.code() == PPRT_ERROR_INVALID_ARGUMENT);
  }
  pprtReleaseTransport(t);
}

TEST_CASE("the data probes' SH lighting agrees with sh9_lighting.json and R&H's published table", "[sh][data]") {
  Fixture f;
  std::ifstream in(pprt_test::dataFile("reference/sh9_lighting.json"));
  REQUIRE(in);
  const nlohmann::json ref = nlohmann::json::parse(in);
  const char* names[9] = {"L00", "L1-1", "L10", "L11", "L2-2", "L2-1", "L20", "L21", "L22"};
  const int ls[9] = {0, 1, 1, 1, 2, 2, 2, 2, 2}, ms[9] = {0, -1, 0, 1, -2, -1, 0, 1, 2};
  std::map<std::string, std::vector<float>> ours;
  for (const auto& [map, entry] : ref["maps"].items()) {
    PPRTEnvironment e = openEnvironment(f.dev, pprt_test::dataFile("envmaps/" + map));
    const std::vector<float> l = environmentSH(e, 3);
    pprtReleaseEnvironment(e);
    ours[map] = l;
    // Tolerance: the file's own projections of one probe in three layouts (rnl_cross, rnl_probe,
    // rnl_latlong) agree to 1.3e-4 absolute, ~3e-5 of L00: that is the size of the differences between
    // projection rules on this data. Ours (centre rule on sub-texels of <= 0.01 rad, exact solid
    // angles) may differ from theirs by as much: 1e-4 of the map's L00 (its mean radiance * sqrt(4 pi)).
    // Measured: <= 3.5e-5 absolute on the six maps.
    const double l00 = std::max({std::fabs(double(entry["world"]["L00"][0])), std::fabs(double(entry["world"]["L00"][1])),
                                 std::fabs(double(entry["world"]["L00"][2]))});
    double worst = 0;
    for (int i = 0; i < 9; ++i)
      for (int c = 0; c < 3; ++c) {
        worst = std::max(worst, std::fabs(l[size_t(3 * i + c)] - double(entry["world"][names[i]][size_t(c)])));
        // The prefilter frame (X, Y, -Z) flips the coefficients with l + m odd.
        if (entry.contains("prefilter")) {
          const double sign = (ls[i] + ms[i]) % 2 ? -1 : 1;
          CHECK(double(entry["prefilter"][names[i]][size_t(c)]) == Approx(sign * double(entry["world"][names[i]][size_t(c)])));
        }
      }
    INFO(map << ": largest difference " << worst << " (L00 " << l00 << ")");
    CHECK(worst < 1e-4 * l00);
  }
  // The published table (2 decimals, prefilter frame, differently exposed images): ours, in that frame,
  // times the best single scale, within 0.01 (their rounding, 0.005, plus the image differences the
  // file reports, <= 0.0063).
  const auto& pub = ref["published_ramamoorthi_hanrahan_2001_table1"];
  for (const auto& [probe, map] : {std::pair<std::string, std::string>{"Eucalyptus Grove", "rnl_probe.hdr"},
                                   {"Grace Cathedral", "grace_cross.hdr"}}) {
    const std::vector<float>& l = ours[map];
    double num = 0, den = 0;
    std::vector<double> mine(27), theirs(27);
    for (int i = 0; i < 9; ++i)
      for (int c = 0; c < 3; ++c) {
        mine[size_t(3 * i + c)] = ((ls[i] + ms[i]) % 2 ? -1 : 1) * double(l[size_t(3 * i + c)]);
        theirs[size_t(3 * i + c)] = double(pub[probe][names[i]][size_t(c)]);
        num += mine[size_t(3 * i + c)] * theirs[size_t(3 * i + c)];
        den += mine[size_t(3 * i + c)] * mine[size_t(3 * i + c)];
      }
    const double scale = num / den;
    double worst = 0;
    for (size_t k = 0; k < 27; ++k) worst = std::max(worst, std::fabs(theirs[k] - scale * mine[k]));
    INFO(probe << ": scale " << scale << ", largest difference " << worst);
    CHECK(worst < 0.01);
  }
}
