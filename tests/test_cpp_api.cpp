// pprt.hpp end to end: every handle through its wrapper (options set, read back and committed,
// a progressive bake with std::function callbacks, relighting, a file round trip), and errors as
// pprt::Exception with the library's code and message.
#include <catch2/catch.hpp>

#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "pprt/pprt.hpp"
#include "support.h"

namespace {

// The octahedron of examples/minimal.c: convex, its vertex normals on the cube map's axes, so under a
// constant sky the radiance of every vertex is exactly albedo * sky.
const std::vector<float> kPositions = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
const std::vector<uint32_t> kTriangles = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};

pprt::DeviceRef committedDevice() {
  pprt::DeviceRef dev = pprt::newDevice();
  dev.set("threads", 2);
  dev.set("verbose", false);
  dev.commit();
  return dev;
}

}  // namespace

TEST_CASE("pprt.hpp: device options are typed, read back, and fixed at commit", "[api][cpp]") {
  pprt::DeviceRef dev = pprt::newDevice();
  dev.set("threads", 3);
  dev.set("verbose", true);
  dev.set("cache", std::string("off"));
  CHECK(dev.get<int>("threads") == 3);
  CHECK(dev.get<bool>("verbose"));
  CHECK(dev.get<std::string>("cache") == "off");
  dev.set("verbose", false);
  CHECK_FALSE(dev.get<bool>("verbose"));
  try {
    dev.set("colour", "blue");
    FAIL("an unknown option was accepted");
  } catch (const pprt::Exception& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(e.what()).find("unknown string device option 'colour'") != std::string::npos);
  }
  // Read-only values need the commit.
  try {
    dev.get<std::string>("name");
    FAIL("an uncommitted device gave its name");
  } catch (const pprt::Exception& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_OPERATION);
    CHECK(std::string(e.what()).find("device not committed (call pprtCommitDevice)") != std::string::npos);
  }
  dev.commit();
  CHECK_FALSE(dev.get<std::string>("name").empty());
  CHECK(dev.clQueue() != nullptr);
  try {
    dev.set("threads", 1);
    FAIL("an option was changed after commit");
  } catch (const pprt::Exception& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_OPERATION);
    CHECK(std::string(e.what()).find("after pprtCommitDevice") != std::string::npos);
  }
  CHECK(dev.get<int>("threads") == 3);  // unchanged
  // Each failure above was taken by the wrapper: nothing is left pending.
  const char* m = nullptr;
  CHECK(dev.getError(&m) == PPRT_ERROR_NONE);
  CHECK(m == nullptr);
}

TEST_CASE("pprt.hpp: commit validation names the bad option", "[api][cpp]") {
  {
    pprt::DeviceRef dev = pprt::newDevice();
    dev.set("threads", -1);
    try {
      dev.commit();
      FAIL("threads = -1 was accepted");
    } catch (const pprt::Exception& e) {
      CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
      CHECK(std::string(e.what()).find("'threads' must be in 0..1024") != std::string::npos);
    }
  }
  {
    // A cache folder below a regular file cannot be created.
    const std::string file = pprt_test::tempDir() + "/plain-file";
    std::FILE* f = std::fopen(file.c_str(), "w");
    REQUIRE(f);
    std::fclose(f);
    pprt::DeviceRef dev = pprt::newDevice();
    dev.set("cache", file + "/cache");
    try {
      dev.commit();
      FAIL("an impossible cache folder was accepted");
    } catch (const pprt::Exception& e) {
      CHECK(e.code() == PPRT_ERROR_IO);
      CHECK(std::string(e.what()).find("cannot create the folder '" + file + "/cache'") != std::string::npos);
    }
  }
  pprt::DeviceRef dev = committedDevice();
  pprt::BakeRef bake = dev.newScene(kPositions, kTriangles).newBake();
  auto commitError = [&] {
    try {
      bake.commit();
    } catch (const pprt::Exception& e) {
      CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
      return std::string(e.what());
    }
    return std::string("committed");
  };
  bake.set("resume", true);
  bake.set("progressive", true);
  CHECK(commitError().find("resume = 1 needs the string option checkpoint") != std::string::npos);
  bake.set("checkpoint", pprt_test::tempDir() + "/ck");
  CHECK(commitError() == "committed");
  bake.set("progressive", false);
  CHECK(commitError().find("checkpoint needs progressive = 1") != std::string::npos);
  bake.set("checkpoint", "");
  bake.set("resume", false);
  bake.set("overlap", 1);
  CHECK(commitError().find("overlap = 1 needs progressive = 1") != std::string::npos);
  bake.set("overlap", -1);
  CHECK(commitError() == "committed");
  // A change after commit un-commits: execute says so.
  bake.set("bounces", 1);
  try {
    bake.execute();
    FAIL("a changed bake ran");
  } catch (const pprt::Exception& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_OPERATION);
    CHECK(std::string(e.what()).find("bake options changed since pprtCommitBake (commit again)") != std::string::npos);
  }
}

TEST_CASE("pprt.hpp: a progressive bake end to end on a procedural scene", "[api][cpp]") {
  pprt::DeviceRef dev = committedDevice();
  pprt::SceneRef scene = dev.newScene(kPositions, kTriangles);
  CHECK(scene.getInt("vertices") == 6);
  CHECK(scene.getInt("triangles") == 8);
  scene.setAlbedo(0.5f, 0.5f, 0.5f);
  CHECK(scene.getFloats("albedo") == std::vector<float>(18, 0.5f));

  pprt::BakeRef bake = scene.newBake();
  bake.set("level", 2);
  bake.set("bounces", 2);
  bake.set("progressive", true);
  bake.set("threshold", 0.01);
  bake.set("back_faces", "winding");
  CHECK(bake.get<int>("level") == 2);
  CHECK(bake.get<bool>("progressive"));
  CHECK(bake.get<double>("threshold") == 0.01);
  CHECK(bake.get<std::string>("back_faces") == "winding");
  CHECK(bake.get<int>("overlap") == -1);  // the default

  std::vector<int> levels, cells;
  bake.setLevelCallback([&](const pprt::TransportRef& t, const PPRTLevelInfo& info) {
    levels.push_back(info.level);
    cells.push_back(int(t.getInt("cells")));
    return true;
  });
  int progressCalls = 0;
  bake.setProgressCallback([&](int, const char*, double, double) {
    ++progressCalls;
    return true;
  });
  bake.commit();
  pprt::TransportRef t = bake.execute();
  CHECK(levels == std::vector<int>{0, 1, 2});
  CHECK(cells == std::vector<int>{6, 24, 96});
  CHECK(progressCalls > 0);
  CHECK(t.getInt("level") == 2);
  CHECK(t.getInt("channels") == 1);  // grey albedo
  CHECK(bake.report().find("\"levels\"") != std::string::npos);

  pprt::EnvironmentRef sky = dev.newEnvironment("constant:1,2,3");
  sky.set("scale", 2.0);
  CHECK(sky.get<double>("scale") == 2.0);
  CHECK(sky.get<std::string>("layout") == "auto");
  sky.commit();
  const std::vector<float> rgb = t.relight(sky);
  REQUIRE(rgb.size() == 18);
  for (size_t v = 0; v < 6; ++v)
    for (int c = 0; c < 3; ++c) CHECK(rgb[3 * v + c] == Approx(0.5 * 2.0 * (c + 1)).epsilon(1e-4));
  CHECK(t.relight(sky.project(2)) == rgb);  // the same light as an array

  const std::string path = pprt_test::tempDir() + "/cpp.pprt";
  t.save(path);
  pprt::TransportRef loaded = dev.loadTransport(path);
  CHECK(loaded.read() == t.read());
  CHECK(loaded.triangles().size() == kTriangles.size());
}

TEST_CASE("pprt.hpp: errors are exceptions; callback exceptions reach the caller", "[api][cpp]") {
  pprt::DeviceRef dev = committedDevice();
  try {
    dev.newScene("/nonexistent/mesh.ply");
    FAIL("a missing file loaded");
  } catch (const pprt::Exception& e) {
    CHECK(e.code() == PPRT_ERROR_IO);
    CHECK(std::string(e.what()).find("/nonexistent/mesh.ply") != std::string::npos);
  }
  pprt::BakeRef bake = dev.newScene(kPositions, kTriangles).newBake();
  try {
    bake.execute();
    FAIL("an uncommitted bake ran");
  } catch (const pprt::Exception& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_OPERATION);
    CHECK(std::string(e.what()).find("bake not committed (call pprtCommitBake)") != std::string::npos);
  }
  bake.set("level", 1);
  bake.set("progressive", true);
  bake.commit();
  bake.setLevelCallback([](const pprt::TransportRef&, const PPRTLevelInfo& info) -> bool {
    if (info.level == 0) throw std::runtime_error("stop at level 0");
    return true;
  });
  CHECK_THROWS_WITH(bake.execute(), "stop at level 0");
  CHECK(dev.getError() == PPRT_ERROR_NONE);  // the cancellation it caused was taken
  bake.setLevelCallback(nullptr);
  bake.setProgressCallback([](int, const char*, double, double) { return false; });
  try {
    bake.execute();
    FAIL("a cancelled bake finished");
  } catch (const pprt::Exception& e) {
    CHECK(e.code() == PPRT_ERROR_CANCELLED);
  }
  bake.setProgressCallback(nullptr);
  CHECK(bake.execute().getInt("level") == 1);
}
