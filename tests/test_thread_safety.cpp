// Every thread-safety promise of pprt.h's opening comment, exercised with real threads and checked
// by results; scripts/test-tsan.sh runs this file under ThreadSanitizer, which fails on any data race.
#include <catch2/catch.hpp>

#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "api_util.h"
#include "pprt/pprt.h"
#include "support.h"

namespace {

// The octahedron: convex, vertex normals on the cube map's axes, so under a constant sky every
// vertex's radiance is exactly albedo * sky, at any level.
const float kOctaPositions[] = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
const uint32_t kOctaTriangles[] = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};

PPRTDevice newDevice() {
  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  return dev;
}

PPRTScene octahedron(PPRTDevice dev, float albedo) {
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, kOctaPositions, 6, kOctaTriangles, 8, nullptr, &s) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetSceneAlbedo(s, albedo, albedo, albedo) == PPRT_ERROR_NONE);
  return s;
}

// A sphere on a plane: occlusion and interreflection, long enough a bake for other threads to act.
PPRTScene sphereOnPlane(PPRTDevice dev, float albedo) {
  const pprt_test::Mesh m =
      pprt_test::merge(pprt_test::translate(pprt_test::icosphere(2), 0, 1.0, 0), pprt_test::plane(3, 4));
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                 m.triangles.size() / 3, nullptr, &s) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetSceneAlbedo(s, albedo, albedo, albedo) == PPRT_ERROR_NONE);
  return s;
}

PPRTBake committedBake(PPRTScene s, int level, int bounces, bool progressive = false) {
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "level", level) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "bounces", bounces) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "progressive", progressive) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  return b;
}

std::vector<float> readAll(PPRTTransport t) {
  int64_t ch = 0, v = 0, c = 0;
  pprtGetTransportInt(t, "channels", &ch);
  pprtGetTransportInt(t, "vertices", &v);
  pprtGetTransportInt(t, "cells", &c);
  std::vector<float> out(size_t(ch * v * c));
  if (pprtReadTransport(t, out.data(), out.size()) != PPRT_ERROR_NONE) out.clear();
  return out;
}

// Catch2's assertions are not thread-safe: worker threads record what they saw, the main thread checks.
struct Outcome {
  PPRTError error = PPRT_ERROR_UNKNOWN;
  std::string message;
  std::vector<float> values;
};

// A one-shot latch (C++17 has no std::latch).
struct Gate {
  std::mutex m;
  std::condition_variable cv;
  bool open = false;
  void release() {
    {
      std::lock_guard<std::mutex> g(m);
      open = true;
    }
    cv.notify_all();
  }
  void wait() {
    std::unique_lock<std::mutex> g(m);
    cv.wait(g, [&] { return open; });
  }
};

}  // namespace

TEST_CASE("threads: concurrent calls on one device, each with its own scene and bake", "[thread]") {
  PPRTDevice dev = newDevice();
  PPRTEnvironment sky = nullptr;  // shared by every thread
  REQUIRE(pprtNewEnvironment(dev, "constant:1,2,3", &sky) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(sky) == PPRT_ERROR_NONE);
  const int kThreads = 4;
  std::vector<Outcome> out(kThreads);
  std::vector<std::thread> threads;
  for (int i = 0; i < kThreads; ++i)
    threads.emplace_back([&, i] {
      Outcome& o = out[size_t(i)];
      const float albedo = 0.2f + 0.2f * float(i);
      PPRTScene s = nullptr;
      PPRTBake b = nullptr;
      PPRTTransport t = nullptr;
      const char* name = nullptr;
      std::vector<float> rgb(18, -1.0f);
      o.error = pprtNewSceneFromArrays(dev, kOctaPositions, 6, kOctaTriangles, 8, nullptr, &s);
      if (!o.error) o.error = pprtSetSceneAlbedo(s, albedo, albedo, albedo);
      if (!o.error) o.error = pprtNewBake(s, &b);
      if (!o.error) o.error = pprtSetBakeInt(b, "level", 1 + i % 2);
      if (!o.error) o.error = pprtCommitBake(b);
      if (!o.error) o.error = pprtExecuteBake(b, &t);
      if (!o.error) o.error = pprtGetDeviceString(dev, "name", &name);
      if (!o.error) o.error = pprtRelight(t, sky, rgb.data(), rgb.size());
      if (o.error) o.message = pprt_test::errorMessage(dev);
      for (float& x : rgb) x /= albedo;
      o.values = rgb;
      if (t) pprtReleaseTransport(t);
      if (b) pprtReleaseBake(b);
      if (s) pprtReleaseScene(s);
    });
  for (auto& t : threads) t.join();
  for (int i = 0; i < kThreads; ++i) {
    INFO("thread " << i << ": " << out[size_t(i)].message);
    REQUIRE(out[size_t(i)].error == PPRT_ERROR_NONE);
    for (size_t v = 0; v < 6; ++v)
      for (int c = 0; c < 3; ++c) CHECK(out[size_t(i)].values[3 * v + c] == Approx(c + 1).epsilon(1e-4));
  }
  pprtReleaseEnvironment(sky);
  pprtReleaseDevice(dev);
}

TEST_CASE("threads: two threads committing one device, then using it", "[thread]") {
  PPRTDevice dev = nullptr;
  REQUIRE(pprtNewDevice(&dev) == PPRT_ERROR_NONE);
  PPRTError e[2] = {PPRT_ERROR_UNKNOWN, PPRT_ERROR_UNKNOWN};
  std::string names[2];
  std::thread a([&] {
    e[0] = pprtCommitDevice(dev);
    const char* n = nullptr;
    if (!e[0]) e[0] = pprtGetDeviceString(dev, "name", &n);
    if (n) names[0] = n;
  });
  std::thread b([&] {
    e[1] = pprtCommitDevice(dev);
    const char* n = nullptr;
    if (!e[1]) e[1] = pprtGetDeviceString(dev, "name", &n);
    if (n) names[1] = n;
  });
  a.join();
  b.join();
  CHECK(e[0] == PPRT_ERROR_NONE);
  CHECK(e[1] == PPRT_ERROR_NONE);
  CHECK_FALSE(names[0].empty());
  CHECK(names[0] == names[1]);
  pprtReleaseDevice(dev);
}

TEST_CASE("threads: releasing every handle while a bake runs on another thread", "[thread]") {
  PPRTDevice dev = newDevice();
  PPRTScene scene = sphereOnPlane(dev, 0.6f);
  PPRTBake bake = committedBake(scene, 2, 2);
  Gate started, released;
  struct Ctx {
    Gate* started;
    Gate* released;
    std::atomic<bool> once{false};
  } ctx{&started, &released};
  auto progress = [](void* user, int, const char*, double, double) -> int {
    auto* c = static_cast<Ctx*>(user);
    if (!c->once.exchange(true)) {
      c->started->release();
      c->released->wait();  // the main thread has dropped its references meanwhile
    }
    return 1;
  };
  REQUIRE(pprtSetBakeProgressCallback(bake, progress, &ctx) == PPRT_ERROR_NONE);
  Outcome o;
  std::thread worker([&] {
    PPRTTransport t = nullptr;
    o.error = pprtExecuteBake(bake, &t);
    if (o.error) o.message = pprt_test::errorMessage(nullptr);
    if (t) {
      int64_t level = -1;
      pprtGetTransportInt(t, "level", &level);
      o.values = {float(level)};
      o.values.resize(1 + readAll(t).size());
      pprtReleaseTransport(t);  // the last reference to everything
    }
  });
  started.wait();
  CHECK(pprtReleaseBake(bake) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseScene(scene) == PPRT_ERROR_NONE);
  CHECK(pprtReleaseDevice(dev) == PPRT_ERROR_NONE);
  released.release();
  worker.join();
  INFO(o.message);
  REQUIRE(o.error == PPRT_ERROR_NONE);
  REQUIRE(o.values.size() > 1);
  CHECK(o.values[0] == 2.0f);
}

TEST_CASE("threads: setting albedo while a bake of the scene runs: the bake keeps its snapshot", "[thread]") {
  PPRTDevice dev = newDevice();
  PPRTScene scene = sphereOnPlane(dev, 0.5f);
  // The transport at albedo 0.5, baked alone.
  PPRTBake bake = committedBake(scene, 2, 0);
  PPRTTransport t0 = nullptr;
  REQUIRE(pprtExecuteBake(bake, &t0) == PPRT_ERROR_NONE);
  const std::vector<float> alone = readAll(t0);
  pprtReleaseTransport(t0);
  REQUIRE(!alone.empty());

  Gate started, changed;
  struct Ctx {
    Gate* started;
    Gate* changed;
    std::atomic<bool> once{false};
  } ctx{&started, &changed};
  auto progress = [](void* user, int, const char*, double, double) -> int {
    auto* c = static_cast<Ctx*>(user);
    if (!c->once.exchange(true)) {
      c->started->release();
      c->changed->wait();
    }
    return 1;
  };
  REQUIRE(pprtSetBakeProgressCallback(bake, progress, &ctx) == PPRT_ERROR_NONE);
  Outcome o;
  std::thread worker([&] {
    PPRTTransport t = nullptr;
    o.error = pprtExecuteBake(bake, &t);
    if (o.error) o.message = pprt_test::errorMessage(dev);
    if (t) {
      o.values = readAll(t);
      pprtReleaseTransport(t);
    }
  });
  started.wait();
  int64_t nv = 0;
  REQUIRE(pprtGetSceneInt(scene, "vertices", &nv) == PPRT_ERROR_NONE);
  std::vector<float> rgb(size_t(3 * nv), 1.0f), seen(size_t(3 * nv));
  CHECK(pprtSetSceneAlbedo(scene, 1.0f, 1.0f, 1.0f) == PPRT_ERROR_NONE);
  CHECK(pprtSetSceneVertexAlbedo(scene, rgb.data()) == PPRT_ERROR_NONE);
  CHECK(pprtGetSceneFloats(scene, "albedo", seen.data(), seen.size()) == PPRT_ERROR_NONE);
  CHECK(seen == rgb);
  changed.release();
  // Meanwhile, more swaps from here while the bake shades.
  for (int i = 0; i < 20; ++i) CHECK(pprtSetSceneAlbedo(scene, 1.0f, 1.0f, 1.0f) == PPRT_ERROR_NONE);
  worker.join();
  INFO(o.message);
  REQUIRE(o.error == PPRT_ERROR_NONE);
  REQUIRE(o.values.size() == alone.size());
  // Direct lighting only (bounces 0) scales with the albedo: the run used 0.5 throughout.
  for (size_t i = 0; i < alone.size(); ++i) REQUIRE(o.values[i] == Approx(alone[i]).epsilon(1e-6).margin(1e-12));
  // The next execute sees the change: twice the transport.
  REQUIRE(pprtSetBakeProgressCallback(bake, nullptr, nullptr) == PPRT_ERROR_NONE);
  PPRTTransport t2 = nullptr;
  REQUIRE(pprtExecuteBake(bake, &t2) == PPRT_ERROR_NONE);
  const std::vector<float> after = readAll(t2);
  REQUIRE(after.size() == alone.size());
  for (size_t i = 0; i < alone.size(); ++i) REQUIRE(after[i] == Approx(2 * alone[i]).epsilon(1e-5).margin(1e-12));
  pprtReleaseTransport(t2);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}

TEST_CASE("threads: albedo swaps racing executes and reads, with no ordering between them", "[thread]") {
  // No gates here: ThreadSanitizer sees the scene's data read by every execute and getter while
  // another thread swaps it, and each result is whole: one albedo or the other, never a mixture.
  PPRTDevice dev = newDevice();
  PPRTScene scene = octahedron(dev, 0.5f);
  PPRTBake bake = committedBake(scene, 0, 0);
  PPRTEnvironment sky = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "constant:1,1,1", &sky) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(sky) == PPRT_ERROR_NONE);
  std::atomic<int> wrong{0}, executes{0};
  std::thread baker([&] {
    for (int k = 0; k < 8; ++k) {
      PPRTTransport t = nullptr;
      std::vector<float> rgb(18), albedo(18);
      if (pprtExecuteBake(bake, &t) != PPRT_ERROR_NONE || pprtRelight(t, sky, rgb.data(), rgb.size()) != PPRT_ERROR_NONE) {
        ++wrong;
      } else {
        const float a = rgb[0] < 0.75f ? 0.5f : 1.0f;
        for (float x : rgb)
          if (std::abs(x - a) > 1e-4f * a) ++wrong;
        ++executes;
      }
      if (t) pprtReleaseTransport(t);
      if (pprtGetSceneFloats(scene, "albedo", albedo.data(), albedo.size()) != PPRT_ERROR_NONE) ++wrong;
      for (float x : albedo)
        if (x != albedo[0] || (x != 0.5f && x != 1.0f)) ++wrong;
    }
  });
  std::thread setter([&] {
    const std::vector<float> half(18, 0.5f);
    for (int k = 0; k < 40; ++k) {
      if (k % 2) {
        if (pprtSetSceneAlbedo(scene, 1.0f, 1.0f, 1.0f) != PPRT_ERROR_NONE) ++wrong;
      } else if (pprtSetSceneVertexAlbedo(scene, half.data()) != PPRT_ERROR_NONE) {
        ++wrong;
      }
    }
  });
  baker.join();
  setter.join();
  CHECK(wrong == 0);
  CHECK(executes == 8);
  pprtReleaseEnvironment(sky);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}

TEST_CASE("threads: a second execute of a running bake is refused; options set meanwhile un-commit it", "[thread]") {
  PPRTDevice dev = newDevice();
  PPRTScene scene = octahedron(dev, 0.5f);
  PPRTBake bake = committedBake(scene, 1, 1);
  Gate started, done;
  struct Ctx {
    Gate* started;
    Gate* done;
    std::atomic<bool> once{false};
  } ctx{&started, &done};
  auto progress = [](void* user, int, const char*, double, double) -> int {
    auto* c = static_cast<Ctx*>(user);
    if (!c->once.exchange(true)) {
      c->started->release();
      c->done->wait();
    }
    return 1;
  };
  REQUIRE(pprtSetBakeProgressCallback(bake, progress, &ctx) == PPRT_ERROR_NONE);
  Outcome o;
  std::thread worker([&] {
    PPRTTransport t = nullptr;
    o.error = pprtExecuteBake(bake, &t);
    if (t) {
      int64_t level = -1;
      pprtGetTransportInt(t, "level", &level);
      o.values = {float(level)};
      pprtReleaseTransport(t);
    }
  });
  started.wait();
  PPRTTransport t = nullptr;
  CHECK(pprtExecuteBake(bake, &t) == PPRT_ERROR_INVALID_OPERATION);
  CHECK(pprt_test::errorMessage(dev).find("already executing") != std::string::npos);
  CHECK(t == nullptr);
  CHECK(pprtSetBakeInt(bake, "level", 0) == PPRT_ERROR_NONE);  // the running execute keeps level 1
  int64_t level = -1;
  CHECK(pprtGetBakeInt(bake, "level", &level) == PPRT_ERROR_NONE);
  CHECK(level == 0);
  done.release();
  worker.join();
  CHECK(o.error == PPRT_ERROR_NONE);
  CHECK(o.values == std::vector<float>{1.0f});
  CHECK(pprtExecuteBake(bake, &t) == PPRT_ERROR_INVALID_OPERATION);
  CHECK(pprt_test::errorMessage(dev).find("changed since pprtCommitBake") != std::string::npos);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}

TEST_CASE("threads: error queries are per thread and per device", "[thread]") {
  PPRTDevice dev = newDevice();
  const int kThreads = 4, kRounds = 25;
  std::vector<std::string> bad(kThreads);
  std::vector<int> right(kThreads, 0), leftover(kThreads, 0);
  std::vector<std::thread> threads;
  for (int i = 0; i < kThreads; ++i)
    threads.emplace_back([&, i] {
      for (int r = 0; r < kRounds; ++r) {
        const std::string path = "/nonexistent/thread" + std::to_string(i) + "-" + std::to_string(r) + ".ply";
        PPRTScene s = nullptr;
        if (pprtNewSceneFromFile(dev, path.c_str(), &s) != PPRT_ERROR_IO) continue;
        const char* m = nullptr;
        if (pprtGetDeviceError(dev, &m) == PPRT_ERROR_IO && m && std::string(m).find(path) != std::string::npos)
          ++right[size_t(i)];
        else
          bad[size_t(i)] = m ? m : "(none)";
        if (pprtGetDeviceError(dev, &m) != PPRT_ERROR_NONE || m) ++leftover[size_t(i)];  // cleared by the query
        // An error without a device goes to this thread's NULL-device slot, not the device's.
        if (pprtReleaseScene(nullptr) == PPRT_ERROR_INVALID_ARGUMENT && pprtGetDeviceError(dev, nullptr) != PPRT_ERROR_NONE)
          ++leftover[size_t(i)];
        if (pprtGetDeviceError(nullptr, &m) != PPRT_ERROR_INVALID_ARGUMENT) ++leftover[size_t(i)];
      }
    });
  for (auto& t : threads) t.join();
  for (int i = 0; i < kThreads; ++i) {
    INFO("thread " << i << " saw: " << bad[size_t(i)]);
    CHECK(right[size_t(i)] == kRounds);
    CHECK(leftover[size_t(i)] == 0);
  }
  // None of the workers' errors is visible here.
  const char* m = nullptr;
  CHECK(pprtGetDeviceError(dev, &m) == PPRT_ERROR_NONE);
  CHECK(m == nullptr);
  // The first error since the last query is the one kept.
  PPRTScene s = nullptr;
  CHECK(pprtNewSceneFromFile(dev, "/nonexistent/first.ply", &s) == PPRT_ERROR_IO);
  CHECK(pprtNewSceneFromFile(dev, nullptr, &s) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtGetDeviceError(dev, &m) == PPRT_ERROR_IO);
  CHECK(std::string(m).find("first.ply") != std::string::npos);
  CHECK(pprtGetDeviceError(dev, &m) == PPRT_ERROR_NONE);
  pprtReleaseDevice(dev);
  // A new device never inherits an error (even one allocated where the last one was).
  PPRTDevice fresh = newDevice();
  CHECK(pprtGetDeviceError(fresh, &m) == PPRT_ERROR_NONE);
  pprtReleaseDevice(fresh);
}

TEST_CASE("threads: level and error callbacks call back into the library", "[thread]") {
  PPRTDevice dev = newDevice();
  PPRTScene scene = octahedron(dev, 0.5f);
  PPRTBake bake = committedBake(scene, 2, 1, /*progressive=*/true);
  PPRTEnvironment sky = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "constant:2,2,2", &sky) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(sky) == PPRT_ERROR_NONE);
  struct Ctx {
    PPRTDevice dev;
    PPRTScene scene;
    PPRTBake bake;
    PPRTEnvironment sky;
    std::string dir;
    std::vector<int> levels;
    std::vector<float> radiance;
    int failures = 0;
    int errorCallbacks = 0;
  } ctx{dev, scene, bake, sky, pprt_test::tempDir(), {}, {}, 0, 0};
  auto onError = [](void* user, PPRTError, const char*) {
    auto* c = static_cast<Ctx*>(user);
    ++c->errorCallbacks;
    const char* name = nullptr;  // the callback runs without the device's lock held
    if (pprtGetDeviceString(c->dev, "name", &name) != PPRT_ERROR_NONE) ++c->failures;
  };
  REQUIRE(pprtSetDeviceErrorCallback(dev, onError, &ctx) == PPRT_ERROR_NONE);
  auto onLevel = [](void* user, PPRTTransport t, const PPRTLevelInfo* info) -> int {
    auto* c = static_cast<Ctx*>(user);
    c->levels.push_back(info->level);
    PPRTBakeProgress p;
    const char* report = nullptr;
    std::vector<float> rgb(18);
    if (pprtGetBakeProgress(c->bake, &p) != PPRT_ERROR_NONE) ++c->failures;
    if (pprtGetBakeReport(c->bake, &report) != PPRT_ERROR_NONE) ++c->failures;
    if (pprtRelight(t, c->sky, rgb.data(), rgb.size()) != PPRT_ERROR_NONE) ++c->failures;
    const std::string path = c->dir + "/cb.L" + std::to_string(info->level) + ".pprt";
    if (pprtSaveTransport(t, path.c_str()) != PPRT_ERROR_NONE) ++c->failures;
    if (pprtSetSceneAlbedo(c->scene, 0.25f, 0.25f, 0.25f) != PPRT_ERROR_NONE) ++c->failures;  // for the next execute
    int64_t level = 0;
    if (pprtSetBakeInt(c->bake, "levle", 1) != PPRT_ERROR_INVALID_ARGUMENT) ++c->failures;  // fires onError
    if (pprtGetBakeInt(c->bake, "level", &level) != PPRT_ERROR_NONE || level != 2) ++c->failures;
    c->radiance.insert(c->radiance.end(), rgb.begin(), rgb.end());
    return 1;
  };
  REQUIRE(pprtSetBakeLevelCallback(bake, onLevel, &ctx) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(bake, &t) == PPRT_ERROR_NONE);
  CHECK(ctx.failures == 0);
  CHECK(ctx.errorCallbacks == 3);
  CHECK(ctx.levels == std::vector<int>{0, 1, 2});
  REQUIRE(ctx.radiance.size() == 3 * 18);
  for (float x : ctx.radiance) CHECK(x == Approx(1.0f).epsilon(1e-4));  // 0.5 * 2: the snapshot's albedo
  std::string first = pprt_test::errorMessage(dev);
  CHECK(first.find("levle") != std::string::npos);
  // A file saved from the callback loads.
  PPRTTransport u = nullptr;
  CHECK(pprtLoadTransport(dev, (ctx.dir + "/cb.L1.pprt").c_str(), &u) == PPRT_ERROR_NONE);
  if (u) pprtReleaseTransport(u);
  pprtReleaseTransport(t);
  pprtReleaseEnvironment(sky);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}

TEST_CASE("threads: two devices bake in parallel and agree", "[thread]") {
  PPRTDevice devs[2] = {newDevice(), newDevice()};
  Outcome out[2];
  std::vector<std::thread> threads;
  for (int i = 0; i < 2; ++i)
    threads.emplace_back([&, i] {
      PPRTScene s = nullptr;
      PPRTBake b = nullptr;
      PPRTTransport t = nullptr;
      const pprt_test::Mesh m = pprt_test::icosphere(2);
      Outcome& o = out[i];
      o.error = pprtNewSceneFromArrays(devs[i], m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                       m.triangles.size() / 3, nullptr, &s);
      if (!o.error) o.error = pprtNewBake(s, &b);
      if (!o.error) o.error = pprtSetBakeInt(b, "level", 2);
      if (!o.error) o.error = pprtCommitBake(b);
      if (!o.error) o.error = pprtExecuteBake(b, &t);
      if (o.error) o.message = pprt_test::errorMessage(devs[i]);
      if (t) o.values = readAll(t);
      if (t) pprtReleaseTransport(t);
      if (b) pprtReleaseBake(b);
      if (s) pprtReleaseScene(s);
    });
  for (auto& t : threads) t.join();
  for (int i = 0; i < 2; ++i) {
    INFO(out[i].message);
    REQUIRE(out[i].error == PPRT_ERROR_NONE);
  }
  REQUIRE(!out[0].values.empty());
  CHECK(out[0].values == out[1].values);
  pprtReleaseDevice(devs[0]);
  pprtReleaseDevice(devs[1]);
}

TEST_CASE("threads: committing an environment while other threads relight with it", "[thread]") {
  PPRTDevice dev = newDevice();
  PPRTScene scene = octahedron(dev, 0.5f);
  PPRTBake bake = committedBake(scene, 1, 0);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(bake, &t) == PPRT_ERROR_NONE);
  PPRTEnvironment sky = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "constant:1,1,1", &sky) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(sky) == PPRT_ERROR_NONE);
  std::atomic<bool> stop{false};
  std::vector<int> wrong(2, 0), runs(2, 0);
  std::vector<std::string> what(2);
  std::vector<std::thread> readers;
  for (int i = 0; i < 2; ++i)
    readers.emplace_back([&, i] {
      std::vector<float> rgb(18);
      while (!stop.load() || runs[size_t(i)] == 0) {
        const PPRTError e = pprtRelight(t, sky, rgb.data(), rgb.size());
        if (e != PPRT_ERROR_NONE) {
          // Between a set and its commit the environment is uncommitted (OIDN's rule), and says so.
          const std::string m = pprt_test::errorMessage(dev);
          if (e != PPRT_ERROR_INVALID_OPERATION || m.find("pprtCommitEnvironment") == std::string::npos) {
            ++wrong[size_t(i)];
            what[size_t(i)] = m;
          }
          continue;
        }
        ++runs[size_t(i)];
        // Either scale, never a mixture: 0.5 * 1 or 0.5 * 3.
        const float expected = std::abs(rgb[0] - 0.5f) < 1e-4f ? 0.5f : 1.5f;
        bool ok = true;
        for (float x : rgb) ok = ok && std::abs(x - expected) < 1e-4f * expected;
        const float r0 = rgb[0];
        if (!ok) {
          ++wrong[size_t(i)];
          what[size_t(i)] = "radiance " + std::to_string(r0);
        }
      }
    });
  for (int k = 0; k < 20; ++k) {
    CHECK(pprtSetEnvironmentFloat(sky, "scale", k % 2 ? 1.0 : 3.0) == PPRT_ERROR_NONE);
    CHECK(pprtCommitEnvironment(sky) == PPRT_ERROR_NONE);
  }
  stop = true;
  for (auto& r : readers) r.join();
  INFO(what[0] << " / " << what[1]);
  CHECK(wrong == std::vector<int>{0, 0});
  CHECK(runs[0] > 0);
  pprtReleaseEnvironment(sky);
  pprtReleaseTransport(t);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}

TEST_CASE("threads: first relights of one compact transport from several threads", "[thread]") {
  // The first relight of a compact transport lists its indices for the device; threads that race
  // to it all get the serial answer.
  PPRTDevice dev = newDevice();
  PPRTScene scene = sphereOnPlane(dev, 0.7f);
  PPRTBake bake = committedBake(scene, 2, 1);
  PPRTTransport dense = nullptr;
  REQUIRE(pprtExecuteBake(bake, &dense) == PPRT_ERROR_NONE);
  PPRTEnvironment sky = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "sky", &sky) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(sky) == PPRT_ERROR_NONE);
  int64_t vertices = 0;
  REQUIRE(pprtGetTransportInt(dense, "vertices", &vertices) == PPRT_ERROR_NONE);
  std::vector<float> expected;
  for (int round = 0; round < 2; ++round) {  // the first round's transport answers serially
    PPRTTransport compact = nullptr;
    REQUIRE(pprtCompressTransport(dense, "keep", 20, &compact) == PPRT_ERROR_NONE);
    if (round == 0) {
      expected.resize(size_t(3 * vertices));
      REQUIRE(pprtRelight(compact, sky, expected.data(), expected.size()) == PPRT_ERROR_NONE);
      pprtReleaseTransport(compact);
      continue;
    }
    std::vector<Outcome> got(4);
    Gate gate;
    std::vector<std::thread> threads;
    for (size_t i = 0; i < got.size(); ++i)
      threads.emplace_back([&, i] {
        gate.wait();
        got[i].values.resize(size_t(3 * vertices));
        got[i].error = pprtRelight(compact, sky, got[i].values.data(), got[i].values.size());
      });
    gate.release();
    for (auto& th : threads) th.join();
    for (const Outcome& o : got) {
      REQUIRE(o.error == PPRT_ERROR_NONE);
      CHECK(o.values == expected);
    }
    pprtReleaseTransport(compact);
  }
  pprtReleaseEnvironment(sky);
  pprtReleaseTransport(dense);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}
