// The public C API: misuse returns errors (never crashes), messages are retrievable, release order
// is free, files round-trip, and bad files give clear errors.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "pprt/pprt.h"
#include "pprt/pprt.hpp"
#include "api_util.h"
#include "support.h"

namespace {

struct Fixture {
  PPRTDevice dev = nullptr;
  Fixture() { REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE); }
  ~Fixture() { pprtReleaseDevice(dev); }
  std::string message() const { return pprt_test::errorMessage(dev); }
};

PPRTScene octahedron(PPRTDevice dev) {
  static const float p[] = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  static const uint32_t t[] = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, p, 6, t, 8, nullptr, &s) == PPRT_ERROR_NONE);
  return s;
}

// A committed level-1 bake of the scene, executed: its transport (one new reference).
PPRTTransport bakeLevel1(PPRTBake b) {
  REQUIRE(pprtSetBakeInt(b, "level", 1) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(b, &t) == PPRT_ERROR_NONE);
  return t;
}

}  // namespace

TEST_CASE("null handles and bad arguments return errors with messages", "[api]") {
  Fixture f;
  CHECK(pprtReleaseDevice(nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReleaseScene(nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReleaseBake(nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReleaseTransport(nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtReleaseEnvironment(nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  pprt_test::errorMessage(nullptr);  // what earlier cases left
  CHECK(pprtNewDevice(nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(nullptr).find("NULL") != std::string::npos);
  PPRTScene s = nullptr;
  CHECK(pprtNewSceneFromFile(f.dev, nullptr, &s) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtNewSceneFromFile(nullptr, "x.ply", &s) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(s == nullptr);
  PPRTBake b = nullptr;
  CHECK(pprtNewBake(nullptr, &b) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtSetBakeInt(nullptr, "level", 1) == PPRT_ERROR_INVALID_ARGUMENT);
  PPRTTransport t = nullptr;
  CHECK(pprtExecuteBake(nullptr, &t) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtRelight(nullptr, nullptr, nullptr, 0) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(std::string(pprtGetErrorString(PPRT_ERROR_IO)) == "PPRT_ERROR_IO");
  CHECK(pprtGetVersion() == PPRT_VERSION_MAJOR * 10000 + PPRT_VERSION_MINOR * 100 + PPRT_VERSION_PATCH);
}

TEST_CASE("unknown option names and out-of-range values are errors on set", "[api]") {
  Fixture f;
  PPRTDevice d2 = nullptr;
  REQUIRE(pprtNewDevice(&d2) == PPRT_ERROR_NONE);
  CHECK(pprtSetDeviceString(d2, "colour", "blue") == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(d2).find("colour") != std::string::npos);
  pprtReleaseDevice(d2);
  PPRTScene s = octahedron(f.dev);
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  CHECK(pprtSetBakeInt(b, "levle", 2) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("levle") != std::string::npos);
  CHECK(pprtSetBakeInt(b, "level", 99) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("level must be in 0..7, got 99") != std::string::npos);
  CHECK(pprtSetBakeInt(b, "progressive", 7) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("'progressive' takes 0 or 1") != std::string::npos);
  CHECK(pprtSetBakeFloat(b, "threshold", -1.0) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("'threshold' must be finite and >= 0") != std::string::npos);
  CHECK(pprtSetBakeFloat(b, "treshold", 0.1) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("treshold") != std::string::npos);
  CHECK(pprtSetSceneAlbedo(s, 1.5f, 0, 0) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("albedo red") != std::string::npos);
  int64_t v = 0;
  CHECK(pprtGetSceneInt(s, "colours", &v) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(f.message().find("colours") != std::string::npos);
  CHECK(pprtGetSceneInt(s, "vertices", &v) == PPRT_ERROR_NONE);
  CHECK(v == 6);
  // Execute before commit.
  PPRTTransport t = nullptr;
  CHECK(pprtExecuteBake(b, &t) == PPRT_ERROR_INVALID_OPERATION);
  CHECK(f.message() == "bake not committed (call pprtCommitBake)");
  PPRTEnvironment e = nullptr;
  REQUIRE(pprtNewEnvironment(f.dev, "constant:1,1,1", &e) == PPRT_ERROR_NONE);
  CHECK(pprtSetEnvironmentString(e, "layout", "hexagonal") == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtSetEnvironmentFloat(e, "spin", 1.0) == PPRT_ERROR_INVALID_ARGUMENT);
  float buf[18];
  CHECK(pprtProjectEnvironment(e, 0, buf, 18) == PPRT_ERROR_INVALID_OPERATION);  // not committed
  pprtReleaseEnvironment(e);
  pprtReleaseBake(b);
  pprtReleaseScene(s);
}

TEST_CASE("handles can be released in any order and results outlive their parents", "[api]") {
  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  PPRTScene s = octahedron(dev);
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  PPRTTransport t = bakeLevel1(b);
  PPRTEnvironment e = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "constant:2,2,2", &e) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(e) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseDevice(dev) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseScene(s) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseBake(b) == PPRT_ERROR_NONE);
  float rgb[18];
  CHECK(pprtRelight(t, e, rgb, 18) == PPRT_ERROR_NONE);
  CHECK(rgb[0] == Approx(1.6f).epsilon(1e-5));  // default albedo 0.8 * 2
  CHECK(pprtRelight(t, e, rgb, 17) == PPRT_ERROR_INVALID_ARGUMENT);
  // From a host array of cell radiance: the environment's projection gives the same bits; the
  // caller's own light (here twice as bright in red) gives its own result; bad lights are refused.
  {
    int64_t cells = 0;
    REQUIRE(pprtGetTransportInt(t, "cells", &cells) == PPRT_ERROR_NONE);
    std::vector<float> light(size_t(3 * cells));
    REQUIRE(pprtProjectEnvironment(e, 1, light.data(), light.size()) == PPRT_ERROR_NONE);
    float fromArray[18];
    CHECK(pprtRelightArray(t, light.data(), light.size(), fromArray, 18) == PPRT_ERROR_NONE);
    CHECK(std::memcmp(fromArray, rgb, sizeof rgb) == 0);
    for (size_t j = 0; j < size_t(cells); ++j) light[3 * j] *= 2;
    CHECK(pprtRelightArray(t, light.data(), light.size(), fromArray, 18) == PPRT_ERROR_NONE);
    CHECK(fromArray[0] == Approx(2 * rgb[0]).epsilon(1e-6));
    CHECK(fromArray[1] == rgb[1]);
    CHECK(pprtRelightArray(t, light.data(), light.size() - 3, fromArray, 18) == PPRT_ERROR_INVALID_ARGUMENT);
    CHECK(pprtRelightArray(t, light.data(), light.size(), fromArray, 17) == PPRT_ERROR_INVALID_ARGUMENT);
    light[3 * 5 + 2] = std::numeric_limits<float>::quiet_NaN();
    CHECK(pprtRelightArray(t, light.data(), light.size(), fromArray, 18) == PPRT_ERROR_INVALID_ARGUMENT);
    pprt_test::errorMessage(dev);  // the two count errors above
    CHECK(pprtRelightArray(t, light.data(), light.size(), fromArray, 18) == PPRT_ERROR_INVALID_ARGUMENT);
    CHECK_THAT(pprt_test::errorMessage(dev), Catch::Matchers::Contains("light of cell 5 (channel 2) is not finite"));  // dev lives on in t
    CHECK(pprtRelightArray(t, nullptr, 0, fromArray, 18) == PPRT_ERROR_INVALID_ARGUMENT);
  }
  CHECK(pprtReleaseTransport(t) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseEnvironment(e) == PPRT_ERROR_NONE);
}

TEST_CASE("the error callback sees every error of its device", "[api]") {
  Fixture f;
  struct Seen {
    int count = 0;
    PPRTError last = PPRT_ERROR_NONE;
  } seen;
  auto cb = [](void* user, PPRTError code, const char*) {
    auto* s = static_cast<Seen*>(user);
    ++s->count;
    s->last = code;
  };
  REQUIRE(pprtSetDeviceErrorCallback(f.dev, cb, &seen) == PPRT_ERROR_NONE);
  PPRTScene s = nullptr;
  CHECK(pprtNewSceneFromFile(f.dev, "/nonexistent/mesh.ply", &s) == PPRT_ERROR_IO);
  CHECK(seen.count == 1);
  CHECK(seen.last == PPRT_ERROR_IO);
  CHECK(f.message().find("/nonexistent/mesh.ply") != std::string::npos);
}

TEST_CASE("a .pprt round trip is exact and a corrupted file is refused by name", "[api][io]") {
  Fixture f;
  PPRTScene s = octahedron(f.dev);
  REQUIRE(pprtSetSceneAlbedo(s, 0.9f, 0.5f, 0.1f) == PPRT_ERROR_NONE);
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "level", 2) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(b, &t) == PPRT_ERROR_NONE);
  int64_t count = 0, channels = 0, cells = 0;
  REQUIRE(pprtGetTransportInt(t, "channels", &channels) == PPRT_ERROR_NONE);
  REQUIRE(pprtGetTransportInt(t, "cells", &cells) == PPRT_ERROR_NONE);
  CHECK(channels == 3);
  CHECK(cells == 96);
  count = channels * 6 * cells;
  std::vector<float> a(static_cast<size_t>(count)), c(static_cast<size_t>(count));
  REQUIRE(pprtReadTransport(t, a.data(), a.size()) == PPRT_ERROR_NONE);
  std::string path = pprt_test::tempDir() + "/t.pprt";
  REQUIRE(pprtSaveTransport(t, path.c_str()) == PPRT_ERROR_NONE);
  PPRTTransport u = nullptr;
  REQUIRE(pprtLoadTransport(f.dev, path.c_str(), &u) == PPRT_ERROR_NONE);
  REQUIRE(pprtReadTransport(u, c.data(), c.size()) == PPRT_ERROR_NONE);
  CHECK(std::memcmp(a.data(), c.data(), a.size() * sizeof(float)) == 0);
  pprtReleaseTransport(u);

  // Flip one byte in the middle of the file.
  std::string bad = pprt_test::tempDir() + "/bad.pprt";
  {
    std::ifstream in(path, std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    bytes[bytes.size() / 2] ^= 0x5a;
    std::ofstream(bad, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
  }
  u = nullptr;
  CHECK(pprtLoadTransport(f.dev, bad.c_str(), &u) == PPRT_ERROR_IO);
  CHECK(u == nullptr);
  CHECK(f.message().find(bad) != std::string::npos);
  pprtReleaseTransport(t);
  pprtReleaseBake(b);
  pprtReleaseScene(s);
}

TEST_CASE("a missing or malformed mesh file gives a clear error", "[api]") {
  Fixture f;
  PPRTScene s = nullptr;
  CHECK(pprtNewSceneFromFile(f.dev, "/nonexistent.ply", &s) == PPRT_ERROR_IO);
  CHECK(f.message().find("/nonexistent.ply") != std::string::npos);
  std::string garbage = pprt_test::tempDir() + "/garbage.ply";
  std::ofstream(garbage) << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\nnot numbers\n";
  CHECK(pprtNewSceneFromFile(f.dev, garbage.c_str(), &s) != PPRT_ERROR_NONE);
  CHECK(f.message().find(garbage) != std::string::npos);
  CHECK(s == nullptr);
  static const float nanPos[] = {0, 0, 0, 1, 0, 0, 0, NAN, 0};
  static const uint32_t tri[] = {0, 1, 2};
  CHECK(pprtNewSceneFromArrays(f.dev, nanPos, 3, tri, 1, nullptr, &s) == PPRT_ERROR_INVALID_ARGUMENT);
  static const float pos[] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  static const uint32_t outOfRange[] = {0, 1, 3};
  CHECK(pprtNewSceneFromArrays(f.dev, pos, 3, outOfRange, 1, nullptr, &s) == PPRT_ERROR_INVALID_ARGUMENT);
}

TEST_CASE("the OpenCL program binary cache: built from source once, then loaded; bad files rebuilt", "[api][cache]") {
  namespace fs = std::filesystem;
  const std::string dir = pprt_test::tempDir() + "/program-cache";
  const std::string config = dir;
  auto origin = [](PPRTDevice d) {
    const char* v = nullptr;
    REQUIRE(pprtGetDeviceString(d, "program", &v) == PPRT_ERROR_NONE);
    return std::string(v);
  };
  // A level-1 bake's transport on a device, to compare programs by their results.
  auto bakeOn = [](PPRTDevice d) {
    PPRTScene s = octahedron(d);
    PPRTBake b = nullptr;
    REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
    PPRTTransport t = bakeLevel1(b);
    std::vector<float> v(6 * 24);
    REQUIRE(pprtReadTransport(t, v.data(), v.size()) == PPRT_ERROR_NONE);
    pprtReleaseTransport(t);
    pprtReleaseBake(b);
    pprtReleaseScene(s);
    return v;
  };
  auto files = [&] {
    std::vector<std::string> out;
    if (fs::exists(dir))
      for (auto& e : fs::directory_iterator(dir)) out.push_back(e.path().string());
    return out;
  };
  auto run = [&](const std::string& cache, std::string* from) {
    PPRTDevice d = nullptr;
    REQUIRE(pprtNewDevice(&d) == PPRT_ERROR_NONE);
    REQUIRE(pprtSetDeviceString(d, "cache", cache.c_str()) == PPRT_ERROR_NONE);
    REQUIRE(pprtCommitDevice(d) == PPRT_ERROR_NONE);
    *from = origin(d);
    std::vector<float> v = bakeOn(d);
    REQUIRE(pprtReleaseDevice(d) == PPRT_ERROR_NONE);  // waits for the binary to be written
    return v;
  };
  std::string from;
  const std::vector<float> first = run(config, &from);
  CHECK(from == "source");
  const std::vector<std::string> cached = files();
  REQUIRE(cached.size() == 1);  // program-<key>.bin, no temporary left
  CHECK(cached[0].find("program-") != std::string::npos);
  CHECK(run(config, &from) == first);
  CHECK(from == "binary cache");
  SECTION("a corrupt binary is ignored and rewritten") {
    {
      std::fstream f(cached[0], std::ios::in | std::ios::out | std::ios::binary);
      f.seekp(std::streamoff(fs::file_size(cached[0]) / 2));
      f.put('\x5a');
    }
    CHECK(run(config, &from) == first);
    CHECK(from == "source");
    CHECK(run(config, &from) == first);
    CHECK(from == "binary cache");
  }
  SECTION("a truncated binary is ignored") {
    fs::resize_file(cached[0], 20);
    CHECK(run(config, &from) == first);
    CHECK(from == "source");
  }
  SECTION("cache=off neither reads nor writes") {
    fs::remove_all(dir);
    CHECK(run("off", &from) == first);
    CHECK(from == "source");
    CHECK(files().empty());
  }
}
