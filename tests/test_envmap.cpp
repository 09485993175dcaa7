// Environment maps (lib/envmap): loaders and their errors, the direction conventions of every layout
// (checked against OpenEXR's ImfEnvmap.h where it has one), rotation, and the projection onto
// cells: constants stay constant, total power is the texel integral, levels nest. The core cases
// write their maps here with OpenEXR, stb and PFM; the [data] cases read the public probes
// (SOURCES.md §2): power on every data map, and one probe in different layouts projects alike.
#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <ImfArray.h>
#include <ImfEnvmap.h>
#include <ImfHeader.h>
#include <ImfRgbaFile.h>
#include <ImfStandardAttributes.h>
#include <stb/stb_image_write.h>

#include "envmap/envmap.h"
#include "sphere/cells.h"
#include "support.h"

using namespace pprt;
namespace fs = std::filesystem;

namespace {

constexpr int kLevels = 5;  // levels 0..5 are checked everywhere

const char* kDataMaps[] = {"rnl_cross.hdr",        "rnl_probe.hdr",          "rnl_latlong.exr",
                           "grace_cross.hdr",      "stpeters_cross.hdr",     "KernerEnvLatLong.exr",
                           "OrientationLatLong.exr", "OrientationCube.exr"};

// ---- independent texel solid angles (SOURCES.md §2), not the library's code ---------------------

double rectCorner(double a, double b) { return std::atan(a * b / std::sqrt(1 + a * a + b * b)); }
double rect(double a0, double a1, double b0, double b1) {
  return rectCorner(a1, b1) - rectCorner(a0, b1) - rectCorner(a1, b0) + rectCorner(a0, b0);
}

// Solid angle of image texel (x, y); 0 for texels the layout does not use.
double texelOmega(const EnvironmentMap& e, int x, int y) {
  const int W = e.width, H = e.height;
  switch (e.layout) {
    case EnvLayout::LatLong: {
      // Pixel centres on the seam and the poles: edge texels are half texels.
      const double xa = std::max(x - 0.5, 0.0), xb = std::min(x + 0.5, W - 1.0);
      const double ya = std::max(y - 0.5, 0.0), yb = std::min(y + 0.5, H - 1.0);
      return 2 * kPi * (xb - xa) / (W - 1) * (std::sin(kPi * (0.5 - ya / (H - 1))) - std::sin(kPi * (0.5 - yb / (H - 1))));
    }
    case EnvLayout::Cube: {
      const int s = W, q = y % s;
      const double k = 2.0 / (s - 1);
      const double xa = std::max(x - 0.5, 0.0), xb = std::min(x + 0.5, s - 1.0);
      const double ya = std::max(q - 0.5, 0.0), yb = std::min(q + 0.5, s - 1.0);
      return rect(k * xa - 1, k * xb - 1, k * ya - 1, k * yb - 1);
    }
    case EnvLayout::Cross: {
      // The exact rectangle (SOURCES' point formula (2/s)^2/(1+a^2+b^2)^1.5 is off by ~1/s^2).
      const int s = W / 3, cx = x / s, cy = y / s;
      const bool face = (cx == 1) || (cy == 1);
      if (!face) return 0;
      const double a0 = double(x % s) / s * 2 - 1, b0 = double(y % s) / s * 2 - 1;
      return rect(a0, a0 + 2.0 / s, b0, b0 + 2.0 / s);
    }
    case EnvLayout::Probe: {
      // (2 pi / N)^2 sin(theta) / theta, theta = pi r, masked to r <= 1: at the pixel centre, or the
      // mean over m x m sub-pixels for small probes and on the rim, where the centre is too crude.
      const double uc = (x + 0.5) / W * 2 - 1, vc = 1 - (y + 0.5) / H * 2;
      const bool rim = std::fabs(std::sqrt(uc * uc + vc * vc) - 1) < 2.0 / W;
      const int m = rim ? 16 : std::max(1, 800 / W);
      double sum = 0;
      for (int j = 0; j < m; ++j)
        for (int i = 0; i < m; ++i) {
          const double u = (x + (i + 0.5) / m) / W * 2 - 1, v = 1 - (y + (j + 0.5) / m) / H * 2;
          const double r = std::sqrt(u * u + v * v), t = kPi * r;
          if (r <= 1) sum += t > 0 ? std::sin(t) / t : 1.0;
        }
      return (2 * kPi / W) * (2 * kPi / W) * sum / (m * m);
    }
    default: return 0;
  }
}

struct Power {
  double rgb[3] = {0, 0, 0};
  double omega = 0;
};

Power texelIntegral(const EnvironmentMap& e) {
  Power p;
  for (int y = 0; y < e.height; ++y)
    for (int x = 0; x < e.width; ++x) {
      const double w = texelOmega(e, x, y);
      if (w == 0) continue;
      p.omega += w;
      for (int c = 0; c < 3; ++c) p.rgb[c] += w * e.rgb[3 * (size_t(y) * e.width + x) + c];
    }
  for (double& v : p.rgb) v *= e.scale;
  return p;
}

Power cellPower(const std::vector<float>& L, int level) {
  const CellLevel& cl = cellLevel(level);
  Power p;
  for (int64_t j = 0; j < cl.count; ++j) {
    p.omega += cl.solidAngle[j];
    for (int c = 0; c < 3; ++c) p.rgb[c] += double(L[3 * j + c]) * cl.solidAngle[j];
  }
  return p;
}

double maxNestingError(const std::vector<float>& parent, const std::vector<float>& child, int level) {
  const CellLevel& cp = cellLevel(level);
  const CellLevel& cc = cellLevel(level + 1);
  double worst = 0;
  for (int64_t j = 0; j < cp.count; ++j)
    for (int c = 0; c < 3; ++c) {
      double s = 0, sabs = 0;
      for (int64_t k = 4 * j; k < 4 * j + 4; ++k) {
        s += double(child[3 * k + c]) * cc.solidAngle[k];
        sabs += std::fabs(double(child[3 * k + c])) * cc.solidAngle[k];
      }
      const double mean = s / cp.solidAngle[j], scale = std::max(sabs / cp.solidAngle[j], 1e-30);
      worst = std::max(worst, std::fabs(mean - parent[3 * j + c]) / scale);
    }
  return worst;
}

std::string dataMap(const std::string& name) { return pprt_test::dataFile("envmaps/" + name); }

// A bad file must throw pprt::Error with the path (and the given words) in the message.
void requireIoError(const std::string& spec, const std::string& words, const std::string& layout = "auto") {
  INFO("spec " << spec);
  try {
    loadEnvironment(spec, layout);
    FAIL("no error for " << spec);
  } catch (const Error& e) {
    const std::string m = e.what();
    INFO("message: " << m);
    CHECK(m.find(spec) != std::string::npos);
    CHECK(m.find(words) != std::string::npos);
  }
}

void writeBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), std::streamsize(bytes.size()));
}

std::string readBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// PFM, rows written bottom to top; rgb is top row first.
void writePfm(const std::string& path, int w, int h, const std::vector<float>& rgb, bool little = true) {
  std::string s = "PF\n" + std::to_string(w) + " " + std::to_string(h) + "\n" + (little ? "-1.0" : "1.0") + "\n";
  for (int row = h - 1; row >= 0; --row)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        float v = rgb[3 * (size_t(row) * w + x) + c];
        unsigned char b[4];
        std::memcpy(b, &v, 4);  // this machine is little-endian
        if (!little) {
          std::swap(b[0], b[3]);
          std::swap(b[1], b[2]);
        }
        s.append(reinterpret_cast<char*>(b), 4);
      }
  writeBytes(path, s);
}

void writeExr(const std::string& path, int w, int h, const std::vector<float>& rgb, int envmap = -1) {
  Imf::Header header(w, h);
  if (envmap >= 0) Imf::addEnvmap(header, Imf::Envmap(envmap));
  Imf::RgbaOutputFile out(path.c_str(), header, Imf::WRITE_RGBA);
  std::vector<Imf::Rgba> px(size_t(w) * h);
  for (size_t i = 0; i < px.size(); ++i) px[i] = Imf::Rgba(rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2], 1.0f);
  out.setFrameBuffer(px.data(), 1, size_t(w));
  out.writePixels(h);
}

std::vector<float> filled(int w, int h, float r, float g, float b) {
  std::vector<float> v(size_t(w) * h * 3);
  for (size_t i = 0; i < v.size(); i += 3) {
    v[i] = r;
    v[i + 1] = g;
    v[i + 2] = b;
  }
  return v;
}

EnvironmentMap synthetic(EnvLayout layout, int w, int h, uint64_t seed, bool sun) {
  EnvironmentMap e;
  e.layout = layout;
  e.width = w;
  e.height = h;
  e.path = "synthetic";
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  e.rgb.resize(size_t(w) * h * 3);
  for (float& v : e.rgb) v = u(rng);
  if (sun) {
    // One very bright texel (like Grace's windows), and a bright block.
    e.rgb[3 * (size_t(h / 3) * w + w / 5)] = 5000.f;
    for (int y = h / 2; y < h / 2 + 3; ++y)
      for (int x = w / 2; x < w / 2 + 4; ++x) e.rgb[3 * (size_t(y) * w + x) + 1] = 300.f;
  }
  return e;
}

double angleBetween(const Vec3& a, const Vec3& b) {
  return std::atan2(length(cross(a, b)), dot(a, b));
}

Vec3 randomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  for (;;) {
    Vec3 v{g(rng), g(rng), g(rng)};
    if (length(v) > 1e-6) return normalize(v);
  }
}

void checkConstant(const EnvironmentMap& env, const float want[3], double tol) {
  const auto levels = projectEnvironmentLevels(env, kLevels);
  double worst = 0;
  for (int r = 0; r <= kLevels; ++r)
    for (size_t i = 0; i < levels[r].size(); ++i) worst = std::max(worst, std::fabs(double(levels[r][i]) / want[i % 3] - 1));
  INFO(env.path << " (" << envLayoutName(env.layout) << "): worst relative deviation from the constant " << worst);
  CHECK(worst < tol);
}

} // namespace

TEST_CASE("constant: spec projects to its value at every level", "[envmap]") {
  EnvironmentMap env = loadEnvironment("constant:0.5,1,2");
  CHECK(env.layout == EnvLayout::Constant);
  const float want[3] = {0.5f, 1.f, 2.f};
  checkConstant(env, want, 1e-7);
  env.scale = 2;
  env.rotateDegrees = 33;
  const auto v = projectEnvironment(env, 3);
  for (size_t i = 0; i < v.size(); ++i) CHECK(v[i] == 2 * want[i % 3]);
  const auto l = lookupEnvironment(env, {0, 1, 0});
  CHECK(l[2] == 4.f);

  for (const char* bad : {"constant:1,2", "constant:a,b,c", "constant:-1,0,0", "constant:nan,1,1", "constant:inf,1,1",
                          "constant:1,2,3,4", "constant:", "constant:1,,2"}) {
    INFO(bad);
    try {
      loadEnvironment(bad);
      FAIL("accepted " << bad);
    } catch (const Error& e) {
      CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
      CHECK(std::string(e.what()).find(bad) != std::string::npos);
    }
  }
  CHECK_THROWS_AS(loadEnvironment("constant:1,1,1", "latlong"), Error);
}

TEST_CASE("constant-valued files project to that constant in every layout", "[envmap]") {
  const std::string dir = pprt_test::tempDir();
  const float want[3] = {0.75f, 1.5f, 3.f};  // exact in half and in RGBE

  writeExr(dir + "/c_latlong.exr", 64, 32, filled(64, 32, 0.75f, 1.5f, 3.f), Imf::ENVMAP_LATLONG);
  writeExr(dir + "/c_cube.exr", 16, 96, filled(16, 96, 0.75f, 1.5f, 3.f), Imf::ENVMAP_CUBE);
  REQUIRE(stbi_write_hdr((dir + "/c_cross.hdr").c_str(), 48, 64, 3, filled(48, 64, 0.75f, 1.5f, 3.f).data()));
  writePfm(dir + "/c_probe.pfm", 64, 64, filled(64, 64, 0.75f, 1.5f, 3.f));
  writePfm(dir + "/c_latlong_be.pfm", 40, 20, filled(40, 20, 0.75f, 1.5f, 3.f), false);

  const std::pair<const char*, EnvLayout> files[] = {{"c_latlong.exr", EnvLayout::LatLong}, {"c_cube.exr", EnvLayout::Cube},
                                                     {"c_cross.hdr", EnvLayout::Cross},     {"c_probe.pfm", EnvLayout::Probe},
                                                     {"c_latlong_be.pfm", EnvLayout::LatLong}};
  for (const auto& f : files) {
    EnvironmentMap env = loadEnvironment(dir + "/" + f.first);
    CHECK(env.layout == f.second);
    for (int c = 0; c < 3; ++c) CHECK(env.rgb[c] == want[c]);
    checkConstant(env, want, 1e-6);
    env.rotateDegrees = 17;  // rotation must not break it
    checkConstant(env, want, 1e-6);
  }
  // The same small map at the finest level: cells smaller than texels still get the constant.
  EnvironmentMap tiny = loadEnvironment(dir + "/c_latlong_be.pfm");
  const auto fine = projectEnvironment(tiny, 7);
  double worst = 0;
  for (size_t i = 0; i < fine.size(); ++i) worst = std::max(worst, std::fabs(double(fine[i]) / want[i % 3] - 1));
  CHECK(worst < 1e-6);
}

TEST_CASE("total power equals the texel integral, and levels nest, on every data map", "[envmap][data]") {
  for (const char* name : kDataMaps) {
    const auto t0 = std::chrono::steady_clock::now();
    const EnvironmentMap env = loadEnvironment(dataMap(name));
    const auto t1 = std::chrono::steady_clock::now();
    const auto levels = projectEnvironmentLevels(env, kLevels);
    const auto t2 = std::chrono::steady_clock::now();
    const Power want = texelIntegral(env);
    INFO(name << " (" << envLayoutName(env.layout) << " " << env.width << "x" << env.height << ")");
    // The test's own texel solid angles cover the sphere (the probe's rim and the cross's point
    // formula are approximations: 1e-4).
    CHECK(std::fabs(want.omega / (4 * kPi) - 1) < 1e-4);
    double worstPower = 0, worstNest = 0;
    for (int r = 0; r <= kLevels; ++r) {
      const Power got = cellPower(levels[r], r);
      for (int c = 0; c < 3; ++c) worstPower = std::max(worstPower, std::fabs(got.rgb[c] / want.rgb[c] - 1));
      for (float v : levels[r]) REQUIRE(std::isfinite(v));
      if (r < kLevels) worstNest = std::max(worstNest, maxNestingError(levels[r], levels[r + 1], r));
    }
    INFO(name << ": load " << std::chrono::duration<double>(t1 - t0).count() << " s, project to level 5 "
              << std::chrono::duration<double>(t2 - t1).count() << " s; power rel. error " << worstPower
              << ", nesting " << worstNest);
    // Measured: cube and cross maps 1e-8 (exact overlaps), lat-long and probe 1e-6 (the slivers).
    CHECK(worstPower < 1e-4);
    CHECK(worstNest < 1e-6);
    CHECK(std::chrono::duration<double>(t2 - t1).count() < 3.0);  // ~0.1 s here; generous for loaded machines
  }
}

TEST_CASE("power and nesting on procedural maps, and nesting across calls", "[envmap]") {
  const EnvironmentMap maps[] = {synthetic(EnvLayout::LatLong, 256, 128, 1, true), synthetic(EnvLayout::Cube, 48, 288, 2, true),
                                 synthetic(EnvLayout::Cross, 96, 128, 3, true), synthetic(EnvLayout::Probe, 100, 100, 4, true),
                                 synthetic(EnvLayout::LatLong, 20, 10, 5, false), synthetic(EnvLayout::Probe, 17, 17, 6, false)};
  for (EnvironmentMap env : maps) {
    for (double rot : {0.0, 30.0}) {
      env.rotateDegrees = rot;
      env.scale = 1.5;
      INFO(envLayoutName(env.layout) << " " << env.width << "x" << env.height << ", rotated " << rot);
      const auto levels = projectEnvironmentLevels(env, kLevels);
      const Power want = texelIntegral(env);
      double worstPower = 0, worstNest = 0;
      for (int r = 0; r <= kLevels; ++r) {
        const Power got = cellPower(levels[r], r);
        for (int c = 0; c < 3; ++c) worstPower = std::max(worstPower, std::fabs(got.rgb[c] / want.rgb[c] - 1));
        if (r < kLevels) worstNest = std::max(worstNest, maxNestingError(levels[r], levels[r + 1], r));
      }
      INFO("power " << worstPower << ", nesting " << worstNest);
      CHECK(worstPower < 1e-4);
      CHECK(worstNest < 1e-6);
    }
  }
  // Separate calls at levels <= 5 come from the same finest pass.
  const EnvironmentMap& env = maps[0];
  const auto l2 = projectEnvironment(env, 2), l3 = projectEnvironment(env, 3);
  CHECK(maxNestingError(l2, l3, 2) < 1e-6);
  const auto all = projectEnvironmentLevels(env, 7);
  for (int r = 0; r < 7; ++r) CHECK(maxNestingError(all[r], all[r + 1], r) < 1e-6);
  const Power want = texelIntegral(env), got = cellPower(all[7], 7);
  for (int c = 0; c < 3; ++c) CHECK(std::fabs(got.rgb[c] / want.rgb[c] - 1) < 1e-4);
  CHECK_THROWS_AS(projectEnvironment(env, 8), Error);
  CHECK_THROWS_AS(projectEnvironment(env, -1), Error);
}

TEST_CASE("one probe in different layouts projects alike", "[envmap][data]") {
  // The files are resamplings of one another: rnl_latlong.exr is rnl_probe.hdr resampled by 4x4
  // bilinear supersampling, the crosses are HDR Shop's, OrientationCube/LatLong are ILM's, so cell
  // means differ where a resampling blurs a sharp bright edge across a cell boundary (the sun through
  // the trees, the Orientation map's line art), not by layout conventions: a wrong face, flip or
  // rotation gives differences of order 1. Measured per cell, relative to the pair's mean (max / mean
  // over cells and channels): level 2: 0.18% / 0.03% (probe-latlong), 0.11% / 0.015% (cross-probe),
  // 0.14% / 0.02% (cross-latlong), 0.43% / 0.10% (Orientation); level 3: 2.7% / 0.11%, 1.3% /
  // 0.04%, 1.5% / 0.08%, 0.80% / 0.11%. The worst level-3 cell of the Eucalyptus pairs is near the
  // front-left horizon, (-0.63, 0.10, -0.77), not at the probe's blurry rim or the lat-long seam.
  // Tolerances: 1% max and 0.2% mean at level 2, 5% and 0.5% at level 3.
  const std::pair<const char*, const char*> pairs[] = {{"rnl_probe.hdr", "rnl_latlong.exr"},
                                                       {"rnl_cross.hdr", "rnl_probe.hdr"},
                                                       {"rnl_cross.hdr", "rnl_latlong.exr"},
                                                       {"OrientationLatLong.exr", "OrientationCube.exr"}};
  for (const auto& p : pairs) {
    const auto A = projectEnvironmentLevels(loadEnvironment(dataMap(p.first)), 3);
    const auto B = projectEnvironmentLevels(loadEnvironment(dataMap(p.second)), 3);
    for (int r = 2; r <= 3; ++r) {
      double worst = 0, sum = 0;
      size_t worstAt = 0;
      for (size_t i = 0; i < A[r].size(); ++i) {
        const double m = 0.5 * (A[r][i] + B[r][i]);
        const double d = std::fabs(A[r][i] - B[r][i]) / std::max(m, 1e-12);
        if (d > worst) worstAt = i / 3;
        worst = std::max(worst, d);
        sum += d;
      }
      const double mean = sum / A[r].size();
      const Vec3 c = cellLevel(r).samples[worstAt];
      INFO(p.first << " vs " << p.second << ", level " << r << ": per-cell relative difference max " << worst
                   << " (cell towards " << c.x << " " << c.y << " " << c.z << "), mean " << mean);
      CHECK(worst < (r == 2 ? 0.01 : 0.05));
      CHECK(mean < (r == 2 ? 0.002 : 0.005));
    }
  }
}

TEST_CASE("directions round-trip through every layout", "[envmap]") {
  std::mt19937_64 rng(7);
  const EnvironmentMap maps[] = {synthetic(EnvLayout::LatLong, 1024, 512, 1, false), synthetic(EnvLayout::Cube, 64, 384, 1, false),
                                 synthetic(EnvLayout::Cross, 192, 256, 1, false), synthetic(EnvLayout::Probe, 900, 900, 1, false)};
  for (EnvironmentMap env : maps) {
    for (double rot : {0.0, 90.0, -47.5}) {
      env.rotateDegrees = rot;
      INFO(envLayoutName(env.layout) << ", rotated " << rot);
      double worstDir = 0, worstPix = 0;
      for (int i = 0; i < 20000; ++i) {
        const Vec3 d = randomUnit(rng);
        double x, y;
        environmentDirectionPixel(env, d, &x, &y);
        REQUIRE(x >= -0.5);
        REQUIRE(x <= env.width - 0.5);
        REQUIRE(y >= -0.5);
        REQUIRE(y <= env.height - 0.5);
        const Vec3 back = environmentPixelDirection(env, x, y);
        worstDir = std::max(worstDir, angleBetween(d, back));
        // And pixel -> direction -> pixel (away from the probe's back pole, where the whole rim is
        // one direction).
        if (env.layout == EnvLayout::Probe && d.z > 0.999) continue;
        double x2, y2;
        environmentDirectionPixel(env, back, &x2, &y2);
        double dx = std::fabs(x2 - x);
        if (env.layout == EnvLayout::LatLong) dx = std::min(dx, std::fabs(dx - (env.width - 1)));  // the seam
        worstPix = std::max({worstPix, dx, std::fabs(y2 - y)});
      }
      INFO("worst angle " << worstDir << ", worst pixel " << worstPix);
      CHECK(worstDir < 1e-9);
      CHECK(worstPix < 1e-6);
    }
  }
  // The documented anchors: lat-long centre column = +Z, (W-1)/4 = +X, row 0 = +Y; cross centre = -Z;
  // probe centre = -Z (the front) and up = +Y.
  const EnvironmentMap& ll = maps[0];
  CHECK(angleBetween(environmentPixelDirection(ll, 511.5, 255.5), {0, 0, 1}) < 1e-12);
  CHECK(angleBetween(environmentPixelDirection(ll, 1023 / 4.0, 255.5), {1, 0, 0}) < 1e-12);
  CHECK(angleBetween(environmentPixelDirection(ll, 3 * 1023 / 4.0, 255.5), {-1, 0, 0}) < 1e-12);
  CHECK(environmentPixelDirection(ll, 100, 0).y == Approx(1));
  const EnvironmentMap& cr = maps[2];  // s = 64: the front face is cell (1, 1)
  CHECK(angleBetween(environmentPixelDirection(cr, 95.5, 95.5), {0, 0, -1}) < 1e-12);
  CHECK(angleBetween(environmentPixelDirection(cr, 95.5, 31.5), {0, 1, 0}) < 1e-12);       // top
  CHECK(angleBetween(environmentPixelDirection(cr, 159.5, 95.5), {1, 0, 0}) < 1e-12);      // right
  CHECK(angleBetween(environmentPixelDirection(cr, 95.5, 223.5), {0, 0, 1}) < 1e-12);      // back
  // Back face upside down: its top row (next to -Y) looks down, its bottom row (the cross's bottom
  // edge, which wraps to +Y) up.
  CHECK(environmentPixelDirection(cr, 95.5, 192).y < -0.69);
  CHECK(environmentPixelDirection(cr, 95.5, 255).y > 0.69);
  const EnvironmentMap& pr = maps[3];
  CHECK(angleBetween(environmentPixelDirection(pr, 449.5, 449.5), {0, 0, -1}) < 1e-12);
  // r = 1/2 is 90 degrees from the front: up is +Y, right is +X; the rim is the back (+Z).
  CHECK(angleBetween(environmentPixelDirection(pr, 449.5, 224.5), {0, 1, 0}) < 1e-12);
  CHECK(angleBetween(environmentPixelDirection(pr, 674.5, 449.5), {1, 0, 0}) < 1e-12);
  CHECK(environmentPixelDirection(pr, 449.5, 0).z > 0.999);
  CHECK_THROWS_AS(environmentPixelDirection(cr, 10, 10), Error);  // an unused cell of the cross
}

TEST_CASE("lat-long and cube mappings are OpenEXR's ImfEnvmap.h", "[envmap]") {
  const EnvironmentMap ll = synthetic(EnvLayout::LatLong, 1024, 512, 1, false);
  const Imath::Box2i dw(Imath::V2i(0, 0), Imath::V2i(1023, 511));
  const Imath::V3f d00 = Imf::LatLongMap::direction(dw, Imath::V2f(0, 0));
  const Vec3 mine = environmentPixelDirection(ll, 0, 0);
  CHECK(angleBetween(mine, {d00.x, d00.y, d00.z}) < 1e-6);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ux(0, 1023), uy(0, 511);
  double worst = 0;
  for (int i = 0; i < 2000; ++i) {
    const double x = ux(rng), y = uy(rng);
    const Imath::V3f d = Imf::LatLongMap::direction(dw, Imath::V2f(float(x), float(y)));
    worst = std::max(worst, angleBetween(environmentPixelDirection(ll, x, y), {d.x, d.y, d.z}));
    const Vec3 r = randomUnit(rng);
    const Imath::V2f p = Imf::LatLongMap::pixelPosition(dw, Imath::V3f(float(r.x), float(r.y), float(r.z)));
    double px, py;
    environmentDirectionPixel(ll, r, &px, &py);
    CHECK(std::fabs(px - p.x) < 2e-3);
    CHECK(std::fabs(py - p.y) < 2e-3);
  }
  CHECK(worst < 1e-5);  // float precision of ImfEnvmap

  const EnvironmentMap cube = synthetic(EnvLayout::Cube, 64, 384, 1, false);
  const Imath::Box2i cdw(Imath::V2i(0, 0), Imath::V2i(63, 383));
  double worstPix = 0, worstDir = 0;
  for (int i = 0; i < 5000; ++i) {
    const Vec3 r = randomUnit(rng);
    Imf::CubeMapFace face;
    Imath::V2f pif;
    Imf::CubeMap::faceAndPixelPosition(Imath::V3f(float(r.x), float(r.y), float(r.z)), cdw, face, pif);
    const Imath::V2f p = Imf::CubeMap::pixelPosition(face, cdw, pif);
    double px, py;
    environmentDirectionPixel(cube, r, &px, &py);
    worstPix = std::max({worstPix, std::fabs(px - p.x), std::fabs(py - p.y)});
    const Imath::V3f d = Imf::CubeMap::direction(face, cdw, pif);
    worstDir = std::max(worstDir, angleBetween(environmentPixelDirection(cube, p.x, p.y), {d.x, d.y, d.z}));
  }
  CHECK(worstPix < 1e-3);
  CHECK(worstDir < 1e-5);
}

TEST_CASE("rotation by +90 degrees moves +Z's radiance to +X", "[envmap]") {
  // Convention: rotateDegrees turns the environment right-handedly about +Y (+Z towards +X), so
  // L_rotated(R d) = L(d).
  EnvironmentMap env = synthetic(EnvLayout::LatLong, 256, 128, 9, false);
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 256; ++x) {
      const Vec3 d = environmentPixelDirection(env, x, y);
      const float v = float(std::exp(8 * (d.z - 1)));  // a blob around +Z
      env.rgb[3 * (y * 256 + x)] = v;
      env.rgb[3 * (y * 256 + x) + 1] = 0.5f * v;
      env.rgb[3 * (y * 256 + x) + 2] = 0.1f;
    }
  EnvironmentMap rot = env;
  rot.rotateDegrees = 90;
  CHECK(lookupEnvironment(rot, {1, 0, 0})[0] == Approx(lookupEnvironment(env, {0, 0, 1})[0]).epsilon(1e-6));
  CHECK(lookupEnvironment(rot, {1, 0, 0})[0] > 0.99f);
  CHECK(lookupEnvironment(rot, {0, 0, 1})[0] < 0.01f);
  CHECK(lookupEnvironment(rot, {0, 0, -1})[0] == Approx(lookupEnvironment(env, {1, 0, 0})[0]).epsilon(1e-6));

  // The projection: a quarter turn permutes the cells, cell(R c) of the rotated map = cell c.
  for (int level : {1, 3}) {
    const auto a = projectEnvironment(env, level), b = projectEnvironment(rot, level);
    const CellLevel& cl = cellLevel(level);
    double worst = 0;
    for (int64_t j = 0; j < cl.count; ++j) {
      const Vec3 c = cl.samples[j];
      const int64_t k = directionToCell(level, {c.z, c.y, -c.x});  // R about +Y by 90 degrees
      for (int ch = 0; ch < 3; ++ch)
        worst = std::max(worst, std::fabs(double(b[3 * k + ch]) - a[3 * j + ch]) / std::max(1e-3, double(a[3 * j + ch])));
    }
    INFO("level " << level << ": worst relative difference " << worst);
    CHECK(worst < 1e-5);
    // +X's cell of the rotated map is bright, as +Z's of the original.
    CHECK(b[3 * directionToCell(level, {1, 0, 0})] == Approx(a[3 * directionToCell(level, {0, 0, 1})]).epsilon(1e-5));
  }
}

TEST_CASE("loaders read orientation and channels right", "[envmap]") {
  const std::string dir = pprt_test::tempDir();
  // An 8x4 gradient (RGB distinct per texel), written as PFM (little and big endian), EXR and HDR in
  // every scanline order; all must load to the same top-row-first image.
  const int w = 8, h = 4;
  std::vector<float> img(size_t(w) * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      // Powers of two: exact in half and RGBE.
      img[3 * (y * w + x)] = std::ldexp(1.0f, x - 4);
      img[3 * (y * w + x) + 1] = std::ldexp(1.0f, y - 2);
      img[3 * (y * w + x) + 2] = 0.5f;
    }
  writePfm(dir + "/g_le.pfm", w, h, img, true);
  writePfm(dir + "/g_be.pfm", w, h, img, false);
  writeExr(dir + "/g.exr", w, h, img);
  REQUIRE(stbi_write_hdr((dir + "/g.hdr").c_str(), w, h, 3, img.data()));
  // Hand-written flat RGBE files with the other scanline orders.
  auto rgbe = [&](int x, int y) {
    const float* p = &img[3 * (y * w + x)];
    int e;
    const float m = std::frexp(std::max({p[0], p[1], p[2]}), &e);
    const float f = std::ldexp(1.0f, 8 - e) * (m > 0 ? 1.0f : 0.0f);
    return std::string{char(int(p[0] * f)), char(int(p[1] * f)), char(int(p[2] * f)), char(e + 128)};
  };
  for (const char* order : {"-Y 4 +X 8", "+Y 4 +X 8", "-Y 4 -X 8", "+Y  4  -X  8"}) {
    std::string s = std::string("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=1.0\n\n") + order + "\n";
    const bool up = order[0] == '+', mirror = std::strstr(order, "-X") != nullptr;
    for (int row = 0; row < h; ++row)
      for (int col = 0; col < w; ++col) s += rgbe(mirror ? w - 1 - col : col, up ? h - 1 - row : row);
    writeBytes(dir + "/o" + std::to_string(up) + std::to_string(mirror) + ".hdr", s);
  }
  for (const char* f : {"g_le.pfm", "g_be.pfm", "g.exr", "g.hdr", "o00.hdr", "o10.hdr", "o01.hdr", "o11.hdr"}) {
    INFO(f);
    const EnvironmentMap env = loadEnvironment(dir + "/" + f, "latlong");
    REQUIRE(env.width == w);
    REQUIRE(env.height == h);
    CHECK(env.rgb == img);
  }
  // A grey PFM ("Pf") fills all three channels.
  std::string pf = "Pf\n2 2\n-1\n";
  const float g4[4] = {0.25f, 4.f, 1.f, 2.f};  // bottom row first
  pf.append(reinterpret_cast<const char*>(g4), 16);
  writeBytes(dir + "/grey.pfm", pf);
  const EnvironmentMap grey = loadEnvironment(dir + "/grey.pfm", "latlong");
  CHECK(grey.rgb == std::vector<float>{1, 1, 1, 2, 2, 2, 0.25f, 0.25f, 0.25f, 4, 4, 4});
}

TEST_CASE("layouts come from the envmap attribute and the aspect ratio, or are forced", "[envmap]") {
  // Every layout written with the real libraries: OpenEXR (with and without the envmap attribute),
  // stb's RGBE writer and PFM.
  const std::string dir = pprt_test::tempDir();
  const std::vector<float> cross = filled(48, 64, 1, 2, 3);
  writeExr(dir + "/ll.exr", 64, 32, filled(64, 32, 1, 2, 3), Imf::ENVMAP_LATLONG);
  writeExr(dir + "/ll_plain.exr", 64, 32, filled(64, 32, 1, 2, 3));
  writeExr(dir + "/cube.exr", 16, 96, filled(16, 96, 1, 2, 3), Imf::ENVMAP_CUBE);
  REQUIRE(stbi_write_hdr((dir + "/ll.hdr").c_str(), 64, 32, 3, filled(64, 32, 1, 2, 3).data()));
  REQUIRE(stbi_write_hdr((dir + "/cross.hdr").c_str(), 48, 64, 3, cross.data()));
  REQUIRE(stbi_write_hdr((dir + "/probe.hdr").c_str(), 40, 40, 3, filled(40, 40, 1, 2, 3).data()));
  writePfm(dir + "/ll.pfm", 40, 20, filled(40, 20, 1, 2, 3));
  const std::pair<const char*, EnvLayout> files[] = {
      {"ll.exr", EnvLayout::LatLong}, {"ll_plain.exr", EnvLayout::LatLong}, {"cube.exr", EnvLayout::Cube},
      {"ll.hdr", EnvLayout::LatLong}, {"cross.hdr", EnvLayout::Cross},      {"probe.hdr", EnvLayout::Probe},
      {"ll.pfm", EnvLayout::LatLong}};
  for (const auto& f : files) {
    INFO(f.first);
    CHECK(loadEnvironment(dir + "/" + f.first).layout == f.second);
  }
  const EnvironmentMap c = loadEnvironment(dir + "/cross.hdr");
  CHECK(c.width == 48);
  CHECK(c.height == 64);
  CHECK(loadEnvironment(dir + "/cross.hdr", "latlong").layout == EnvLayout::LatLong);
  CHECK(loadEnvironment(dir + "/probe.hdr", "latlong").layout == EnvLayout::LatLong);
}

TEST_CASE("the data maps' layouts come from their attributes and aspect ratios", "[envmap][data]") {
  CHECK(loadEnvironment(dataMap("OrientationCube.exr")).layout == EnvLayout::Cube);
  CHECK(loadEnvironment(dataMap("rnl_probe.hdr")).layout == EnvLayout::Probe);
  const EnvironmentMap cross = loadEnvironment(dataMap("rnl_cross.hdr"));
  CHECK(cross.layout == EnvLayout::Cross);
  CHECK(cross.width == 768);
  CHECK(loadEnvironment(dataMap("rnl_cross.hdr"), "latlong").layout == EnvLayout::LatLong);
}

TEST_CASE("unused texels are never read: cross caption, probe corners", "[envmap]") {
  for (EnvLayout layout : {EnvLayout::Cross, EnvLayout::Probe}) {
    EnvironmentMap clean = layout == EnvLayout::Cross ? synthetic(EnvLayout::Cross, 48, 64, 11, false)
                                                      : synthetic(EnvLayout::Probe, 48, 48, 11, false);
    EnvironmentMap dirty = clean;
    // A "caption" of huge values in the unused bottom-right cell / the probe's corner, wholly
    // outside the disc (no texel corner at r <= 1).
    int dirtied = 0;
    for (int y = clean.height - 10; y < clean.height; ++y)
      for (int x = clean.width - 12; x < clean.width; ++x) {
        const double u = (x + 0.5) / clean.width * 2 - 1, v = 1 - (y + 0.5) / clean.height * 2;
        if (layout == EnvLayout::Probe && std::sqrt(u * u + v * v) < 1 + 1.5 / clean.width) continue;
        for (int c = 0; c < 3; ++c) dirty.rgb[3 * (y * clean.width + x) + c] = 1e6f;
        ++dirtied;
      }
    REQUIRE(dirtied > 20);
    for (int level : {0, 2, 5}) CHECK(projectEnvironment(clean, level) == projectEnvironment(dirty, level));
    std::mt19937_64 rng(5);
    int differ = 0;
    for (int i = 0; i < 20000; ++i) {
      const Vec3 d = randomUnit(rng);
      differ += lookupEnvironment(dirty, d) != lookupEnvironment(clean, d);
    }
    CHECK(differ == 0);
  }
}

TEST_CASE("the real probe: no lookup returns its caption, and its back pole is finite", "[envmap][data]") {
  // The caption is in the unused cell (rows 965-1020, cols 519-763) and outside the disc.
  const EnvironmentMap probe = loadEnvironment(dataMap("rnl_probe.hdr"));
  for (const Vec3& d : {Vec3{0, 0, 1}, Vec3{1e-9, 0, 1}, Vec3{0, -1e-7, 1}}) {
    const auto v = lookupEnvironment(probe, normalize(d));
    for (float c : v) CHECK(std::isfinite(c));
  }
  for (float v : projectEnvironment(probe, 5)) REQUIRE(std::isfinite(v));
}

TEST_CASE("bad files throw pprt::Error naming the file", "[envmap]") {
  const std::string dir = pprt_test::tempDir();
  requireIoError(dir + "/missing.exr", "cannot open");
  requireIoError(dir, "not a regular file");
  writeBytes(dir + "/empty.hdr", "");
  requireIoError(dir + "/empty.hdr", "empty");
  writeBytes(dir + "/text.exr", "hello, this is not an image\n");
  requireIoError(dir + "/text.exr", "not a supported image");

  // Truncated files of each format.
  writeExr(dir + "/t.exr", 64, 32, synthetic(EnvLayout::LatLong, 64, 32, 1, false).rgb);
  std::string exr = readBytes(dir + "/t.exr");
  writeBytes(dir + "/trunc.exr", exr.substr(0, exr.size() * 6 / 10));
  requireIoError(dir + "/trunc.exr", "OpenEXR");
  std::string badMagic = exr;
  badMagic[0] = 'x';
  writeBytes(dir + "/magic.exr", badMagic);
  requireIoError(dir + "/magic.exr", "not a supported image");

  REQUIRE(stbi_write_hdr((dir + "/t.hdr").c_str(), 64, 32, 3, synthetic(EnvLayout::LatLong, 64, 32, 1, false).rgb.data()));
  const std::string hdr = readBytes(dir + "/t.hdr");
  writeBytes(dir + "/trunc.hdr", hdr.substr(0, hdr.size() - 100));
  requireIoError(dir + "/trunc.hdr", "truncated");
  // A flat (width < 8) file, which stb_image would silently complete with black.
  REQUIRE(stbi_write_hdr((dir + "/flat.hdr").c_str(), 4, 2, 3, synthetic(EnvLayout::LatLong, 4, 2, 1, false).rgb.data()));
  const std::string flat = readBytes(dir + "/flat.hdr");
  writeBytes(dir + "/trunc_flat.hdr", flat.substr(0, flat.size() - 3));
  requireIoError(dir + "/trunc_flat.hdr", "truncated");
  writeBytes(dir + "/zero.hdr", "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 0 +X 0\n");
  requireIoError(dir + "/zero.hdr", "zero size");
  writeBytes(dir + "/huge.hdr", "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 100000 +X 100000\n\x02\x02");
  requireIoError(dir + "/huge.hdr", "100000");
  writeBytes(dir + "/xyze.hdr", "#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\nabcd");
  requireIoError(dir + "/xyze.hdr", "unsupported");

  writePfm(dir + "/t.pfm", 16, 8, synthetic(EnvLayout::LatLong, 16, 8, 1, false).rgb);
  const std::string pfm = readBytes(dir + "/t.pfm");
  writeBytes(dir + "/trunc.pfm", pfm.substr(0, pfm.size() - 5));
  requireIoError(dir + "/trunc.pfm", "truncated");
  writeBytes(dir + "/zero.pfm", "PF\n0 0\n-1.0\n");
  requireIoError(dir + "/zero.pfm", "zero size");
  writeBytes(dir + "/magic.pfm", "PX\n2 1\n-1.0\n" + std::string(24, '\0'));
  requireIoError(dir + "/magic.pfm", "not a supported image");
  writeBytes(dir + "/scale.pfm", "PF\n2 1\nabc\n" + std::string(24, '\0'));
  requireIoError(dir + "/scale.pfm", "scale");
  {
    // 100000 x 100000 declared, a few bytes present: refused before any allocation.
    writeBytes(dir + "/huge.pfm", "PF\n100000 100000\n-1.0\n" + std::string(64, '\0'));
    const auto t0 = std::chrono::steady_clock::now();
    requireIoError(dir + "/huge.pfm", "100000x100000");
    CHECK(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < 0.5);
  }

  // Invalid texels, reported at their top-down coordinates; or clamped when asked.
  for (const auto& bad : {std::make_pair(std::nanf(""), "is NaN"), std::make_pair(INFINITY, "is +Inf"),
                          std::make_pair(-0.5f, "is negative")}) {
    std::vector<float> img = synthetic(EnvLayout::LatLong, 16, 8, 2, false).rgb;
    img[3 * (5 * 16 + 3) + 1] = bad.first;
    writePfm(dir + "/bad.pfm", 16, 8, img);
    requireIoError(dir + "/bad.pfm", std::string("texel (3, 5) ") + bad.second);
    const EnvironmentMap clamped = loadEnvironment(dir + "/bad.pfm", "auto", true);
    const float v = clamped.rgb[3 * (5 * 16 + 3) + 1];
    CHECK(std::isfinite(v));
    CHECK(v >= 0);
  }
  writeExr(dir + "/nan.exr", 16, 8, [] {
    auto v = synthetic(EnvLayout::LatLong, 16, 8, 2, false).rgb;
    v[3 * (7 * 16 + 15)] = std::nanf("");
    return v;
  }());
  requireIoError(dir + "/nan.exr", "texel (15, 7) is NaN");

  // Layouts that do not fit, unknown names, aspect ratios that fit nothing.
  try {
    loadEnvironment(dir + "/t.pfm", "cube");
    FAIL("cube layout accepted for 16x8");
  } catch (const Error& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(e.what()).find(dir + "/t.pfm") != std::string::npos);
  }
  CHECK_THROWS_AS(loadEnvironment(dir + "/t.pfm", "sideways"), Error);
  writePfm(dir + "/odd.pfm", 30, 20, synthetic(EnvLayout::LatLong, 30, 20, 1, false).rgb);
  try {
    loadEnvironment(dir + "/odd.pfm");
    FAIL("layout guessed for 30x20");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find(dir + "/odd.pfm") != std::string::npos);
  }
  CHECK(loadEnvironment(dir + "/odd.pfm", "latlong").layout == EnvLayout::LatLong);
}
