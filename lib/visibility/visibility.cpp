#include "visibility/visibility.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <exception>
#include <mutex>
#include <thread>

#include "core/sysinfo.h"

namespace pprt {

SceneBvh::SceneBvh(RTCDevice device, const SceneData& scene, RTCBuildQuality quality) {
  // Centre on the bounding box in double so a scene far from the origin keeps float precision.
  Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
  size_t nv = scene.vertexCount();
  for (size_t i = 0; i < nv; ++i) {
    if (!scene.referenced.empty() && !scene.referenced[i]) continue;
    for (int k = 0; k < 3; ++k) {
      double p = scene.positions[3 * i + k];
      (k == 0 ? lo.x : k == 1 ? lo.y : lo.z) = std::min(k == 0 ? lo.x : k == 1 ? lo.y : lo.z, p);
      (k == 0 ? hi.x : k == 1 ? hi.y : hi.z) = std::max(k == 0 ? hi.x : k == 1 ? hi.y : hi.z, p);
    }
  }
  if (lo.x > hi.x) lo = hi = Vec3();
  centre_ = (lo + hi) * 0.5;
  offset_ = 1e-5 * std::max(length(hi - lo), 1e-30);
  vertices_.resize(3 * nv + 1);  // Embree reads 16 bytes at a time: one spare float at the end
  for (size_t i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) vertices_[3 * i + k] = float(double(scene.positions[3 * i + k]) - centre_[k]);

  // Inset toward the 1-ring: the tangential part of (mean of incident triangle centroids - p),
  // scaled to the offset; then lifted by the offset along the normal.
  origins_.assign(3 * nv, 0.0);
  std::vector<double> ring(4 * nv, 0.0);  // centroid sum (3) and count
  for (size_t t = 0; t < scene.triangleCount(); ++t) {
    const uint32_t* f = &scene.triangles[3 * t];
    for (int k = 0; k < 3; ++k) {
      double c = (double(scene.positions[3 * f[0] + k]) + scene.positions[3 * f[1] + k] + scene.positions[3 * f[2] + k]) / 3.0;
      for (int i = 0; i < 3; ++i) ring[4 * f[i] + k] += c;
    }
    for (int i = 0; i < 3; ++i) ring[4 * f[i] + 3] += 1.0;
  }
  for (size_t v = 0; v < nv; ++v) {
    Vec3 p(scene.positions[3 * v], scene.positions[3 * v + 1], scene.positions[3 * v + 2]);
    Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
    Vec3 o = p - centre_ + n * offset_;
    if (ring[4 * v + 3] > 0) {
      Vec3 d = Vec3(ring[4 * v], ring[4 * v + 1], ring[4 * v + 2]) / ring[4 * v + 3] - p;
      d = d - n * dot(d, n);
      if (dot(d, d) > 0) o += normalize(d) * offset_;
    }
    origins_[3 * v] = o.x;
    origins_[3 * v + 1] = o.y;
    origins_[3 * v + 2] = o.z;
  }
  scene_ = rtcNewScene(device);
  if (!scene_) fail(PPRT_ERROR_EMBREE, "rtcNewScene failed");
  rtcSetSceneBuildQuality(scene_, quality);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices_.data(), 0,
                             3 * sizeof(float), nv);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, scene.triangles.data(), 0,
                             3 * sizeof(uint32_t), scene.triangleCount());
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene_, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene_);
  RTCError err = rtcGetDeviceError(device);
  if (err != RTC_ERROR_NONE) fail(PPRT_ERROR_EMBREE, "Embree scene build failed (error " + std::to_string(int(err)) + ")");
}

SceneBvh::~SceneBvh() {
  if (scene_) rtcReleaseScene(scene_);
}

size_t Visibility::bytes() const {
  return rowStart.size() * sizeof(uint64_t) + entries.size() * sizeof(OccludedEntry) +
         occludedMask.size() * sizeof(uint32_t) + straddleCells.size() * 4 + straddleStart.size() * 4 +
         A.rowVertex.size() * 4 + A.rowPtr.size() * 4 +
         A.cols.size() * 4 + A.vals.size() * 4;
}

namespace {

// What one worker produces for a contiguous block of vertices; blocks are joined in order, so the
// result does not depend on the number of threads or the schedule.
struct Block {
  std::vector<uint32_t> entryCount;  // per vertex of the block
  std::vector<OccludedEntry> entries;
  std::vector<uint32_t> straddleCount;  // per vertex of the block
  std::vector<uint32_t> straddleCells;
  SparseRows A;
  int64_t traced = 0, reused = 0, below = 0, occluded = 0, back = 0;
};

constexpr size_t kBlockVertices = 64;

// What one vertex's ray in one cell found.
struct CellResult {
  bool needed = false;
  bool hit = false;
  uint32_t prim = 0;
  float u = 0, v = 0;
};

}  // namespace

Visibility computeVisibility(const SceneData& scene, const SceneBvh& bvh, const VisibilityOptions& options) {
  Timer timer;
  const CellLevel& cl = cellLevel(options.level);
  const Visibility* prev = options.previous;
  if (prev && (prev->level != options.level - 1 || prev->rowStart.size() != scene.vertexCount() + 1))
    fail(PPRT_ERROR_INVALID_OPERATION, "visibility reuse needs the previous level of the same scene");

  const size_t nv = scene.vertexCount();
  const int64_t cells = cl.count;
  Visibility vis;
  vis.level = options.level;
  vis.cells = cells;
  vis.wordsPerRow = uint32_t((cells + 31) / 32);
  vis.occludedMask.assign(nv * vis.wordsPerRow, 0u);

  const size_t nblocks = (nv + kBlockVertices - 1) / kBlockVertices;
  std::vector<Block> blocks(nblocks);
  std::atomic<size_t> nextBlock{0};
  std::atomic<int64_t> verticesDone{0};
  std::atomic<bool> cancelled{false};
  const float* nrm = scene.normals.data();
  const uint32_t* tri = scene.triangles.data();

  auto workBody = [&]() {
    RTCIntersectContext ctx;
    std::vector<std::pair<uint32_t, float>> pairs;
    std::vector<CellResult> results;
    std::vector<uint32_t> pending;
    for (;;) {
      size_t b = nextBlock.fetch_add(1);
      if (b >= nblocks || cancelled.load(std::memory_order_relaxed)) return;
      Block& blk = blocks[b];
      size_t v0 = b * kBlockVertices, v1 = std::min(nv, v0 + kBlockVertices);
      const size_t rangeBegin = options.vertexBegin, rangeEnd = std::min(nv, options.vertexEnd);
      blk.entryCount.assign(v1 - v0, 0);
      blk.straddleCount.assign(v1 - v0, 0);
      for (size_t v = v0; v < v1; ++v) {
        Vec3 n(nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]);
        if ((!scene.referenced.empty() && !scene.referenced[v]) || dot(n, n) == 0) continue;
        if (v < rangeBegin || v >= rangeEnd) continue;
        const Vec3 origin = bvh.origin(v);
        const OccludedEntry* pe = nullptr;
        const OccludedEntry* pend = nullptr;
        if (prev) {
          pe = prev->entries.data() + prev->rowStart[v];
          pend = prev->entries.data() + prev->rowStart[v + 1];
        }
        uint32_t* mask = vis.occludedMask.data() + v * vis.wordsPerRow;
        size_t firstEntry = blk.entries.size();
        pairs.clear();
        size_t firstStraddle = blk.straddleCells.size();
        // 1. Classify every cell: below the horizon (no ray), reused from the parent level, or traced.
        results.assign(size_t(cells), CellResult{});
        pending.clear();
        for (int64_t j = 0; j < cells; ++j) {
          Horizon side = horizonClass(cl, j, n);
          if (side == Horizon::Straddles) blk.straddleCells.push_back(uint32_t(j));
          if (options.skipHorizon && side == Horizon::Below) {
            ++blk.below;
            continue;
          }
          CellResult& res = results[size_t(j)];
          res.needed = true;
          if (prev && !cl.isNewSample(j)) {
            // The same sample, moved the same way: the parent cell's ray is this cell's ray.
            uint32_t parent = uint32_t(j / 4);
            while (pe < pend && pe->cell < parent) ++pe;
            if (pe < pend && pe->cell == parent) {
              res.hit = true;
              res.prim = pe->prim;
              res.u = pe->u;
              res.v = pe->v;
            }
            ++blk.reused;
          } else {
            pending.push_back(uint32_t(j));
          }
        }
        // 2. Trace: 16-ray occlusion packets from the one origin (coherent), then a closest-hit
        // query only for the blocked rays, which are the only ones whose hit point matters.
        blk.traced += int64_t(pending.size());
        for (size_t i = 0; i < pending.size(); i += 16) {
          alignas(64) int valid[16];
          alignas(64) RTCRay16 packet;
          Vec3 dirs[16];
          for (int l = 0; l < 16; ++l) {
            const bool on = i + size_t(l) < pending.size();
            valid[l] = on ? -1 : 0;
            dirs[l] = on ? traceDirection(cl.samples[pending[i + size_t(l)]], n) : n;
            packet.org_x[l] = float(origin.x);
            packet.org_y[l] = float(origin.y);
            packet.org_z[l] = float(origin.z);
            packet.dir_x[l] = float(dirs[l].x);
            packet.dir_y[l] = float(dirs[l].y);
            packet.dir_z[l] = float(dirs[l].z);
            packet.tnear[l] = 0.0f;
            packet.tfar[l] = std::numeric_limits<float>::infinity();
            packet.mask[l] = 0xffffffffu;
            packet.flags[l] = 0;
            packet.time[l] = 0.0f;
            packet.id[l] = 0;
          }
          rtcInitIntersectContext(&ctx);
          rtcOccluded16(valid, bvh.handle(), &ctx, &packet);
          for (int l = 0; l < 16; ++l) {
            if (!valid[l] || packet.tfar[l] >= 0.0f) continue;  // tfar = -inf marks a blocked ray
            RTCRayHit rh;
            rh.ray.org_x = float(origin.x);
            rh.ray.org_y = float(origin.y);
            rh.ray.org_z = float(origin.z);
            rh.ray.dir_x = float(dirs[l].x);
            rh.ray.dir_y = float(dirs[l].y);
            rh.ray.dir_z = float(dirs[l].z);
            rh.ray.tnear = 0.0f;
            rh.ray.tfar = std::numeric_limits<float>::infinity();
            rh.ray.mask = 0xffffffffu;
            rh.ray.flags = 0;
            rh.ray.time = 0.0f;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcInitIntersectContext(&ctx);
            rtcIntersect1(bvh.handle(), &ctx, &rh);
            if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;  // grazing disagreement: treat as open
            CellResult& res = results[pending[i + size_t(l)]];
            res.hit = true;
            res.u = rh.hit.u;
            res.v = rh.hit.v;
            // One-sided surfaces, judged by the shading normal at the hit (DESIGN §1).
            const uint32_t* t = tri + 3 * size_t(rh.hit.primID);
            double w0 = 1.0 - res.u - res.v;
            Vec3 sn = Vec3(nrm[3 * t[0]], nrm[3 * t[0] + 1], nrm[3 * t[0] + 2]) * w0 +
                      Vec3(nrm[3 * t[1]], nrm[3 * t[1] + 1], nrm[3 * t[1] + 2]) * res.u +
                      Vec3(nrm[3 * t[2]], nrm[3 * t[2] + 1], nrm[3 * t[2] + 2]) * res.v;
            res.prim = dot(sn, dirs[l]) < 0 ? rh.hit.primID : kBackFace;
          }
        }
        // 3. Emit I (sorted by cell), the mask and the row of A.
        for (int64_t j = 0; j < cells; ++j) {
          const CellResult& res = results[size_t(j)];
          if (!res.hit) continue;
          OccludedEntry e{uint32_t(j), res.prim, res.u, res.v};
          mask[j >> 5] |= 1u << (j & 31);
          ++blk.occluded;
          blk.entries.push_back(e);
          if (e.prim == kBackFace) {
            ++blk.back;
            continue;
          }
          float w = float(clippedCosine(cl, j, n) / kPi);
          const uint32_t* t = tri + 3 * size_t(e.prim);
          pairs.emplace_back(t[0], w * (1.0f - e.u - e.v));
          pairs.emplace_back(t[1], w * e.u);
          pairs.emplace_back(t[2], w * e.v);
        }
        blk.entryCount[v - v0] = uint32_t(blk.entries.size() - firstEntry);
        blk.straddleCount[v - v0] = uint32_t(blk.straddleCells.size() - firstStraddle);
        if (!pairs.empty()) {
          // Merge duplicates: many rays of a vertex hit the same triangles.
          blk.A.nnzBeforeMerge += int64_t(pairs.size());
          std::sort(pairs.begin(), pairs.end(),
                    [](const std::pair<uint32_t, float>& a, const std::pair<uint32_t, float>& b) { return a.first < b.first; });
          blk.A.rowVertex.push_back(uint32_t(v));
          for (size_t i = 0; i < pairs.size();) {
            uint32_t col = pairs[i].first;
            double sum = 0;
            for (; i < pairs.size() && pairs[i].first == col; ++i) sum += pairs[i].second;
            blk.A.cols.push_back(col);
            blk.A.vals.push_back(float(sum));
          }
          blk.A.rowPtr.push_back(uint32_t(blk.A.cols.size()));
        }
      }
      verticesDone.fetch_add(int64_t(v1 - v0));
    }
  };

  // Any exception in a worker (out of memory) stops the others and is rethrown after every thread
  // has been joined: a joinable thread left behind would abort the process.
  std::mutex errorLock;
  std::exception_ptr error;
  auto keep = [&](std::exception_ptr e) {
    std::lock_guard<std::mutex> g(errorLock);
    if (!error) error = e;
    cancelled = true;
  };
  auto work = [&]() {
    try {
      workBody();
    } catch (...) {
      keep(std::current_exception());
    }
  };
  int nthreads = std::max(1, options.threads);
  std::vector<std::thread> pool;
  for (int t = 1; t < nthreads; ++t) pool.emplace_back(work);
  if (options.progress) {
    // The calling thread reports progress while the pool traces.
    std::atomic<bool> finished{false};
    std::thread last([&] {
      work();
      finished = true;
    });
    while (!finished.load()) {
      bool keepGoing = false;
      try {
        keepGoing = options.progress(verticesDone.load(), int64_t(nv));
      } catch (...) {
        keep(std::current_exception());
      }
      if (!keepGoing) {
        cancelled = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    last.join();
  } else {
    work();
  }
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  if (cancelled) fail(PPRT_ERROR_CANCELLED, "bake cancelled during ray tracing");
  if (options.progress) options.progress(int64_t(nv), int64_t(nv));
  vis.traceMs = timer.ms();

  // Join the blocks in vertex order.
  Timer mergeTimer;
  size_t totalEntries = 0, totalRows = 0, totalNnz = 0;
  for (auto& b : blocks) {
    totalEntries += b.entries.size();
    totalRows += b.A.rows();
    totalNnz += b.A.nnz();
  }
  if (totalNnz >= 0xffffffffull) fail(PPRT_ERROR_OUT_OF_MEMORY, "IR operator exceeds 2^32 non-zeros; use a lower level");
  vis.rowStart.assign(nv + 1, 0);
  vis.straddleStart.assign(nv + 1, 0);
  size_t totalStraddle = 0;
  for (auto& b : blocks) totalStraddle += b.straddleCells.size();
  vis.straddleCells.reserve(totalStraddle);
  vis.entries.reserve(totalEntries);
  vis.A.rowVertex.reserve(totalRows);
  vis.A.rowPtr.reserve(totalRows + 1);
  vis.A.cols.reserve(totalNnz);
  vis.A.vals.reserve(totalNnz);
  size_t v = 0;
  for (auto& b : blocks) {
    for (size_t i = 0; i < b.entryCount.size(); ++i, ++v) {
      vis.rowStart[v + 1] = vis.rowStart[v] + b.entryCount[i];
      vis.straddleStart[v + 1] = vis.straddleStart[v] + b.straddleCount[i];
    }
    vis.straddleCells.insert(vis.straddleCells.end(), b.straddleCells.begin(), b.straddleCells.end());
    vis.entries.insert(vis.entries.end(), b.entries.begin(), b.entries.end());
    uint32_t base = uint32_t(vis.A.cols.size());
    vis.A.rowVertex.insert(vis.A.rowVertex.end(), b.A.rowVertex.begin(), b.A.rowVertex.end());
    for (size_t r = 1; r < b.A.rowPtr.size(); ++r) vis.A.rowPtr.push_back(base + b.A.rowPtr[r]);
    vis.A.cols.insert(vis.A.cols.end(), b.A.cols.begin(), b.A.cols.end());
    vis.A.vals.insert(vis.A.vals.end(), b.A.vals.begin(), b.A.vals.end());
    vis.A.nnzBeforeMerge += b.A.nnzBeforeMerge;
    vis.raysTraced += b.traced;
    vis.raysReused += b.reused;
    vis.cellsBelowHorizon += b.below;
    vis.occludedRays += b.occluded;
    vis.backFaceHits += b.back;
    b = Block();
  }
  for (size_t i = 0; i < nv; ++i)
    if (vis.rowStart[i + 1] > vis.rowStart[i]) ++vis.rowsWithOcclusion;
  vis.mergeMs = mergeTimer.ms();
  return vis;
}

Visibility mergeVisibility(std::vector<Visibility>& parts) {
  if (parts.empty()) fail(PPRT_ERROR_INVALID_ARGUMENT, "mergeVisibility: no parts");
  const size_t nv = parts[0].rowStart.size() - 1;
  Visibility out;
  out.level = parts[0].level;
  out.cells = parts[0].cells;
  out.wordsPerRow = parts[0].wordsPerRow;
  out.occludedMask.assign(nv * out.wordsPerRow, 0u);
  out.rowStart.assign(nv + 1, 0);
  out.straddleStart.assign(nv + 1, 0);
  // Owner of each vertex: the part whose row is non-empty (or whose straddle/mask says so).
  std::vector<int> owner(nv, -1);
  for (size_t p = 0; p < parts.size(); ++p) {
    const Visibility& v = parts[p];
    if (v.level != out.level || v.rowStart.size() != nv + 1)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "mergeVisibility: parts of different levels or scenes");
    for (size_t i = 0; i < nv; ++i)
      if (v.rowStart[i + 1] > v.rowStart[i] || v.straddleStart[i + 1] > v.straddleStart[i]) owner[i] = int(p);
  }
  std::vector<size_t> aCursor(parts.size(), 0);
  for (size_t i = 0; i < nv; ++i) {
    out.rowStart[i + 1] = out.rowStart[i];
    out.straddleStart[i + 1] = out.straddleStart[i];
    if (owner[i] < 0) continue;
    const Visibility& v = parts[size_t(owner[i])];
    out.entries.insert(out.entries.end(), v.entries.begin() + long(v.rowStart[i]), v.entries.begin() + long(v.rowStart[i + 1]));
    out.rowStart[i + 1] = out.entries.size();
    out.straddleCells.insert(out.straddleCells.end(), v.straddleCells.begin() + v.straddleStart[i],
                             v.straddleCells.begin() + v.straddleStart[i + 1]);
    out.straddleStart[i + 1] = uint32_t(out.straddleCells.size());
    std::copy(v.occludedMask.begin() + long(i * out.wordsPerRow), v.occludedMask.begin() + long((i + 1) * out.wordsPerRow),
              out.occludedMask.begin() + long(i * out.wordsPerRow));
  }
  // A rows are sorted by vertex in every part: merge them in vertex order.
  for (;;) {
    int best = -1;
    for (size_t p = 0; p < parts.size(); ++p)
      if (aCursor[p] < parts[p].A.rows() &&
          (best < 0 || parts[p].A.rowVertex[aCursor[p]] < parts[size_t(best)].A.rowVertex[aCursor[size_t(best)]]))
        best = int(p);
    if (best < 0) break;
    const SparseRows& a = parts[size_t(best)].A;
    size_t r = aCursor[size_t(best)]++;
    out.A.rowVertex.push_back(a.rowVertex[r]);
    out.A.cols.insert(out.A.cols.end(), a.cols.begin() + a.rowPtr[r], a.cols.begin() + a.rowPtr[r + 1]);
    out.A.vals.insert(out.A.vals.end(), a.vals.begin() + a.rowPtr[r], a.vals.begin() + a.rowPtr[r + 1]);
    out.A.rowPtr.push_back(uint32_t(out.A.cols.size()));
  }
  for (auto& p : parts) {
    out.A.nnzBeforeMerge += p.A.nnzBeforeMerge;
    out.raysTraced += p.raysTraced;
    out.raysReused += p.raysReused;
    out.cellsBelowHorizon += p.cellsBelowHorizon;
    out.occludedRays += p.occludedRays;
    out.backFaceHits += p.backFaceHits;
    out.traceMs = std::max(out.traceMs, p.traceMs);
  }
  for (size_t i = 0; i < nv; ++i)
    if (out.rowStart[i + 1] > out.rowStart[i]) ++out.rowsWithOcclusion;
  return out;
}

} // namespace pprt
