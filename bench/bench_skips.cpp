// pprt-bench-skips [--data DIR] [--level 4] [--csv skips.csv]
// Every skip the engine makes, switched off one at a time on a scene where it matters, with the time,
// the peak memory of the bake (RSS growth measured in a child process) and the error the skip adds
// (max relative difference of the relit result under a real probe, relative to the mean radiance).
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core/sysinfo.h"
#include "envmap/envmap.h"
#include "scene/scene.h"
#include "transport/bake.h"

using namespace pprt;

namespace {

struct Run {
  double ms = 0;
  double peakMiB = 0;
  std::vector<float> rgb;
};

// Bake in a forked child so each configuration's peak RSS is its own; the relit result comes back
// through a pipe.
Run bakeInChild(const SceneData& scene, const BakeOptions& o, const EnvironmentMap& env) {
  int fds[2];
  if (pipe(fds) != 0) throw std::runtime_error("pipe");
  pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    auto dev = std::make_shared<ClDevice>(std::map<std::string, std::string>{}, nullptr);
    dev->waitForProgram();
    auto s = std::make_shared<SceneData>(scene);
    int64_t before = currentRssBytes();
    Timer t;
    BakeResult r = runBake(dev, s, o, {});
    double ms = t.ms();
    double peak = double(peakRssBytes() - before) / 1048576.0;
    std::vector<float> rgb = relightHost(*r.transport, projectEnvironment(env, o.level));
    uint64_t n = rgb.size();
    (void)!write(fds[1], &ms, sizeof ms);
    (void)!write(fds[1], &peak, sizeof peak);
    (void)!write(fds[1], &n, sizeof n);
    size_t off = 0;
    while (off < n * sizeof(float)) {
      ssize_t w = write(fds[1], reinterpret_cast<char*>(rgb.data()) + off, n * sizeof(float) - off);
      if (w <= 0) break;
      off += size_t(w);
    }
    _exit(0);
  }
  close(fds[1]);
  Run run;
  uint64_t n = 0;
  auto readAll = [&](void* dst, size_t bytes) {
    size_t off = 0;
    while (off < bytes) {
      ssize_t r = read(fds[0], static_cast<char*>(dst) + off, bytes - off);
      if (r <= 0) throw std::runtime_error("child bake failed");
      off += size_t(r);
    }
  };
  readAll(&run.ms, sizeof run.ms);
  readAll(&run.peakMiB, sizeof run.peakMiB);
  readAll(&n, sizeof n);
  run.rgb.resize(n);
  readAll(run.rgb.data(), n * sizeof(float));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return run;
}

double maxRelDiff(const std::vector<float>& a, const std::vector<float>& b) {
  double mean = 0, worst = 0;
  for (float x : b) mean += x;
  mean /= std::max<size_t>(1, b.size());
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::fabs(double(a[i]) - b[i]));
  return mean > 0 ? worst / mean : 0;
}

SceneData icosphere(int subdivisions) {
  // A convex mesh: nothing is occluded, so IR has nothing to do.
  std::vector<float> p;
  std::vector<uint32_t> t;
  const int n = 1 << subdivisions;
  for (int face = 0; face < 6; ++face) {  // a cube-sphere: each cube face an n x n grid
    uint32_t base = uint32_t(p.size() / 3);
    for (int i = 0; i <= n; ++i)
      for (int k = 0; k <= n; ++k) {
        double a = -1 + 2.0 * k / n, b = -1 + 2.0 * i / n, d[3];
        int ax = face / 2;
        double sgn = face % 2 ? -1 : 1;
        d[ax] = sgn;
        d[(ax + 1) % 3] = a * sgn;
        d[(ax + 2) % 3] = b;
        double l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (double c : d) p.push_back(float(c / l));
      }
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < n; ++k) {
        uint32_t a = base + uint32_t(i * (n + 1) + k), b = a + 1, c = a + uint32_t(n + 1), d = c + 1;
        t.insert(t.end(), {a, b, d, a, d, c});
      }
  }
  return sceneFromArrays(p.data(), p.size() / 3, t.data(), t.size() / 3, nullptr, "<cube-sphere>");
}

}  // namespace

int main(int argc, char** argv) {
  std::string data = std::getenv("PPRT_DATA_DIR") ? std::getenv("PPRT_DATA_DIR") : "../shared/data";
  std::string csv = "bench_skips.csv";
  int level = 4;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--data" && i + 1 < argc) data = argv[++i];
    else if (a == "--level" && i + 1 < argc) level = std::stoi(argv[++i]);
    else if (a == "--csv" && i + 1 < argc) csv = argv[++i];
    else {
      std::fprintf(stderr, "usage: pprt-bench-skips [--data DIR] [--level 4] [--csv FILE]\n");
      return 2;
    }
  }
  try {
    EnvironmentMap env = loadEnvironment(data + "/envmaps/rnl_cross.hdr");
    SceneData bunny = loadScene(data + "/meshes/bun_zipper.ply");
    SceneData bunnyRgb = bunny;
    for (size_t v = 0; v < bunnyRgb.vertexCount(); ++v) bunnyRgb.albedo[3 * v + 2] = 0.5f;
    SceneData convex = icosphere(5);
    struct Case {
      const char* skip;
      const char* scene;
      const SceneData* data;
      void (*off)(BakeOptions&);
      bool progressive;
    };
    const Case cases[] = {
        {"no rays below the horizon", "bunny grey", &bunny, [](BakeOptions& o) { o.skipHorizon = false; }, false},
        {"one channel for grey albedo", "bunny grey", &bunny, [](BakeOptions& o) { o.skipGrey = false; }, false},
        {"no IR when nothing is occluded", "convex cube-sphere", &convex, [](BakeOptions& o) { o.skipUnoccluded = false; }, false},
        {"adaptive bounce stop (cap 8)", "bunny RGB", &bunnyRgb, [](BakeOptions& o) { o.adaptive = false; }, false},
        {"ray reuse across levels", "bunny grey, progressive", &bunny, [](BakeOptions& o) { o.reuseRays = false; }, true},
    };
    FILE* out = std::fopen(csv.c_str(), "w");
    if (out) std::fprintf(out, "skip,scene,level,on_ms,off_ms,speedup,on_peak_mib,off_peak_mib,error_added\n");
    std::printf("level %d, relit under rnl_cross.hdr; error = max |on - off| / mean radiance\n", level);
    std::printf("%-34s %-24s %10s %10s %8s %10s %10s %10s\n", "skip", "scene", "on ms", "off ms", "speedup", "on MiB",
                "off MiB", "error");
    for (const Case& c : cases) {
      BakeOptions on;
      on.level = level;
      on.bounces = 8;
      on.progressive = c.progressive;
      BakeOptions off = on;
      c.off(off);
      Run a = bakeInChild(*c.data, on, env), b = bakeInChild(*c.data, off, env);
      double err = maxRelDiff(a.rgb, b.rgb);
      std::printf("%-34s %-24s %10.0f %10.0f %8.2f %10.1f %10.1f %10.2e\n", c.skip, c.scene, a.ms, b.ms, b.ms / a.ms,
                  a.peakMiB, b.peakMiB, err);
      if (out)
        std::fprintf(out, "%s,%s,%d,%.1f,%.1f,%.3f,%.1f,%.1f,%.3e\n", c.skip, c.scene, level, a.ms, b.ms, b.ms / a.ms,
                     a.peakMiB, b.peakMiB, err);
      std::fflush(stdout);
    }
    if (out) {
      std::fclose(out);
      std::printf("wrote %s\n", csv.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-bench-skips: %s\n", e.what());
    return 1;
  }
  return 0;
}
