// The bake end to end on procedural scenes: analytic cases, kernel vs a double-precision host
// implementation, determinism, skips.
#include <catch2/catch.hpp>

#include <cmath>
#include <numeric>

#include "sphere/cells.h"
#include "support.h"
#include "transport/bake.h"
#include "visibility/visibility.h"

using namespace pprt;
using pprt_test::Mesh;

namespace {

std::shared_ptr<ClDevice> testDevice() {
  static std::shared_ptr<ClDevice> dev = std::make_shared<ClDevice>(std::map<std::string, std::string>{}, nullptr);
  return dev;
}

std::vector<float> constantLight(int level, float r, float g, float b) {
  std::vector<float> l;
  for (int64_t j = 0; j < cellCount(level); ++j) l.insert(l.end(), {r, g, b});
  return l;
}

BakeResult bake(const SceneData& s, int level, int bounces, bool adaptive = true, int threads = 2) {
  BakeOptions o;
  o.level = level;
  o.bounces = bounces;
  o.adaptive = adaptive;
  o.threads = threads;
  return runBake(testDevice(), std::make_shared<SceneData>(s), o, {});
}

std::vector<float> readAll(const Transport& t) {
  std::vector<float> v(t.floatCount());
  t.read(v.data());
  return v;
}

}  // namespace

TEST_CASE("a convex mesh under a constant sky gives rho * L0 at every level", "[transport]") {
  SceneData s = pprt_test::toScene(pprt_test::icosphere(2), 0.7f);
  for (int level = 0; level <= 4; ++level) {
    for (int bounces : {0, 2, 8}) {
      BakeResult r = bake(s, level, bounces);
      REQUIRE(r.levels.size() == 1);
      CHECK(r.levels[0].occludedRays == 0);
      CHECK(r.levels[0].irSkipped);
      CHECK(r.transport->channels == 1);
      std::vector<float> rgb = relightHost(*r.transport, constantLight(level, 1.0f, 2.0f, 3.0f));
      double worst = 0;
      for (size_t v = 0; v < s.vertexCount(); ++v)
        for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(rgb[3 * v + c] / (0.7 * (c + 1)) - 1.0));
      INFO("level " << level << " bounces " << bounces);
      CHECK(worst < 1e-5);
    }
  }
}
