// Issue 8, memory budget: before allocating, a bake estimates its peak memory (transport, I, A, IR
// buffers) and refuses with PPRT_ERROR_OUT_OF_MEMORY and a message giving the estimate when it is
// above max_memory (default 80% of physical memory). The estimate must be close to the real peak:
// each bake runs in a forked child (no device exists in this process before the fork) that measures
// its RSS before the bake and its peak RSS (VmHWM, reset through /proc/self/clear_refs) after it,
// and the increase must be within 25% of the report's memory_estimate_bytes. The meshes are the
// suite's bumpy spheres on a ground plane, written to PLY here, sized like the bunny's versions
// (bumpy(5): 10,867 vertices, res2 has 8,171; bumpy(4): 3,187, res3 has 1,889; bumpy(7): 164,467).
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/sysinfo.h"
#include "pprt/pprt.h"
#include "scene/scene.h"
#include "shapes.h"
#include "support.h"
#include "transport/bake.h"
#include "api_util.h"

namespace {

int64_t statusBytes(const char* key) {
  std::ifstream f("/proc/self/status");
  std::string line;
  const size_t n = std::strlen(key);
  while (std::getline(f, line))
    if (line.compare(0, n, key) == 0 && line.size() > n && line[n] == ':') return std::atoll(line.c_str() + n + 1) * 1024;
  return -1;
}

bool resetPeak() {
  FILE* f = std::fopen("/proc/self/clear_refs", "w");
  if (!f) return false;
  bool ok = std::fputs("5", f) >= 0;
  ok = (std::fclose(f) == 0) && ok;
  return ok;
}

struct Measured {
  int64_t ok = 0;          // 1: measured; 0: the child failed; -1: the peak could not be reset
  int64_t before = 0;      // RSS before the bake
  int64_t peak = 0;        // peak RSS during the bake
  int64_t estimate = 0;    // the report's memory_estimate_bytes
  int64_t reportPeak = 0;  // the report's peak_rss_bytes
  int64_t transport = 0;   // bytes of the final transport
};

// Bakes in a forked child and returns what it measured.
Measured measureBake(const std::string& mesh, int level, bool progressive, bool rgb, int overlap) {
  int fds[2];
  REQUIRE(pipe(fds) == 0);
  pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    close(fds[0]);
    Measured m;
    PPRTDevice dev = nullptr;
    PPRTScene scene = nullptr;
    if (pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE &&
        pprtNewSceneFromFile(dev, mesh.c_str(), &scene) == PPRT_ERROR_NONE) {
      if (rgb) pprtSetSceneAlbedo(scene, 0.8f, 0.5f, 0.3f);
      // Warm-up: kernels built, Embree's and PoCL's threads started, level-0 tables cached.
      PPRTBake warm = nullptr;
      PPRTTransport t = nullptr;
      pprtNewBake(scene, &warm);
      pprtSetBakeInt(warm, "level", 0);
      pprtSetBakeInt(warm, "bounces", 1);
      pprtCommitBake(warm);
      if (pprtExecuteBake(warm, &t) == PPRT_ERROR_NONE) pprtReleaseTransport(t);
      pprtReleaseBake(warm);
      PPRTBake bake = nullptr;
      pprtNewBake(scene, &bake);
      pprtSetBakeInt(bake, "level", level);
      pprtSetBakeInt(bake, "progressive", progressive);
      pprtSetBakeInt(bake, "overlap", overlap);
      pprtCommitBake(bake);
      m.before = statusBytes("VmRSS");
      if (!resetPeak()) {
        m.ok = -1;
      } else if (pprtExecuteBake(bake, &t) == PPRT_ERROR_NONE) {
        m.peak = statusBytes("VmHWM");
        const char* report = nullptr;
        pprtGetBakeReport(bake, &report);
        nlohmann::json j = nlohmann::json::parse(report);
        m.estimate = j["memory_estimate_bytes"].get<int64_t>();
        m.reportPeak = j["peak_rss_bytes"].get<int64_t>();
        m.transport = j["levels"].back()["transport_bytes"].get<int64_t>();
        m.ok = 1;
        pprtReleaseTransport(t);
      }
      pprtReleaseBake(bake);
      pprtReleaseScene(scene);
    }
    if (write(fds[1], &m, sizeof m) != ssize_t(sizeof m)) _exit(2);
    _exit(0);
  }
  close(fds[1]);
  Measured m;
  ssize_t got = read(fds[0], &m, sizeof m);
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  REQUIRE(got == ssize_t(sizeof m));
  return m;
}

std::string writeBumpy(int subdivisions) {
  const std::string path = pprt_test::tempDir() + "/bumpy" + std::to_string(subdivisions) + ".ply";
  pprt_test::writeMesh(pprt_test::bumpy(subdivisions, true), path, /*binary=*/true);
  return path;
}

// What a measured configuration is: which mesh, how it is baked.
struct Config {
  std::string mesh;
  int level;
  bool progressive, rgb;
  int overlap;
};

void checkEstimate(const Config& c) {
  Measured m = measureBake(c.mesh, c.level, c.progressive, c.rgb, c.overlap);
  INFO("the peak RSS is reset through /proc/self/clear_refs (Linux 4.0 and later)");
  REQUIRE(m.ok != -1);
  REQUIRE(m.ok == 1);
  const double used = double(m.peak - m.before);
  INFO(c.mesh << " level " << c.level << (c.progressive ? " progressive" : "") << (c.rgb ? " rgb" : "")
              << (c.overlap == 1 ? " overlap" : "")
              << ": estimate " << m.estimate / 1048576.0 << " MiB, measured peak increase " << used / 1048576.0
              << " MiB (RSS before " << m.before / 1048576.0 << " MiB), transport " << m.transport / 1048576.0
              << " MiB");
  CHECK(m.reportPeak >= m.peak - (4 << 20));  // the report's peak is the process's
  CHECK(used > 0);
  CHECK(double(m.estimate) >= 0.75 * used);
  CHECK(double(m.estimate) <= 1.25 * used);
  // What the bake adds to the process stays under twice the final transport, one-shot or
  // progressive. The process's fixed start-up (PoCL, LLVM, Embree: "RSS before") does not grow
  // with the mesh and is not counted.
  CHECK(used < 2.0 * double(m.transport));
}

}  // namespace

// RSS under AddressSanitizer is dominated by shadow memory and quarantine: [no-sanitizer].
TEST_CASE("the memory estimate is within 25% of the measured peak", "[memory][no-sanitizer]") {
  const std::string mid = writeBumpy(5), small = writeBumpy(4);
  const Config configs[] = {
      {mid, 4, false, false, -1},   // transport-dominated, grey
      {mid, 4, false, true, -1},    // RGB: 3 channels of transport and IR chunks
      {small, 5, false, false, -1}, // fewer vertices, more cells
      {mid, 4, true, false, -1},    // progressive 0..4, overlap auto (off on a CPU device)
      {mid, 4, true, false, 1},     // progressive 0..4 with overlap
  };
  for (const Config& c : configs) checkEstimate(c);
}

TEST_CASE("the memory estimate holds on the bunny", "[memory][data][no-sanitizer]") {
  const std::string res2 = pprt_test::dataFile("meshes/bun_zipper_res2.ply");
  const Config configs[] = {{res2, 4, false, false, -1}, {res2, 4, false, true, -1},
                            {pprt_test::dataFile("meshes/bun_zipper_res3.ply"), 5, false, false, -1},
                            {res2, 4, true, false, -1}, {res2, 4, true, false, 1}};
  for (const Config& c : configs) checkEstimate(c);
}

TEST_CASE("a bake above max_memory is refused up front with the estimate", "[memory]") {
  const pprt_test::Mesh mesh = pprt_test::bumpy(5, true);
  pprt::SceneData s = pprt_test::toScene(mesh);
  pprt::BakeOptions o;
  o.level = 4;
  const int64_t estimate = pprt::estimateBakeBytes(s, o);
  REQUIRE(estimate > (16 << 20));

  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  PPRTScene scene = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, mesh.positions.data(), mesh.positions.size() / 3, mesh.triangles.data(),
                                 mesh.triangles.size() / 3, nullptr, &scene) == PPRT_ERROR_NONE);
  PPRTBake bake = nullptr;
  REQUIRE(pprtNewBake(scene, &bake) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(bake, "level", 4) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeFloat(bake, "max_memory", double(estimate) / 2) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(bake) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  auto start = std::chrono::steady_clock::now();
  CHECK(pprtExecuteBake(bake, &t) == PPRT_ERROR_OUT_OF_MEMORY);
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  CHECK(t == nullptr);
  CHECK(seconds < 5);  // refused before tracing
  const std::string msg = pprt_test::errorMessage(dev);
  INFO(msg);
  CHECK(msg.find(std::to_string(estimate >> 20) + " MiB") != std::string::npos);
  CHECK(msg.find("max_memory") != std::string::npos);

  // Just enough: the same bake goes through.
  REQUIRE(pprtSetBakeInt(bake, "level", 1) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeFloat(bake, "max_memory", double(estimate)) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(bake) == PPRT_ERROR_NONE);
  CHECK(pprtExecuteBake(bake, &t) == PPRT_ERROR_NONE);
  if (t) pprtReleaseTransport(t);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}

TEST_CASE("the default budget is 80% of physical memory", "[memory]") {
  // The smallest bumpy sphere whose RGB level-7 bake (98,304 cells a vertex) the default budget must
  // refuse on this machine: bumpy(6) needs ~49 GB of transport alone, each subdivision 4x that.
  const int64_t budget = int64_t(0.8 * double(pprt::physicalMemoryBytes()));
  pprt_test::Mesh mesh;
  int64_t estimate = 0;
  for (int subdivisions = 6; subdivisions <= 9 && estimate <= budget; ++subdivisions) {
    mesh = pprt_test::bumpy(subdivisions, false);
    pprt::SceneData s = pprt_test::toScene(mesh);
    s.albedo.assign(s.albedo.size(), 0.5f);
    for (size_t v = 0; v < s.vertexCount(); ++v) s.albedo[3 * v] = 0.8f;
    pprt::BakeOptions o;
    o.level = 7;
    estimate = pprt::estimateBakeBytes(s, o);
    CHECK(estimate > int64_t(3) * int64_t(s.vertexCount()) * 98304 * 4);
  }
  INFO("physical memory " << pprt::physicalMemoryBytes() / 1e9 << " GB, estimate " << estimate / 1e9 << " GB");
  REQUIRE(estimate > budget);
  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  PPRTScene scene = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, mesh.positions.data(), mesh.positions.size() / 3, mesh.triangles.data(),
                                 mesh.triangles.size() / 3, nullptr, &scene) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetSceneAlbedo(scene, 0.8f, 0.5f, 0.5f) == PPRT_ERROR_NONE);
  PPRTBake bake = nullptr;
  REQUIRE(pprtNewBake(scene, &bake) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(bake, "level", 7) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(bake) == PPRT_ERROR_NONE);
  const int64_t rssBefore = pprt::currentRssBytes();
  PPRTTransport t = nullptr;
  CHECK(pprtExecuteBake(bake, &t) == PPRT_ERROR_OUT_OF_MEMORY);
  CHECK(t == nullptr);
  CHECK(pprt::peakRssBytes() - rssBefore < (int64_t(512) << 20));  // refused, not attempted
  const std::string msg = pprt_test::errorMessage(dev);
  INFO(msg);
  CHECK(msg.find(std::to_string(estimate >> 20) + " MiB") != std::string::npos);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  pprtReleaseDevice(dev);
}
