// pprt-bench-progressive MESH [--levels 4] [--bounces 2] [--csv progressive.csv]
// Time from the bake call to each level's publication, progressive levels 0..R, with a cold and a
// warm PoCL kernel cache and with the trace/IR overlap on and off; each configuration in its own
// child process (a fresh POCL_CACHE_DIR for "cold"). The scene is loaded and the device created
// before the clock starts, as in an editor that keeps both; the kernels build in the background
// from device creation on, so a cold build overlaps the BVH build.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/sysinfo.h"
#include "scene/scene.h"
#include "transport/bake.h"

using namespace pprt;

int main(int argc, char** argv) {
  std::string mesh, csv = "bench_progressive.csv", only;
  int levels = 4, bounces = 2;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--levels" && i + 1 < argc) levels = std::stoi(argv[++i]);
    else if (a == "--bounces" && i + 1 < argc) bounces = std::stoi(argv[++i]);
    else if (a == "--csv" && i + 1 < argc) csv = argv[++i];
    else if (a == "--only" && i + 1 < argc) only = argv[++i];
    else if (a[0] != '-') mesh = a;
  }
  if (mesh.empty()) {
    std::fprintf(stderr, "usage: pprt-bench-progressive MESH [--levels 4] [--bounces 2] [--csv FILE] [--only cold-off|warm-off|warm-on|again-off]\n");
    return 2;
  }
  // The mesh is loaded here first so a bad path or file gets its message (the runs below are forked
  // children; loading touches no OpenCL).
  try {
    (void)loadScene(mesh);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-bench-progressive: %s\n", e.what());
    return 1;
  }
  const char* paper[] = {"456", "1407", "5566", "26496", "-", "-"};  // Table 2, V2, 17,730-vertex bunny, 12 nodes
  FILE* out = std::fopen(csv.c_str(), "w");
  if (out) std::fprintf(out, "cache,overlap,level,cells,rays_traced,rays_reused,published_ms,paper_v2_ms\n");
  std::string cold = "/tmp/pprt-bench-cold-cache-" + std::to_string(getpid());
  // "again": a second bake in the same process after reloading the scene, as in an editing session
  // (the device and its programs are ready; the first bake's times include loading the cached
  // programs alongside the BVH build).
  struct Config {
    const char* cache;
    bool overlap;
  } configs[] = {{"cold", false}, {"warm", false}, {"warm", true}, {"again", false}};  // off: the CPU default
  std::printf("%s, %d bounces, grey albedo 0.8; times from the bake call (scene loaded, device created; "
              "\"again\": the process's second bake, scene reloaded)\n",
              mesh.c_str(), bounces);
  std::printf("%-5s %-8s %6s %6s %10s %10s %12s %14s\n", "cache", "overlap", "level", "cells", "new rays", "reused",
              "published ms", "paper V2 ms");
  // Warm rows: PoCL's kernel cache and pprt's program binary cache filled, by a device made in a
  // child of its own (OpenCL must not be initialised in this process, which forks the runs).
  if (pid_t warm = fork(); warm == 0) {
    ClDevice dev(std::map<std::string, std::string>{}, nullptr);
    dev.waitForProgram();
    dev.kernel("pprt_ds");
    _exit(0);
  } else if (warm > 0) {
    int status = 0;
    waitpid(warm, &status, 0);
  }
  bool failed = false;
  for (const Config& c : configs) {
    if (!only.empty() && only != std::string(c.cache) + (c.overlap ? "-on" : "-off")) continue;
    int fds[2];
    if (pipe(fds) != 0) return 1;
    pid_t pid = fork();
    if (pid == 0) {
      close(fds[0]);
      if (std::string(c.cache) == "cold") {
        // Both caches empty: PoCL's kernel cache and pprt's program binaries.
        std::system(("rm -rf " + cold + " && mkdir -p " + cold).c_str());
        setenv("POCL_CACHE_DIR", cold.c_str(), 1);
        setenv("PPRT_CACHE_DIR", (cold + "/pprt").c_str(), 1);
      }
      try {
        const bool again = std::string(c.cache) == "again";
        auto scene = std::make_shared<SceneData>(loadScene(mesh));
        for (float& a : scene->albedo) a = 0.8f;
        auto dev = std::make_shared<ClDevice>(std::map<std::string, std::string>{}, nullptr);
        BakeOptions o;
        o.level = levels;
        o.bounces = bounces;
        o.progressive = true;
        o.overlap = c.overlap;
        if (again) {
          runBake(dev, scene, o, BakeCallbacks{});
          scene = std::make_shared<SceneData>(loadScene(mesh));  // the edited model
          for (float& a : scene->albedo) a = 0.8f;
        }
        BakeCallbacks cb;
        cb.onLevel = [&](const std::shared_ptr<Transport>&, const LevelReport& r) {
          char line[256];
          int n = std::snprintf(line, sizeof line, "%d %lld %lld %lld %.1f\n", r.level, (long long)r.cells,
                                (long long)r.raysTraced, (long long)r.raysReused, r.publishedMs);
          (void)!write(fds[1], line, size_t(n));
          return true;
        };
        runBake(dev, scene, o, cb);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "pprt-bench-progressive (%s, overlap %s): %s\n", c.cache, c.overlap ? "on" : "off", e.what());
        _exit(1);
      }
      _exit(0);
    }
    close(fds[1]);
    std::string text;
    char buf[4096];
    ssize_t n;
    while ((n = read(fds[0], buf, sizeof buf)) > 0) text.append(buf, size_t(n));
    close(fds[0]);
    int status = 0;
    waitpid(pid, &status, 0);
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) failed = true;
    int level;
    long long cells, traced, reused;
    double ms;
    const char* p = text.c_str();
    int used = 0;
    while (std::sscanf(p, "%d %lld %lld %lld %lf\n%n", &level, &cells, &traced, &reused, &ms, &used) == 5) {
      p += used;
      std::printf("%-5s %-8s %6d %6lld %10lld %10lld %12.1f %14s\n", c.cache, c.overlap ? "on" : "off", level, cells,
                  traced, reused, ms, paper[level < 6 ? level : 5]);
      if (out)
        std::fprintf(out, "%s,%s,%d,%lld,%lld,%lld,%.1f,%s\n", c.cache, c.overlap ? "on" : "off", level, cells, traced,
                     reused, ms, paper[level < 6 ? level : 5]);
    }
  }
  std::system(("rm -rf " + cold).c_str());
  if (out) {
    std::fclose(out);
    std::printf("wrote %s\n", csv.c_str());
  }
  return failed ? 1 : 0;
}
