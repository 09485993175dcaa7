// Progressive bakes: ray reuse across levels, per-level publication and cancel, overlap, equality
// with a one-shot bake, checkpoints and resume; the level scheduler's order of work.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <future>
#include <mutex>

#include "progressive/checkpoint.h"
#include "progressive/scheduler.h"
#include "sphere/cells.h"
#include "support.h"
#include "transport/bake.h"

using namespace pprt;

namespace {

std::shared_ptr<ClDevice> device() {
  static auto dev = std::make_shared<ClDevice>(std::map<std::string, std::string>{}, nullptr);
  return dev;
}

std::shared_ptr<SceneData> scene() {
  static auto s = std::make_shared<SceneData>(pprt_test::toScene(
      pprt_test::merge(pprt_test::plane(2.0, 8), pprt_test::translate(pprt_test::icosphere(2, 0.5), 0.2, 0.55, -0.1)), 0.7f));
  return s;
}

std::vector<float> readAll(const Transport& t) {
  std::vector<float> v(t.floatCount());
  t.read(v.data());
  return v;
}

}  // namespace

TEST_CASE("a progressive bake traces only new rays and ends equal to a one-shot bake", "[progressive]") {
  const int R = 3;
  BakeOptions o;
  o.level = R;
  o.bounces = 2;
  o.progressive = true;
  std::vector<int> published;
  std::vector<std::vector<float>> perLevel;
  BakeCallbacks cb;
  cb.onLevel = [&](const std::shared_ptr<Transport>& t, const LevelReport& r) {
    published.push_back(r.level);
    CHECK(t->level == uint32_t(r.level));
    CHECK(t->cells == uint32_t(cellCount(r.level)));
    perLevel.push_back(readAll(*t));
    return true;
  };
  BakeResult prog = runBake(device(), scene(), o, cb);
  REQUIRE(published == std::vector<int>{0, 1, 2, 3});

  BakeOptions one = o;
  one.progressive = false;
  BakeResult shot = runBake(device(), scene(), one, {});
  std::vector<float> a = readAll(*prog.transport), b = readAll(*shot.transport);
  REQUIRE(a.size() == b.size());
  // Same rays (a reused ray is the parent's identical ray), same kernels: identical.
  CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
  CHECK(std::memcmp(perLevel.back().data(), b.data(), b.size() * sizeof(float)) == 0);

  // Rays: the sum over levels of new rays = the one-shot rays + the samples traced at a coarse level
  // whose finest cell lies wholly below the horizon (a coarse straddling cell needs them, level R not).
  int64_t traced = 0, reusedAtR = prog.levels.back().raysReused;
  for (auto& l : prog.levels) traced += l.raysTraced;
  const SceneData& s = *scene();
  const CellLevel& fine = cellLevel(R);
  int64_t expectedExtra = 0, expectedReusedAtR = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    Vec3 n(s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]);
    for (int64_t j = 0; j < fine.count; ++j) {
      uint32_t rank = fine.sampleRank[size_t(j)];
      int first = 0;
      while ((uint64_t(1) << (2 * first)) <= rank) ++first;  // first level whose sequence holds it
      int64_t coarse = j >> (2 * (R - first));
      bool belowFine = cellBelowHorizon(fine, j, n), belowCoarse = cellBelowHorizon(cellLevel(first), coarse, n);
      if (belowFine && !belowCoarse) ++expectedExtra;
      if (!belowFine && first < R) ++expectedReusedAtR;
    }
  }
  CHECK(traced == shot.levels[0].raysTraced + expectedExtra);
  CHECK(reusedAtR == expectedReusedAtR);
  CHECK(shot.levels[0].raysTraced == prog.levels.back().raysTraced + prog.levels.back().raysReused);
}

TEST_CASE("overlap on or off and ray reuse on or off give the same result", "[progressive]") {
  BakeOptions o;
  o.level = 2;
  o.bounces = 2;
  o.progressive = true;
  o.overlap = 1;  // forced on (auto is off on PoCL's CPU device)
  std::vector<float> base = readAll(*runBake(device(), scene(), o, {}).transport);
  for (int variant = 0; variant < 3; ++variant) {
    BakeOptions p = o;
    if (variant == 0) p.overlap = 0;
    if (variant == 1) p.reuseRays = false;
    if (variant == 2) p.overlap = -1;
    std::vector<float> t = readAll(*runBake(device(), scene(), p, {}).transport);
    CHECK(std::memcmp(t.data(), base.data(), t.size() * sizeof(float)) == 0);
  }
}

TEST_CASE("a level callback that returns false cancels the bake", "[progressive]") {
  BakeOptions o;
  o.level = 3;
  o.progressive = true;
  int calls = 0;
  BakeCallbacks cb;
  cb.onLevel = [&](const std::shared_ptr<Transport>&, const LevelReport& r) {
    ++calls;
    return r.level < 1;
  };
  try {
    runBake(device(), scene(), o, cb);
    FAIL("no cancel");
  } catch (const Error& e) {
    CHECK(e.code() == PPRT_ERROR_CANCELLED);
  }
  CHECK(calls == 2);
}

TEST_CASE("resume after a cancelled bake continues from the last checkpoint with the same result", "[progressive]") {
  std::string prefix = pprt_test::tempDir() + "/T.pprt";
  BakeOptions o;
  o.level = 3;
  o.bounces = 2;
  o.progressive = true;
  o.checkpoint = prefix;
  BakeCallbacks stopAt2;
  stopAt2.onLevel = [](const std::shared_ptr<Transport>&, const LevelReport& r) { return r.level < 2; };
  CHECK_THROWS_AS(runBake(device(), scene(), o, stopAt2), Error);
  CHECK(std::filesystem::exists(checkpointPath(prefix, 1)));
  CHECK_FALSE(std::filesystem::exists(checkpointPath(prefix, 2)));  // level 2 was not accepted

  // A checkpoint of another scene is ignored.
  Visibility ignored;
  CHECK_FALSE(readCheckpoint(checkpointPath(prefix, 1), 12345, scene()->vertexCount(), &ignored));

  o.resume = true;
  std::vector<int> published;
  BakeCallbacks cb;
  cb.onLevel = [&](const std::shared_ptr<Transport>&, const LevelReport& r) {
    published.push_back(r.level);
    return true;
  };
  BakeResult resumed = runBake(device(), scene(), o, cb);
  CHECK(resumed.resumedFromLevel == 1);
  CHECK(published == std::vector<int>{2, 3});
  CHECK(resumed.levels.front().raysReused > 0);
  CHECK_FALSE(std::filesystem::exists(checkpointPath(prefix, 1)));  // removed on completion

  BakeOptions fresh = o;
  fresh.checkpoint.clear();
  fresh.resume = false;
  std::vector<float> a = readAll(*resumed.transport), b = readAll(*runBake(device(), scene(), fresh, {}).transport);
  CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);

  // A corrupted checkpoint is never trusted: the bake falls back to the older intact one.
  o.resume = false;
  CHECK_THROWS_AS(runBake(device(), scene(), o, stopAt2), Error);
  {
    std::FILE* f = std::fopen(checkpointPath(prefix, 1).c_str(), "r+b");
    REQUIRE(f);
    std::fseek(f, 60, SEEK_SET);
    int c = std::fgetc(f);
    std::fseek(f, 60, SEEK_SET);
    std::fputc(c ^ 0x55, f);
    std::fclose(f);
  }
  o.resume = true;
  BakeResult restarted = runBake(device(), scene(), o, {});
  CHECK(restarted.resumedFromLevel == 0);
  std::vector<float> c = readAll(*restarted.transport);
  CHECK(std::memcmp(c.data(), b.data(), c.size() * sizeof(float)) == 0);
}

namespace {

// A backend that records what the scheduler asks of it; shading runs on a thread of its own (as
// the cluster's V2 job does) when deferred.
class RecordingBackend final : public LevelBackend {
public:
  explicit RecordingBackend(bool deferred) : deferred_(deferred) {}
  std::shared_ptr<Visibility> trace(int level, const Visibility* parent) override {
    auto v = std::make_shared<Visibility>();
    v->level = level;
    std::lock_guard<std::mutex> g(lock_);
    events.push_back("T" + std::to_string(level) + "<" + (parent ? std::to_string(parent->level) : "-"));
    return v;
  }
  std::future<void> shade(int level, const std::shared_ptr<Visibility>& vis) override {
    record("S" + std::to_string(level) + "=" + std::to_string(vis->level));
    auto publish = [this, level] { record("P" + std::to_string(level)); };
    if (deferred_) return std::async(std::launch::async, publish);
    publish();
    std::promise<void> done;
    done.set_value();
    return done.get_future();
  }
  void wait(std::future<void>& shading) override {
    shading.get();
    record("W");
  }
  void checkpoint(int level, const std::shared_ptr<const Visibility>&) override { record("C" + std::to_string(level)); }
  std::vector<std::string> events;

private:
  void record(const std::string& e) {
    std::lock_guard<std::mutex> g(lock_);
    events.push_back(e);
  }
  bool deferred_;
  std::mutex lock_;
};

}  // namespace

TEST_CASE("the level scheduler traces with the parent's rays and publishes in level order", "[progressive]") {
  SECTION("shading done when shade returns") {
    RecordingBackend b(false);
    LevelPlan plan;
    plan.first = 0;
    plan.last = 2;
    std::shared_ptr<Visibility> last = runLevels(b, plan);
    REQUIRE(last->level == 2);
    CHECK(b.events == std::vector<std::string>{"T0<-", "S0=0", "P0", "C0", "T1<0", "W", "S1=1", "P1", "C1", "T2<1",
                                               "W", "S2=2", "P2", "W"});
  }
  SECTION("deferred shading: the next level is traced meanwhile, shaded after the previous publishes") {
    RecordingBackend b(true);
    LevelPlan plan;
    plan.first = 1;
    plan.last = 2;
    plan.resumed = std::make_shared<Visibility>();
    plan.resumed->level = 0;
    runLevels(b, plan);
    std::vector<std::string> e = b.events;
    auto at = [&e](const std::string& s) { return std::find(e.begin(), e.end(), s) - e.begin(); };
    REQUIRE(e.size() == 9);
    CHECK(e.front() == "T1<0");  // resumed: level 0's rays are reused
    CHECK(at("P1") < at("S2=2"));
    CHECK(at("S1=1") < at("T2<1"));
    CHECK(at("C1") < at("T2<1"));
    CHECK(e.back() == "W");
  }
  SECTION("trace ahead: every level traced once, from its parent, and shaded in order") {
    RecordingBackend b(false);
    LevelPlan plan;
    plan.first = 0;
    plan.last = 3;
    plan.traceAhead = true;
    runLevels(b, plan);
    std::vector<std::string> e = b.events;
    auto at = [&e](const std::string& s) { return std::find(e.begin(), e.end(), s) - e.begin(); };
    for (int r = 0; r <= 3; ++r) {
      const std::string t = "T" + std::to_string(r) + "<" + (r ? std::to_string(r - 1) : "-");
      CHECK(std::count(e.begin(), e.end(), t) == 1);
      CHECK(at(t) < at("S" + std::to_string(r) + "=" + std::to_string(r)));
      if (r > 0) CHECK(at("P" + std::to_string(r - 1)) < at("S" + std::to_string(r) + "=" + std::to_string(r)));
    }
  }
}
