// computeVisibility (visibility.h): one level's rays, traced by a pool of threads a block of 64
// vertices at a time. Each block goes through three steps (TraceThread::traceBlock): its vertices'
// cells are classified (below the horizon, reused from the parent level, or to be traced), its rays
// are traced in 16-ray packets and the hits' sides judged, and its rows of I, the mask and A are
// emitted. The blocks are joined in order (join.h), so the result does not depend on the number of
// threads or the schedule.
#include "visibility/visibility.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <thread>
#include <utility>

#include "core/sysinfo.h"
#include "visibility/detail/cell_classes.h"

namespace pprt {

const char* backFaceRuleName(BackFaceRule rule) { return rule == BackFaceRule::Winding ? "winding" : "shading"; }

bool parseBackFaceRule(const std::string& name, BackFaceRule* rule) {
  if (name == "shading") *rule = BackFaceRule::Shading;
  else if (name == "winding") *rule = BackFaceRule::Winding;
  else return false;
  return true;
}

namespace {

using detail::FaceGrid;
using detail::classifyCells;
using TriangleRecord = SceneBvh::TriangleRecord;

constexpr size_t kBlockVertices = 64;
const double kSinHorizonLift = std::sin(kHorizonLift);  // traceDirection moves samples below this

// std::allocator, but resize() leaves new elements of trivial types uninitialised: the pending-ray
// list is grown by a vertex's bound, written through a pointer and cut back (push_back's
// bookkeeping was the trace's hottest code of its own; this list is the busiest).
template <typename T>
struct UninitAllocator : std::allocator<T> {
  template <typename U>
  struct rebind {
    using other = UninitAllocator<U>;
  };
  UninitAllocator() = default;
  template <typename U>
  UninitAllocator(const UninitAllocator<U>&) noexcept {}
  template <typename U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

// An occluded cell of one vertex, and where the cell lies relative to its horizon.
struct CellHit {
  uint32_t cell, prim;
  float u, v;
  Horizon side;
};

// What every trace thread of one level shares: the inputs, what they derive once for the level, the
// blocks the threads fill and the counters that hand the blocks out.
struct TraceJob {
  const SceneData& scene;
  const SceneBvh& bvh;
  const VisibilityOptions& options;
  const CellLevel& cl;
  const Visibility* prev;  // options.previous
  size_t nv;
  int64_t cells;
  Visibility& vis;  // its occludedMask is written row by row by the threads
  std::vector<VisibilityBlock>& blocks;
  const std::vector<TriangleRecord>& triRecords;
  // Per parent cell, its child that keeps the parent's sample (with a previous level).
  const std::vector<uint32_t>& reusedChild;
  int hitPacketMin;  // closestHitParentMin or closestHitPacketMin
  bool nearField;
  // The vertex at position i of the blocks: the scene's spatial order, or null for index order.
  const uint32_t* blockOrder;
  std::atomic<size_t> nextBlock{0};
  std::atomic<int64_t> verticesDone{0};
  std::atomic<bool> cancelled{false};
  size_t vertexAt(size_t i) const { return blockOrder ? size_t(blockOrder[i]) : i; }
};

// One trace thread: its scratch, reused from block to block, and the steps of a block.
struct TraceThread {
  // Per block: the rays to trace and the hits, each in (vertex, cell) order; vertex = index in the block.
  struct PendingRay {  // 8 bytes: a block's rays are written once and read once
    uint32_t cell;
    uint8_t vertex;  // < kBlockVertices
    uint8_t side;    // a Horizon
    uint8_t parentBlocked;  // the parent cell's ray (previous level) was blocked: this one likely is
  };
  static_assert(sizeof(PendingRay) == 8, "PendingRay is 8 bytes");
  static_assert(kBlockVertices <= 256, "PendingRay::vertex is one byte");
  struct BlockHit {
    uint32_t vertex;
    CellHit hit;
  };
  struct TracedHit {
    BlockHit hit;
    double dx, dy, dz;  // the ray direction, for the back-face test
    uint32_t tri[3];    // the hit triangle's vertices, copied by the back-face pass
  };

  TraceJob& job;
  const SceneData& scene;
  const SceneBvh& bvh;
  const VisibilityOptions& options;
  const CellLevel& cl;
  const Visibility* prev;
  const size_t nv;
  const int64_t cells;
  const float* nrm;
  const size_t rangeBegin, rangeEnd;  // the vertices traced (options.vertexBegin, vertexEnd)

  RTCIntersectContext ctx;
  std::vector<std::pair<uint32_t, float>> pairs;
  const FaceGrid grid;
  std::vector<uint8_t> cls, parentBlocked;
  std::vector<uint32_t> straddleScratch;
  std::vector<PendingRay, UninitAllocator<PendingRay>> pending;
  std::vector<BlockHit> reusedHits;
  std::vector<TracedHit> tracedHits;
  // One packet for all of this thread's queries: the fields Embree only reads and that never
  // change are set once (Embree writes tfar and, for a closest-hit query, the hit).
  alignas(64) int valid[16];
  alignas(64) RTCRayHit16 hitPacket;
  RTCRay16& packet = hitPacket.ray;
  struct {
    double x, y, z;
  } dirs[16];  // each packet's ray directions in double, for the back-face test of its hits
  float blockOriginsF[kBlockVertices][3];
  Vec3 blockNormals[kBlockVertices], blockOrigins[kBlockVertices];
  float blockNearRadius[kBlockVertices], blockNearSine[kBlockVertices];
  // A row of A merges its (column, weight) pairs per column, each column's weights summed in the
  // order the pairs were made: a dense per-thread accumulator (no sort) for all but huge meshes,
  // where a stable sort of the pairs gives the same sums.
  const bool dense;
  // The row's columns are marked in a bitmap, and the bitmap's non-zero words in a second one, and
  // read back in order through both: the same sorted columns as sorting them, in less time (and
  // less than scanning every word between the lowest and the highest marked one).
  std::vector<double> rowAcc;
  std::vector<uint64_t> rowSeen;
  std::vector<uint64_t> rowSeenWords;
  size_t seenLo = SIZE_MAX, seenHi = 0;  // the lowest and highest non-zero word of rowSeenWords

  explicit TraceThread(TraceJob& j)
      : job(j), scene(j.scene), bvh(j.bvh), options(j.options), cl(j.cl), prev(j.prev), nv(j.nv), cells(j.cells),
        nrm(j.scene.normals.data()), rangeBegin(j.options.vertexBegin), rangeEnd(std::min(j.nv, j.options.vertexEnd)),
        grid(j.options.level), cls(static_cast<size_t>(j.cells)), parentBlocked(static_cast<size_t>(j.cells / 4) + 1, 0),
        straddleScratch(static_cast<size_t>(j.cells)), dense(j.nv <= j.options.denseMergeMaxVertices),
        rowAcc(dense ? nv : 0, 0.0), rowSeen(dense ? (nv + 63) / 64 : 0, 0),
        rowSeenWords(dense ? (rowSeen.size() + 63) / 64 : 0, 0) {
    for (int l = 0; l < 16; ++l) {
      packet.mask[l] = 0xffffffffu;
      packet.flags[l] = 0;
      packet.time[l] = 0.0f;
      packet.id[l] = 0;
    }
    for (size_t k = 0; k < kBlockVertices; ++k) {
      blockNearRadius[k] = 0.0f;
      blockNearSine[k] = 2.0f;
    }
  }

  Vec3 normalOf(size_t v) const { return Vec3(nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]); }

  // Takes blocks until none is left or the trace is cancelled.
  void run() {
    for (;;) {
      size_t b = job.nextBlock.fetch_add(1);
      if (b >= job.blocks.size() || job.cancelled.load(std::memory_order_relaxed)) return;
      traceBlock(job.blocks[b], b * kBlockVertices, std::min(nv, b * kBlockVertices + kBlockVertices));
    }
  }

  // Block positions [v0, v1): the vertices job.vertexAt(v0) .. job.vertexAt(v1 - 1).
  void traceBlock(VisibilityBlock& blk, size_t v0, size_t v1) {
    blk.entryCount.assign(v1 - v0, 0);
    blk.straddleCount.assign(v1 - v0, 0);
    pending.clear();
    reusedHits.clear();
    tracedHits.clear();
    for (size_t i = v0; i < v1; ++i) {
      const size_t v = job.vertexAt(i);
      blockNormals[i - v0] = normalOf(v);
      blockOrigins[i - v0] = bvh.origin(v);
    }
    if (job.nearField)
      for (size_t i = v0; i < v1; ++i) {
        const size_t v = job.vertexAt(i);
        blockNearRadius[i - v0] = bvh.nearRadius(v);
        blockNearSine[i - v0] = bvh.nearSine(v);
      }
    // 1. Per vertex, classify the cells: below the horizon (no ray), reused from the parent
    // level, or to be traced.
    for (size_t i = v0; i < v1; ++i) planVertex(blk, job.vertexAt(i), uint32_t(i - v0));
    // 2. Trace the rays, then judge the side of every hit.
    traceRays(blk, v1 - v0);
    judgeSides();
    // 3. Per vertex: emit I (sorted by cell: the reused and traced hits are each in (vertex, cell)
    // order), the mask and the row of A.
    size_t ri = 0, ti = 0;
    for (size_t i = v0; i < v1; ++i) emitRow(blk, job.vertexAt(i), uint32_t(i - v0), ri, ti);
    job.verticesDone.fetch_add(int64_t(v1 - v0));
    if (options.raysTraced) options.raysTraced->fetch_add(blk.raysTraced);
  }

  // Step 1 for vertex v (index `local` in the block): its rays to trace appended to pending, its
  // reused blocked rays to reusedHits, its straddling cells to the block.
  void planVertex(VisibilityBlock& blk, size_t v, uint32_t local) {
    const Vec3 n = normalOf(v);
    if ((!scene.referenced.empty() && !scene.referenced[v]) || dot(n, n) == 0) return;
    if (v < rangeBegin || v >= rangeEnd) return;
    classifyCells(cl, grid, n, cls.data());
    // Every cell in order, branch-free: each is written to the pending list and the straddle
    // list, and kept (the write pointer advanced) only when it belongs there.
    const size_t pendingBefore = pending.size();
    pending.resize(pendingBefore + size_t(cells));
    PendingRay* out = pending.data() + pendingBefore;
    uint32_t straddles = 0;
    int64_t below = 0;
    if (!prev)
      out = planCells(out, local, straddles, below);
    else
      out = planCellsReusing(blk, out, v, local, straddles, below);
    pending.resize(size_t(out - pending.data()));
    if (options.skipHorizon) blk.cellsBelowHorizon += below;
    blk.straddleCells.insert(blk.straddleCells.end(), straddleScratch.data(), straddleScratch.data() + straddles);
    blk.straddleCount[local] = straddles;
  }

  // Step 1 without a previous level: every cell above the horizon (or every cell, without
  // skipHorizon) is traced.
  PendingRay* planCells(PendingRay* out, uint32_t local, uint32_t& straddles, int64_t& below) {
    const uint8_t traceBelow = options.skipHorizon ? 0 : 1;
    const uint8_t* cls = this->cls.data();  // local pointers: the byte stores through out may alias members
    uint32_t* straddleScratch = this->straddleScratch.data();
    for (uint32_t j0 = 0; j0 < uint32_t(cells); j0 += 4) {  // cells: a multiple of 6 * 4^level
      const uint32_t j1 = std::min(j0 + 4, uint32_t(cells));
      uint32_t quad = 0;
      std::memcpy(&quad, cls + j0, j1 - j0);
      if (quad == 0 && !traceBelow) {
        below += j1 - j0;
        continue;
      }
      for (uint32_t j = j0; j < j1; ++j) {
        const uint8_t c = cls[j];
        *out = {j, uint8_t(local), c, 0};
        out += (c != 0) | traceBelow;
        straddleScratch[straddles] = j;
        straddles += c == 1;
        below += c == 0;
      }
    }
    return out;
  }

  // Step 1 with a previous level: the one child per parent cell that keeps the parent's sample
  // takes the parent's ray (and its hit, if it was blocked); the other cells are traced.
  PendingRay* planCellsReusing(VisibilityBlock& blk, PendingRay* out, size_t v, uint32_t local, uint32_t& straddles,
                               int64_t& below) {
    const uint8_t traceBelow = options.skipHorizon ? 0 : 1;
    const uint8_t* cls = this->cls.data();  // as in planCells
    uint32_t* straddleScratch = this->straddleScratch.data();
    uint8_t* parentBlocked = this->parentBlocked.data();
    const uint32_t* reusedChild = job.reusedChild.data();
    const OccludedEntry* pe = prev->entries.data() + prev->rowStart[v];
    const OccludedEntry* pend = prev->entries.data() + prev->rowStart[v + 1];
    // Per parent cell (previous level): whether its ray was blocked, from the vertex's entries.
    for (const OccludedEntry* e = pe; e < pend; ++e) parentBlocked[e->cell] = 1;
    for (uint32_t parent = 0; parent < uint32_t(cells / 4); ++parent) {
      // A parent wholly below the horizon (about half of them) adds nothing but its count.
      uint32_t quad;
      std::memcpy(&quad, cls + 4 * size_t(parent), 4);
      if (quad == 0 && !traceBelow) {
        below += 4;
        continue;
      }
      const uint8_t blocked = parentBlocked[parent];
      const uint32_t reused = reusedChild[parent];
      for (uint32_t j = 4 * parent; j < 4 * parent + 4; ++j) {
        const uint8_t c = cls[j];
        *out = {j, uint8_t(local), c, blocked};
        out += ((c != 0) | traceBelow) & (j != reused);
        straddleScratch[straddles] = j;
        straddles += c == 1;
        below += c == 0;
      }
      // The same sample, moved the same way: the parent cell's ray is this cell's ray.
      const uint8_t c = cls[reused];
      if (c != 0 || traceBelow) {
        ++blk.raysReused;
        if (blocked) {
          while (pe->cell < parent) ++pe;
          reusedHits.push_back({local, {reused, pe->prim, pe->u, pe->v, Horizon(c)}});
        }
      }
    }
    for (const OccludedEntry* e = prev->entries.data() + prev->rowStart[v]; e < pend; ++e) parentBlocked[e->cell] = 0;
    return out;
  }

  // Step 2: the block's rays in 16-ray occlusion packets (mostly one origin, neighbouring
  // directions; at coarse levels a packet spans several vertices, so it is still full), then a
  // closest-hit query only for the blocked rays, the only ones whose hit point matters. A packet
  // whose parent rays were mostly blocked (a progressive level) is likely mostly blocked too: it
  // gets one 16-ray closest-hit query instead. Embree gives each ray the same answer either way
  // (checked bit for bit on the bunny and the dragon: a ray is blocked exactly when it has a
  // closest hit, whatever the packet and whether single or packet query), so the result does not
  // depend on the prediction.
  void traceRays(VisibilityBlock& blk, size_t blockSize) {
    blk.raysTraced += int64_t(pending.size());
    int lastBlocked = 0;  // blocked rays of the previous packet, if it started at the same vertex
    uint32_t lastVertex = ~0u;
    for (size_t k = 0; k < blockSize; ++k)
      for (int c = 0; c < 3; ++c) blockOriginsF[k][c] = float(blockOrigins[k][c]);
    for (size_t i = 0; i < pending.size(); i += 16) {
      int predictedBlocked = options.level == 0 && !prev ? 16 : prev || pending[i].vertex != lastVertex ? 0 : lastBlocked;
      lastVertex = pending[i].vertex;
      const int lanes = int(std::min<size_t>(16, pending.size() - i));
      predictedBlocked += loadPacket(blk, i, lanes);
      rtcInitIntersectContext(&ctx);
      lastBlocked = predictedBlocked >= job.hitPacketMin ? closestHitPacket(blk, i) : occlusionPacket(i);
    }
  }

  // The packet of pending rays i .. i + lanes - 1 (idle lanes past them); returns how many of them
  // had a blocked parent ray.
  int loadPacket(VisibilityBlock& blk, size_t i, int lanes) {
    int parentsBlocked = 0;
    for (int l = 0; l < lanes; ++l) {
      const PendingRay& pr = pending[i + size_t(l)];
      const Vec3& n = blockNormals[pr.vertex];
      // Most samples are well above the horizon and traced as they are.
      const Vec3& sample = cl.samples[pr.cell];
      const double h = dot(sample, n);
      const bool lifted = h < kSinHorizonLift;
      const Vec3 d = lifted ? traceDirection(sample, n) : sample;
      // In the free near field: start past it (SceneBvh::prepareNearFields). Not for a level-0
      // sample, so a progressive bake, which traces those at level 0 without near fields,
      // traces every direction exactly as a one-shot bake does.
      const double elevation = lifted ? dot(d, n) : h;
      float tnear = 0.0f;
      if (elevation > double(blockNearSine[pr.vertex]) && cl.sampleRank[pr.cell] != 0) {
        tnear = blockNearRadius[pr.vertex];
        ++blk.nearFieldRays;
      }
      dirs[l] = {d.x, d.y, d.z};
      valid[l] = -1;
      const float* origin = blockOriginsF[pr.vertex];
      packet.org_x[l] = origin[0];
      packet.org_y[l] = origin[1];
      packet.org_z[l] = origin[2];
      packet.dir_x[l] = float(d.x);
      packet.dir_y[l] = float(d.y);
      packet.dir_z[l] = float(d.z);
      packet.tnear[l] = tnear;
      packet.tfar[l] = std::numeric_limits<float>::infinity();
      parentsBlocked += pr.parentBlocked;
    }
    for (int l = lanes; l < 16; ++l) {  // a partial last packet: idle lanes, any finite ray
      valid[l] = 0;
      packet.org_x[l] = packet.org_y[l] = packet.org_z[l] = 0.0f;
      packet.dir_x[l] = packet.dir_y[l] = 0.0f;
      packet.dir_z[l] = 1.0f;
      packet.tnear[l] = 0.0f;
      packet.tfar[l] = std::numeric_limits<float>::infinity();
    }
    return parentsBlocked;
  }

  // The packet (pending rays from i) as one closest-hit query; returns its blocked rays.
  int closestHitPacket(VisibilityBlock& blk, size_t i) {
    int blockedRays = 0;
    for (int l = 0; l < 16; ++l) {
      hitPacket.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
      hitPacket.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect16(valid, bvh.handle(), &ctx, &hitPacket);
    blk.hitPacketRays += std::count(valid, valid + 16, -1);
    for (int l = 0; l < 16; ++l) {
      if (!valid[l] || hitPacket.hit.geomID[l] == RTC_INVALID_GEOMETRY_ID) continue;
      ++blockedRays;
      const PendingRay& pr = pending[i + size_t(l)];
      tracedHits.push_back({{pr.vertex, {pr.cell, hitPacket.hit.primID[l], hitPacket.hit.u[l], hitPacket.hit.v[l], Horizon(pr.side)}},
                            dirs[l].x,
                            dirs[l].y,
                            dirs[l].z,
                            {0, 0, 0}});
    }
    return blockedRays;
  }

  // The packet (pending rays from i) as an occlusion query, then a closest-hit query per blocked
  // ray; returns its blocked rays.
  int occlusionPacket(size_t i) {
    int blockedRays = 0;
    rtcOccluded16(valid, bvh.handle(), &ctx, &packet);
    for (int l = 0; l < 16; ++l) {
      if (!valid[l] || packet.tfar[l] >= 0.0f) continue;  // tfar = -inf marks a blocked ray
      ++blockedRays;
      RTCRayHit rh;
      rh.ray.org_x = packet.org_x[l];
      rh.ray.org_y = packet.org_y[l];
      rh.ray.org_z = packet.org_z[l];
      rh.ray.dir_x = packet.dir_x[l];
      rh.ray.dir_y = packet.dir_y[l];
      rh.ray.dir_z = packet.dir_z[l];
      rh.ray.tnear = packet.tnear[l];
      rh.ray.tfar = std::numeric_limits<float>::infinity();
      rh.ray.mask = 0xffffffffu;
      rh.ray.flags = 0;
      rh.ray.time = 0.0f;
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
      rtcInitIntersectContext(&ctx);
      rtcIntersect1(bvh.handle(), &ctx, &rh);
      if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;  // grazing disagreement: treat as open
      const PendingRay& pr = pending[i + size_t(l)];
      tracedHits.push_back({{pr.vertex, {pr.cell, rh.hit.primID, rh.hit.u, rh.hit.v, Horizon(pr.side)}},
                            dirs[l].x,
                            dirs[l].y,
                            dirs[l].z,
                            {0, 0, 0}});
    }
    return blockedRays;
  }

  // Step 2b: one-sided surfaces (docs/design.md, "Back faces"): a back-face hit gets prim = kBackFace.
  // A pass of its own, so the hit triangles' records are fetched many at a time rather than one
  // after each Embree call.
  void judgeSides() {
    if (options.backFaces == BackFaceRule::Winding)
      judgeSidesByWinding();
    else
      judgeSidesByShading();
  }

  // The energy-conserving rule: the side by the hit triangle's winding, its geometric normal
  // (p1 - p0) x (p2 - p0) in double from the stored positions (not Embree's Ng, whose sign
  // convention is Embree's); a hit from the side it points to is a front hit.
  void judgeSidesByWinding() {
    const float* P = scene.positions.data();
    for (size_t k = 0; k < tracedHits.size(); ++k) {
      TracedHit& th = tracedHits[k];
      CellHit& h = th.hit.hit;
      const TriangleRecord& rec = job.triRecords[h.prim];
      for (int c = 0; c < 3; ++c) th.tri[c] = rec.vertex[c];
      double p[3][3];
      for (int i = 0; i < 3; ++i)
        for (int c = 0; c < 3; ++c) p[i][c] = double(P[3 * size_t(rec.vertex[i]) + size_t(c)]);
      const double e1[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
      const double e2[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
      const double ng[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
      if (!(ng[0] * th.dx + ng[1] * th.dy + ng[2] * th.dz < 0)) h.prim = kBackFace;
    }
  }

  // The default rule: the side by the shading normal at the hit, the barycentric blend of the hit
  // triangle's vertex normals.
  void judgeSidesByShading() {
    const std::vector<TriangleRecord>& triRecords = job.triRecords;
    for (size_t k = 0; k < tracedHits.size(); ++k) {
      if (k + 8 < tracedHits.size()) __builtin_prefetch(&triRecords[tracedHits[k + 8].hit.hit.prim]);
      TracedHit& th = tracedHits[k];
      CellHit& h = th.hit.hit;
      const TriangleRecord& rec = triRecords[h.prim];
      const float* tn = rec.normal;
      for (int c = 0; c < 3; ++c) th.tri[c] = rec.vertex[c];
      const double w0 = 1.0 - h.u - h.v, w1 = double(h.u), w2 = double(h.v);
      double sn[3];
      for (int c = 0; c < 3; ++c) sn[c] = double(tn[c]) * w0 + double(tn[3 + c]) * w1 + double(tn[6 + c]) * w2;
      if (!(sn[0] * th.dx + sn[1] * th.dy + sn[2] * th.dz < 0)) h.prim = kBackFace;
    }
  }

  // Step 3 for vertex v (index `local` in the block): its entries of I and bits of the mask, from
  // the reused and traced hits at ri and ti (both advanced past the vertex's), and its row of A.
  void emitRow(VisibilityBlock& blk, size_t v, uint32_t local, size_t& ri, size_t& ti) {
    const Vec3 n = normalOf(v);
    uint32_t* mask = job.vis.occludedMask.data() + v * job.vis.wordsPerRow;
    uint32_t entries = 0;
    pairs.clear();
    int64_t rowPairs = 0;
    auto addPair = [&](uint32_t col, float value) {
      ++rowPairs;
      if (!dense) {
        pairs.emplace_back(col, value);
        return;
      }
      const size_t word = col >> 6, top = word >> 6;
      rowSeen[word] |= uint64_t(1) << (col & 63);
      rowSeenWords[top] |= uint64_t(1) << (word & 63);
      seenLo = std::min(seenLo, top);
      seenHi = std::max(seenHi, top);
      rowAcc[col] += value;
    };
    for (;;) {
      const bool haveReused = ri < reusedHits.size() && reusedHits[ri].vertex == local;
      const bool haveTraced = ti < tracedHits.size() && tracedHits[ti].hit.vertex == local;
      if (!haveReused && !haveTraced) break;
      const bool takeReused =
          haveReused && (!haveTraced || reusedHits[ri].hit.cell < tracedHits[ti].hit.hit.cell);
      const uint32_t* t = takeReused ? nullptr : tracedHits[ti].tri;
      const CellHit& h = takeReused ? reusedHits[ri++].hit : tracedHits[ti++].hit.hit;
      const uint32_t j = h.cell;
      mask[j >> 5] |= 1u << (j & 31);
      ++blk.occludedRays;
      ++entries;
      if (options.keepEntries) blk.entries.push_back(OccludedEntry{j, h.prim, h.u, h.v});
      if (h.prim == kBackFace) {
        ++blk.backFaceHits;
        continue;
      }
      // F = N . W_j for a cell wholly above the horizon; the clipped polygon otherwise.
      const double* W = &cl.vectorIrradiance[3 * size_t(j)];
      const double F = h.side == Horizon::Above ? n.x * W[0] + n.y * W[1] + n.z * W[2] : clippedCosine(cl, j, n);
      const float w = float(F / kPi);
      if (!t) t = job.triRecords[h.prim].vertex;
      addPair(t[0], w * (1.0f - h.u - h.v));
      addPair(t[1], w * h.u);
      addPair(t[2], w * h.v);
    }
    blk.entryCount[local] = entries;
    if (rowPairs > 0) {
      // Merge duplicates: many rays of a vertex hit the same triangles.
      blk.A.nnzBeforeMerge += rowPairs;
      blk.A.rowVertex.push_back(uint32_t(v));
      if (dense)
        mergeDenseRow(blk.A);
      else
        mergeSortedRow(blk.A);
      blk.A.rowPtr.push_back(uint32_t(blk.A.cols.size()));
    }
  }

  // The row's columns in order from the bitmaps, their sums from rowAcc; all three left zeroed.
  void mergeDenseRow(SparseRows& A) {
    for (size_t top = seenLo; top <= seenHi; ++top) {
      for (uint64_t words = rowSeenWords[top]; words != 0; words &= words - 1) {
        const size_t word = top * 64 + size_t(__builtin_ctzll(words));
        for (uint64_t bits = rowSeen[word]; bits != 0; bits &= bits - 1) {
          const uint32_t col = uint32_t(word * 64 + size_t(__builtin_ctzll(bits)));
          A.cols.push_back(col);
          A.vals.push_back(float(rowAcc[col]));
          rowAcc[col] = 0.0;
        }
        rowSeen[word] = 0;
      }
      rowSeenWords[top] = 0;
    }
    seenLo = SIZE_MAX;
    seenHi = 0;
  }

  // The row's pairs, stably sorted by column and summed per column in the order they were made.
  void mergeSortedRow(SparseRows& A) {
    std::stable_sort(pairs.begin(), pairs.end(), [](const std::pair<uint32_t, float>& a,
                                                    const std::pair<uint32_t, float>& b) { return a.first < b.first; });
    for (size_t i = 0; i < pairs.size();) {
      const uint32_t col = pairs[i].first;
      double sum = 0;
      for (; i < pairs.size() && pairs[i].first == col; ++i) sum += pairs[i].second;
      A.cols.push_back(col);
      A.vals.push_back(float(sum));
    }
  }
};

// Per parent cell, its child that keeps the parent's sample (the one ray a level reuses per
// parent; cellLevel builds the samples nested, so each parent has exactly one).
std::vector<uint32_t> reusedChildren(const CellLevel& cl) {
  const int64_t cells = cl.count;
  std::vector<uint32_t> reusedChild(size_t(cells / 4), UINT32_MAX);
  for (int64_t j = 0; j < cells; ++j)
    if (!cl.isNewSample(j)) {
      if (reusedChild[size_t(j / 4)] != UINT32_MAX) fail(PPRT_ERROR_INVALID_OPERATION, "cell level: two reused samples in one parent");
      reusedChild[size_t(j / 4)] = uint32_t(j);
    }
  for (uint32_t c : reusedChild)
    if (c == UINT32_MAX) fail(PPRT_ERROR_INVALID_OPERATION, "cell level: a parent without a reused sample");
  return reusedChild;
}

// Runs job's trace threads (options.threads, the calling one among them) and, with a progress
// callback, reports from the calling thread. Any exception in a worker (out of memory) stops the
// others and is rethrown after every thread has been joined: a joinable thread left behind would
// abort the process.
void runTraceThreads(TraceJob& job) {
  const VisibilityOptions& options = job.options;
  const size_t nv = job.nv;
  std::mutex errorLock;
  std::exception_ptr error;
  auto keep = [&](std::exception_ptr e) {
    std::lock_guard<std::mutex> g(errorLock);
    if (!error) error = e;
    job.cancelled = true;
  };
  auto work = [&]() {
    try {
      TraceThread(job).run();
    } catch (...) {
      keep(std::current_exception());
    }
  };
  int nthreads = std::max(1, options.threads);
  std::vector<std::thread> pool;
  for (int t = 1; t < nthreads; ++t) pool.emplace_back(work);
  if (options.progress) {
    // The calling thread reports progress while the pool traces, every 20 ms, and is woken as soon
    // as the last worker finishes (a plain sleep would add up to 20 ms to every level).
    std::mutex doneLock;
    std::condition_variable doneSignal;
    bool finished = false;
    std::thread last([&] {
      work();
      std::lock_guard<std::mutex> g(doneLock);
      finished = true;
      doneSignal.notify_one();
    });
    for (;;) {
      {
        std::unique_lock<std::mutex> g(doneLock);
        if (finished) break;
      }
      bool keepGoing = false;
      try {
        keepGoing = options.progress(job.verticesDone.load(), int64_t(nv));
      } catch (...) {
        keep(std::current_exception());
      }
      if (!keepGoing) {
        job.cancelled = true;
        break;
      }
      std::unique_lock<std::mutex> g(doneLock);
      doneSignal.wait_for(g, std::chrono::milliseconds(20), [&] { return finished; });
    }
    last.join();
  } else {
    work();
  }
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  if (job.cancelled) fail(PPRT_ERROR_CANCELLED, "bake cancelled during ray tracing");
  if (options.progress) options.progress(int64_t(nv), int64_t(nv));
}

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
  std::vector<VisibilityBlock> blocks(nblocks);
  const std::vector<TriangleRecord>& triRecords = bvh.triangleRecords(scene);
  std::vector<uint32_t> reusedChild;
  if (prev) reusedChild = reusedChildren(cl);
  const int hitPacketMin = prev ? options.closestHitParentMin : options.closestHitPacketMin;
  // Near fields are found for every vertex at once: not for a cluster task's part of the mesh.
  const bool wholeMesh = options.vertexBegin == 0 && options.vertexEnd >= nv;
  const bool nearField = options.nearField && options.level > 0 && wholeMesh;
  if (nearField) bvh.prepareNearFields(scene, std::max(1, options.threads));
  // spatialBlocks: the blocks take the vertices in the scene's spatial order, and the join puts the
  // rows back in vertex order (see VisibilityOptions).
  const uint32_t* blockOrder =
      options.spatialBlocks && wholeMesh && scene.spatialOrder.size() == nv ? scene.spatialOrder.data() : nullptr;

  TraceJob job{scene, bvh, options, cl, prev, nv, cells, vis, blocks, triRecords, reusedChild, hitPacketMin,
               nearField, blockOrder, {0}, {0}, {false}};
  runTraceThreads(job);
  vis.traceMs = timer.ms();

  // Join the blocks in vertex order.
  Timer mergeTimer;
  joinBlocks(vis, nv, blocks.size(), [&blocks](size_t i) -> VisibilityBlock& { return blocks[i]; }, options.releaseMemory,
             blockOrder);
  blocks.clear();
  blocks.shrink_to_fit();
  vis.mergeMs = mergeTimer.ms();
  return vis;
}

} // namespace pprt
