// pprt-bench-trace MESH [--level 4] [--threads 2]: the same rays as a bake, traced four ways, to pick
// the visibility strategy: rtcIntersect1 per ray; rtcOccluded1 then rtcIntersect1 for the blocked
// ones (only they need a hit point); and the same two with 16-ray packets from one vertex.
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <limits>
#include <thread>
#include <vector>

#include "core/sysinfo.h"
#include "scene/scene.h"
#include "sphere/cells.h"
#include "transport/cl_device.h"
#include "visibility/visibility.h"

using namespace pprt;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: pprt-bench-trace MESH [level] [threads]\n");
    return 2;
  }
  int level = argc > 2 ? std::atoi(argv[2]) : 4, threads = argc > 3 ? std::atoi(argv[3]) : hardwareThreads();
  ClDevice dev({{"threads", std::to_string(threads)}}, nullptr);
  SceneData scene = loadScene(argv[1]);
  SceneBvh bvh(dev.embree(), scene);
  const CellLevel& cl = cellLevel(level);
  size_t nv = scene.vertexCount();
  const char* names[4] = {"intersect1", "occluded1+intersect1", "intersect16", "occluded16+intersect1"};
  for (int mode = 0; mode < 4; ++mode) {
    std::atomic<size_t> next{0};
    std::atomic<int64_t> rays{0}, hits{0};
    Timer t;
    std::vector<std::thread> pool;
    for (int k = 0; k < threads; ++k)
      pool.emplace_back([&] {
        RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        int64_t localRays = 0, localHits = 0;
        std::vector<Vec3> dirs;
        for (;;) {
          size_t v0 = next.fetch_add(32);
          if (v0 >= nv) break;
          for (size_t v = v0; v < std::min(nv, v0 + 32); ++v) {
            Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
            if (!scene.referenced[v] || dot(n, n) == 0) continue;
            Vec3 o = bvh.origin(v);
            dirs.clear();
            for (int64_t j = 0; j < cl.count; ++j)
              if (!cellBelowHorizon(cl, j, n)) dirs.push_back(traceDirection(cl.samples[j], n));
            localRays += int64_t(dirs.size());
            auto single = [&](const Vec3& d, bool occludedFirst) {
              RTCRayHit rh;
              rh.ray.org_x = float(o.x), rh.ray.org_y = float(o.y), rh.ray.org_z = float(o.z);
              rh.ray.dir_x = float(d.x), rh.ray.dir_y = float(d.y), rh.ray.dir_z = float(d.z);
              rh.ray.tnear = 0, rh.ray.tfar = std::numeric_limits<float>::infinity();
              rh.ray.mask = 0xffffffffu, rh.ray.flags = 0, rh.ray.time = 0;
              rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
              if (occludedFirst) {
                rtcOccluded1(bvh.handle(), &ctx, &rh.ray);
                if (rh.ray.tfar >= 0) return;
                rh.ray.tfar = std::numeric_limits<float>::infinity();
              }
              rtcIntersect1(bvh.handle(), &ctx, &rh);
              localHits += rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
            };
            if (mode < 2) {
              for (const Vec3& d : dirs) single(d, mode == 1);
              continue;
            }
            for (size_t i = 0; i < dirs.size(); i += 16) {
              alignas(64) int valid[16];
              alignas(64) RTCRayHit16 p;
              for (int l = 0; l < 16; ++l) {
                size_t k2 = std::min(i + l, dirs.size() - 1);
                valid[l] = i + l < dirs.size() ? -1 : 0;
                p.ray.org_x[l] = float(o.x), p.ray.org_y[l] = float(o.y), p.ray.org_z[l] = float(o.z);
                p.ray.dir_x[l] = float(dirs[k2].x), p.ray.dir_y[l] = float(dirs[k2].y), p.ray.dir_z[l] = float(dirs[k2].z);
                p.ray.tnear[l] = 0, p.ray.tfar[l] = std::numeric_limits<float>::infinity();
                p.ray.mask[l] = 0xffffffffu, p.ray.flags[l] = 0, p.ray.time[l] = 0;
                p.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
              }
              if (mode == 2) {
                rtcIntersect16(valid, bvh.handle(), &ctx, &p);
                for (int l = 0; l < 16; ++l) localHits += valid[l] && p.hit.geomID[l] != RTC_INVALID_GEOMETRY_ID;
              } else {
                rtcOccluded16(valid, bvh.handle(), &ctx, &p.ray);
                for (int l = 0; l < 16; ++l)
                  if (valid[l] && p.ray.tfar[l] < 0) single(dirs[i + l], false);
              }
            }
          }
        }
        rays += localRays;
        hits += localHits;
      });
    for (auto& th : pool) th.join();
    double ms = t.ms();
    std::printf("%-24s %10lld rays %9lld hits %8.1f ms %6.2f Mrays/s\n", names[mode], (long long)rays.load(),
                (long long)hits.load(), ms, double(rays) / ms / 1e3);
  }
  return 0;
}
