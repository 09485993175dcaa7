// The bake's measurement switches (lib/tools/measurement.cpp): set through the tools'
// pprtToolsSetBakeMeasurement, no longer through the public pprtSetBakeInt.
#include <catch2/catch.hpp>

#include <nlohmann/json.hpp>

#include <string>

#include "api_util.h"
#include "pprt/pprt.h"
#include "shapes.h"
#include "tools/pprt_tools.h"

namespace {

struct Bake {
  PPRTDevice dev = nullptr;
  PPRTScene scene = nullptr;
  PPRTBake bake = nullptr;
  Bake() {
    REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
    const pprt_test::Mesh m = pprt_test::icosphere(1);
    REQUIRE(pprtNewSceneFromArrays(dev, m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                   m.triangles.size() / 3, nullptr, &scene) == PPRT_ERROR_NONE);
    REQUIRE(pprtNewBake(scene, &bake) == PPRT_ERROR_NONE);
    REQUIRE(pprtSetBakeInt(bake, "level", 0) == PPRT_ERROR_NONE);
  }
  ~Bake() {
    pprtReleaseBake(bake);
    pprtReleaseScene(scene);
    pprtReleaseDevice(dev);
  }
  // Runs the bake; returns the transport's channel count and fills the report's options.
  int64_t run(nlohmann::json* options) {
    REQUIRE(pprtCommitBake(bake) == PPRT_ERROR_NONE);
    PPRTTransport t = nullptr;
    REQUIRE(pprtExecuteBake(bake, &t) == PPRT_ERROR_NONE);
    int64_t channels = 0;
    REQUIRE(pprtGetTransportInt(t, "channels", &channels) == PPRT_ERROR_NONE);
    pprtReleaseTransport(t);
    const char* json = nullptr;
    REQUIRE(pprtGetBakeReport(bake, &json) == PPRT_ERROR_NONE);
    *options = nlohmann::json::parse(json)["options"];
    return channels;
  }
};

}  // namespace

TEST_CASE("measurement switches are the tools', not pprtSetBakeInt's", "[api][measurement]") {
  Bake b;
  for (const char* name : {"skip_horizon", "skip_grey", "skip_unoccluded", "adaptive", "reuse_rays"}) {
    INFO(name);
    CHECK(pprtSetBakeInt(b.bake, name, 0) == PPRT_ERROR_INVALID_ARGUMENT);
    CHECK(pprt_test::errorMessage(b.dev).find("unknown bake option") != std::string::npos);
    CHECK(pprtToolsSetBakeMeasurement(b.bake, name, 1) == PPRT_ERROR_NONE);
  }
  CHECK(pprtToolsSetBakeMeasurement(b.bake, "level", 0) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(b.dev).find("unknown measurement switch 'level'") != std::string::npos);
  CHECK(pprtToolsSetBakeMeasurement(b.bake, "adaptive", 2) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtToolsSetBakeMeasurement(b.bake, nullptr, 0) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtToolsSetBakeMeasurement(nullptr, "adaptive", 0) == PPRT_ERROR_INVALID_ARGUMENT);
}

TEST_CASE("a measurement switch changes the bake it is set on", "[api][measurement]") {
  Bake b;
  nlohmann::json options;
  CHECK(b.run(&options) == 1);  // grey albedo: one channel
  CHECK(options["skip_grey"] == true);
  CHECK(options["adaptive"] == true);
  REQUIRE(pprtToolsSetBakeMeasurement(b.bake, "skip_grey", 0) == PPRT_ERROR_NONE);
  REQUIRE(pprtToolsSetBakeMeasurement(b.bake, "adaptive", 0) == PPRT_ERROR_NONE);
  CHECK(b.run(&options) == 3);
  CHECK(options["skip_grey"] == false);
  CHECK(options["adaptive"] == false);
  CHECK(options["skip_horizon"] == true);
}
