// pprt-bench-trace MESH [level] [threads] [--check]: the same rays as a bake, traced four ways, to
// pick the visibility strategy: rtcIntersect1 per ray; rtcOccluded1 then rtcIntersect1 for the
// blocked ones (only they need a hit point); and the same two with 16-ray packets from one vertex.
// --check instead verifies, ray by ray, what the bake's choice between rtcOccluded16 + rtcIntersect1
// and a single rtcIntersect16 per packet relies on: a ray is blocked exactly when it has a closest
// hit, and its closest hit (triangle, u, v) has the same bits from rtcIntersect16, whatever the
// packet's other rays, and from rtcIntersect1. Exit status 1 if any ray differs.
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "core/sysinfo.h"
#include "scene/scene.h"
#include "sphere/cells.h"
#include "device/cl_device.h"
#include "visibility/visibility.h"

using namespace pprt;

namespace {

struct RayResult {
  uint32_t prim;  // RTC_INVALID_GEOMETRY_ID: no hit
  float u, v;
  bool blocked;   // rtcOccluded16's answer
};

void setRay(RTCRayHit16& p, int l, const Vec3& o, const Vec3& d) {
  p.ray.org_x[l] = float(o.x), p.ray.org_y[l] = float(o.y), p.ray.org_z[l] = float(o.z);
  p.ray.dir_x[l] = float(d.x), p.ray.dir_y[l] = float(d.y), p.ray.dir_z[l] = float(d.z);
  p.ray.tnear[l] = 0, p.ray.tfar[l] = std::numeric_limits<float>::infinity();
  p.ray.mask[l] = 0xffffffffu, p.ray.flags[l] = 0, p.ray.time[l] = 0, p.ray.id[l] = 0;
  p.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
  p.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
}

// Every ray of the level from every vertex: packets of 16 consecutive rays (and, for the packing
// test, the same rays shifted by 7 lanes), occluded and closest-hit, then closest-hit one by one.
int check(const SceneData& scene, const SceneBvh& bvh, const CellLevel& cl, int level) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  int64_t rays = 0, hits = 0, blockedVsHit = 0, packing = 0, packetVsSingle = 0;
  auto sameHit = [](const RayResult& a, const RayResult& b) {
    if (a.prim != b.prim) return false;
    return a.prim == RTC_INVALID_GEOMETRY_ID || (std::memcmp(&a.u, &b.u, 4) == 0 && std::memcmp(&a.v, &b.v, 4) == 0);
  };
  std::vector<Vec3> dirs;
  std::vector<RayResult> natural, shifted, single;
  for (size_t v = 0; v < scene.vertexCount(); ++v) {
    Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
    if (!scene.referenced[v] || dot(n, n) == 0) continue;
    const Vec3 o = bvh.origin(v);
    dirs.clear();
    for (int64_t j = 0; j < cl.count; ++j)
      if (!cellBelowHorizon(cl, j, n)) dirs.push_back(traceDirection(cl.samples[j], n));
    const size_t m = dirs.size();
    natural.assign(m, {});
    shifted.assign(m, {});
    single.assign(m, {});
    for (size_t shift : {size_t(0), size_t(7)}) {
      std::vector<RayResult>& out = shift == 0 ? natural : shifted;
      for (size_t start = 0; start < m + shift; start += 16) {
        alignas(64) int valid[16], validOcc[16];
        alignas(64) RTCRayHit16 hit;
        alignas(64) RTCRayHit16 occ;
        size_t index[16];
        for (int l = 0; l < 16; ++l) {
          const long i = long(start + size_t(l)) - long(shift);
          const bool on = i >= 0 && size_t(i) < m;
          index[l] = on ? size_t(i) : 0;
          valid[l] = validOcc[l] = on ? -1 : 0;
          setRay(hit, l, o, dirs[index[l]]);
          setRay(occ, l, o, dirs[index[l]]);
        }
        rtcIntersect16(valid, bvh.handle(), &ctx, &hit);
        rtcOccluded16(validOcc, bvh.handle(), &ctx, &occ.ray);
        for (int l = 0; l < 16; ++l)
          if (valid[l])
            out[index[l]] = {hit.hit.geomID[l] == RTC_INVALID_GEOMETRY_ID ? RTC_INVALID_GEOMETRY_ID : hit.hit.primID[l],
                             hit.hit.u[l], hit.hit.v[l], occ.ray.tfar[l] < 0};
      }
    }
    for (size_t i = 0; i < m; ++i) {
      RTCRayHit rh;
      rh.ray.org_x = float(o.x), rh.ray.org_y = float(o.y), rh.ray.org_z = float(o.z);
      rh.ray.dir_x = float(dirs[i].x), rh.ray.dir_y = float(dirs[i].y), rh.ray.dir_z = float(dirs[i].z);
      rh.ray.tnear = 0, rh.ray.tfar = std::numeric_limits<float>::infinity();
      rh.ray.mask = 0xffffffffu, rh.ray.flags = 0, rh.ray.time = 0, rh.ray.id = 0;
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
      rtcIntersect1(bvh.handle(), &ctx, &rh);
      single[i] = {rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? RTC_INVALID_GEOMETRY_ID : rh.hit.primID, rh.hit.u, rh.hit.v, false};
    }
    for (size_t i = 0; i < m; ++i) {
      ++rays;
      hits += natural[i].prim != RTC_INVALID_GEOMETRY_ID;
      blockedVsHit += natural[i].blocked != (natural[i].prim != RTC_INVALID_GEOMETRY_ID) || natural[i].blocked != shifted[i].blocked;
      packing += !sameHit(natural[i], shifted[i]);
      packetVsSingle += !sameHit(natural[i], single[i]);
    }
  }
  std::printf("level %d: %lld rays, %lld with a hit\n", level, (long long)rays, (long long)hits);
  std::printf("  blocked (rtcOccluded16) but no closest hit, or the reverse: %lld\n", (long long)blockedVsHit);
  std::printf("  rtcIntersect16 hit differs with the packet's other rays:     %lld\n", (long long)packing);
  std::printf("  rtcIntersect16 hit differs from rtcIntersect1:                %lld\n", (long long)packetVsSingle);
  return blockedVsHit + packing + packetVsSingle == 0 ? 0 : 1;
}

}  // namespace

namespace {
int run(int argc, char** argv) {
  std::vector<std::string> args;
  bool checkOnly = false;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--check")
      checkOnly = true;
    else
      args.push_back(argv[i]);
  }
  if (args.empty()) {
    std::fprintf(stderr, "usage: pprt-bench-trace MESH [level] [threads] [--check]\n");
    return 2;
  }
  int level = args.size() > 1 ? std::atoi(args[1].c_str()) : 4,
      threads = args.size() > 2 ? std::atoi(args[2].c_str()) : hardwareThreads();
  ClDevice dev({{"threads", std::to_string(threads)}}, nullptr);
  SceneData scene = loadScene(args[0]);
  SceneBvh bvh(dev.embree(), scene);
  const CellLevel& cl = cellLevel(level);
  if (checkOnly) return check(scene, bvh, cl, level);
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
}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-bench-trace: %s\n", e.what());
    return 1;
  }
}
