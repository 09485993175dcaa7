// pprt-bench MESH [--levels 0-4] [--bounces 2] [--albedo 0.8] [--csv out.csv]
// Per level: rays traced, trace/DS/IR times, IR non-zeros, total, peak memory; and, in the same run,
// the machine's ceilings: raw Embree throughput for the same rays (rtcIntersect1 and rtcOccluded1
// over the same origins and directions, no bookkeeping) and a STREAM-triad memory bandwidth, with
// the fraction of each that the DS/IR stages reach.
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "core/sysinfo.h"
#include "scene/scene.h"
#include "sphere/cells.h"
#include "transport/bake.h"
#include "visibility/visibility.h"

using namespace pprt;

namespace {

// STREAM triad a = b + s*c over arrays far larger than the caches, best of 5, with `threads` threads.
double streamTriadGBs(int threads) {
  const size_t n = size_t(1) << 25;  // 3 x 128 MiB
  std::vector<float> a(n), b(n, 1.0f), c(n, 2.0f);
  double best = 0;
  for (int rep = 0; rep < 5; ++rep) {
    Timer t;
    std::vector<std::thread> pool;
    for (int k = 0; k < threads; ++k)
      pool.emplace_back([&, k] {
        size_t lo = n * k / threads, hi = n * (k + 1) / threads;
        for (size_t i = lo; i < hi; ++i) a[i] = b[i] + 3.0f * c[i];
      });
    for (auto& th : pool) th.join();
    double s = t.ms() / 1e3;
    best = std::max(best, 3.0 * n * sizeof(float) / s / 1e9);
  }
  return best + a[n / 2] * 0.0;
}

// Raw Embree: the same rays the bake traces (every referenced vertex, every cell above the
// horizon, the same origins and directions), intersect and occluded, `threads` threads.
void rawEmbree(const SceneData& scene, const SceneBvh& bvh, int level, int threads, double* intersectMrays,
               double* occludedMrays, int64_t* rays) {
  const CellLevel& cl = cellLevel(level);
  size_t nv = scene.vertexCount();
  for (int mode = 0; mode < 2; ++mode) {
    std::atomic<size_t> next{0};
    std::atomic<int64_t> count{0};
    Timer t;
    std::vector<std::thread> pool;
    for (int k = 0; k < threads; ++k)
      pool.emplace_back([&] {
        RTCIntersectContext ctx;
        int64_t local = 0;
        for (;;) {
          size_t v0 = next.fetch_add(64);
          if (v0 >= nv) break;
          for (size_t v = v0; v < std::min(nv, v0 + 64); ++v) {
            Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
            if (!scene.referenced[v] || dot(n, n) == 0) continue;
            Vec3 o = bvh.origin(v);
            for (int64_t j = 0; j < cl.count; ++j) {
              if (cellBelowHorizon(cl, j, n)) continue;
              Vec3 d = traceDirection(cl.samples[j], n);
              RTCRayHit rh;
              rh.ray.org_x = float(o.x), rh.ray.org_y = float(o.y), rh.ray.org_z = float(o.z);
              rh.ray.dir_x = float(d.x), rh.ray.dir_y = float(d.y), rh.ray.dir_z = float(d.z);
              rh.ray.tnear = 0, rh.ray.tfar = std::numeric_limits<float>::infinity();
              rh.ray.mask = 0xffffffffu, rh.ray.flags = 0, rh.ray.time = 0;
              rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
              rtcInitIntersectContext(&ctx);
              if (mode == 0) rtcIntersect1(bvh.handle(), &ctx, &rh);
              else rtcOccluded1(bvh.handle(), &ctx, &rh.ray);
              ++local;
            }
          }
        }
        count += local;
      });
    for (auto& th : pool) th.join();
    double s = t.ms() / 1e3;
    *rays = count;
    (mode == 0 ? *intersectMrays : *occludedMrays) = double(count) / s / 1e6;
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string mesh, csv = "bench_core.csv";
  int lo = 0, hi = 4, bounces = 2, threads = hardwareThreads();
  float albedo = 0.8f;
  bool rgb = false;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (a == "--levels") {
      std::string r = next();
      size_t dash = r.find('-');
      lo = std::stoi(r.substr(0, dash));
      hi = dash == std::string::npos ? lo : std::stoi(r.substr(dash + 1));
    } else if (a == "--bounces") bounces = std::stoi(next());
    else if (a == "--albedo") albedo = std::stof(next());
    else if (a == "--rgb") rgb = true;
    else if (a == "--csv") csv = next();
    else if (a == "--threads") threads = std::stoi(next());
    else if (a[0] != '-') mesh = a;
    else {
      std::fprintf(stderr, "usage: pprt-bench MESH [--levels 0-4] [--bounces 2] [--albedo 0.8] [--rgb] [--threads N] [--csv FILE]\n");
      return 2;
    }
  }
  if (mesh.empty()) {
    std::fprintf(stderr, "usage: pprt-bench MESH [--levels 0-4] [--bounces 2] [--albedo 0.8] [--rgb] [--csv FILE]\n");
    return 2;
  }
  try {
    auto dev = std::make_shared<ClDevice>(std::map<std::string, std::string>{{"threads", std::to_string(threads)}}, nullptr);
    Timer load;
    auto scene = std::make_shared<SceneData>(loadScene(mesh));
    for (size_t v = 0; v < scene->vertexCount(); ++v) {
      scene->albedo[3 * v] = albedo;
      scene->albedo[3 * v + 1] = rgb ? albedo * 0.75f : albedo;
      scene->albedo[3 * v + 2] = rgb ? albedo * 0.5f : albedo;
    }
    double loadMs = load.ms();
    std::printf("pprt-bench: %s, %zu vertices (%lld unreferenced), %zu triangles, loaded in %.0f ms; %d threads, %s albedo\n",
                mesh.c_str(), scene->vertexCount(), (long long)scene->unreferencedVertices, scene->triangleCount(), loadMs,
                threads, rgb ? "RGB" : "grey");
    // STREAM runs in a child first, so its 384 MiB of arrays never count in this process's peak.
    double gbs = 0;
    {
      int fds[2];
      if (pipe(fds) == 0) {
        pid_t pid = fork();
        if (pid == 0) {
          double g = streamTriadGBs(threads);
          (void)!write(fds[1], &g, sizeof g);
          _exit(0);
        }
        close(fds[1]);
        (void)!read(fds[0], &gbs, sizeof gbs);
        close(fds[0]);
        waitpid(pid, nullptr, 0);
      }
    }
    std::printf("STREAM triad: %.1f GB/s\n", gbs);
    SceneBvh bvh(dev->embree(), *scene);
    dev->waitForProgram();
    FILE* out = std::fopen(csv.c_str(), "w");
    if (out)
      std::fprintf(out, "level,cells,channels,rays_traced,occluded_fraction,trace_ms,embree_intersect_mrays,embree_occluded_mrays,"
                        "trace_vs_raw_intersect,ds_ms,ir_ms,ir_nnz,ir_bounces,ir_gbs,ir_fraction_of_stream,bake_ms,"
                        "save_ms,bake_and_save_ms,file_mib,transport_mib,peak_rss_mib,stream_gbs\n");
    std::printf("%5s %6s %10s %6s %9s %9s %9s %6s %8s %8s %9s %6s %8s %9s %8s %9s %9s %9s\n", "level", "cells", "rays",
                "occl%", "trace ms", "raw Mr/s", "occ Mr/s", "x raw", "DS ms", "IR ms", "IR nnz", "IR GB/s", "%STREAM",
                "bake ms", "save ms", "+save ms", "T MiB", "peak MiB");
    for (int level = lo; level <= hi; ++level) {
      double ri = 0, ro = 0;
      int64_t rays = 0;
      rawEmbree(*scene, bvh, level, threads, &ri, &ro, &rays);
      BakeOptions o;
      o.level = level;
      o.bounces = bounces;
      o.threads = threads;
      BakeResult r = runBake(dev, scene, o, {});
      const LevelReport& l = r.levels.back();
      double rawMs = double(rays) / (ri * 1e3);
      // IR streams nnz * 64 floats of T_{b-1} per chunk per bounce (cache-resident chunks: an upper
      // bound on DRAM traffic, a fair figure for achieved bandwidth).
      double irBytes = double(l.nnz) * double(l.cells) * 4.0 * l.channels * std::max(l.bouncesRun, 1);
      double irGbs = l.irMs > 0 ? irBytes / (l.irMs / 1e3) / 1e9 : 0;
      double occl = double(l.occludedRays) / std::max<double>(1, double(l.raysTraced + l.raysReused));
      // The "loaded mesh to written transport": the bake, then the .pprt save.
      const std::string file = "/tmp/pprt-bench-" + std::to_string(getpid()) + ".pprt";
      Timer saveTimer;
      saveTransport(*r.transport, file);
      const double saveMs = saveTimer.ms();
      struct stat st {};
      const double fileMiB = ::stat(file.c_str(), &st) == 0 ? double(st.st_size) / 1048576.0 : 0.0;
      std::remove(file.c_str());
      double peak = double(peakRssBytes()) / 1048576.0;
      std::printf("%5d %6lld %10lld %6.2f %9.1f %9.1f %9.1f %6.2f %8.1f %8.1f %9lld %6.1f %8.1f %9.1f %8.1f %9.1f %9.1f %9.1f\n",
                  level, (long long)l.cells, (long long)l.raysTraced, 100 * occl, l.traceMs, ri, ro, l.traceMs / rawMs,
                  l.dsMs, l.irMs, (long long)l.nnz, irGbs, 100 * irGbs / gbs, l.publishedMs, saveMs, l.publishedMs + saveMs,
                  l.transportBytes / 1048576.0, peak);
      if (out)
        std::fprintf(out, "%d,%lld,%d,%lld,%.5f,%.2f,%.2f,%.2f,%.3f,%.2f,%.2f,%lld,%d,%.2f,%.4f,%.2f,%.2f,%.2f,%.2f,%.2f,%.1f,%.2f\n",
                     level, (long long)l.cells, l.channels, (long long)l.raysTraced, occl, l.traceMs, ri, ro,
                     l.traceMs / rawMs, l.dsMs, l.irMs, (long long)l.nnz, l.bouncesRun, irGbs, irGbs / gbs, l.publishedMs,
                     saveMs, l.publishedMs + saveMs, fileMiB, l.transportBytes / 1048576.0, peak, gbs);
    }
    if (out) {
      std::fclose(out);
      std::printf("wrote %s\n", csv.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
