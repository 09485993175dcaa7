// The bake's peak memory, estimated before anything is allocated (docs/design.md, "Memory").
#include <algorithm>
#include <cmath>

#include "core/sysinfo.h"
#include "sphere/cells.h"
#include "transport/bake.h"

namespace pprt {

int64_t estimateBakeBytes(const SceneData& scene, const BakeOptions& o, double occludedFraction) {
  // runBake's peak, term by term from what it allocates (checked against the measured peak RSS in
  // tests/test_memory.cpp). Per level r: T = transport (channels x V x cells floats, one cl_mem);
  // I = 16 B per occluded ray (OccludedEntry); M = the occlusion mask (V x ceil(cells/32) words);
  // S = horizon-straddling cell lists; A = the merged IR operator (cols + vals, 8 B per non-zero,
  // plus rows); C = the IR chunk buffers (3 x channels x V x 64 floats) and energy buffers.
  // Tracing holds the per-block results, then the merged copy (the join hands blocks back as it
  // copies them: ~1.15 x (I + A + S) at its peak); DS holds T + M + S + A, then M and S are
  // released and IR holds T + C + A (the last level's I is released before T is allocated; earlier
  // levels keep theirs for the next level's reuse, and drop A after IR). A progressive bake also
  // holds the previous level's transport while it traces, and with overlap traces level r+1 while
  // level r is shaded.
  if (o.level < 0 || o.level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel));
  const double nv = double(scene.vertexCount());
  const double channels = (o.skipGrey && scene.greyAlbedo()) ? 1 : 3;
  const double f = std::min(1.0, std::max(0.0, occludedFraction));
  // Rays (cells above the horizon, or all) and straddling cells per vertex, on a sample of the vertices.
  const size_t total = scene.vertexCount();
  double referenced = 0;
  for (size_t v = 0; v < total; ++v)
    if (scene.referenced.empty() || scene.referenced[v]) referenced += 1;
  struct Level {
    double T, I, M, S, A, C, rows, tables;
  };
  auto level = [&](int r) {
    const CellLevel& cl = cellLevel(r);
    const int64_t cells = cl.count;
    // About 64k cell classifications per level: a progressive bake estimates every level before its
    // first is traced, so the estimate must stay small against level 0's time.
    const size_t samples = size_t(std::max<int64_t>(32, std::min<int64_t>(256, (int64_t(1) << 16) / cells)));
    const size_t stride = std::max<size_t>(1, total / samples);
    double sampled = 0, rays = 0, straddle = 0;
    for (size_t v = 0; v < total && scene.normals.size() >= 3 * total; v += stride) {
      if (!scene.referenced.empty() && !scene.referenced[v]) continue;
      Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
      if (dot(n, n) == 0) continue;
      sampled += 1;
      for (int64_t j = 0; j < cells; ++j) {
        Horizon h = horizonClass(cl, j, n);
        if (h == Horizon::Straddles) straddle += 1;
        if (h != Horizon::Below || !o.skipHorizon) rays += 1;
      }
    }
    const double raysPerVertex = sampled > 0 ? rays / sampled : 0.5 * double(cells);
    const double straddlePerVertex = sampled > 0 ? straddle / sampled : 0;
    Level L;
    L.T = channels * nv * double(cells) * 4;
    const double occludedPerVertex = raysPerVertex * f;
    L.I = 16 * referenced * occludedPerVertex;
    L.M = nv * double((cells + 31) / 32) * 4 + 8 * (nv + 1);  // mask + I's row starts
    L.S = 4 * referenced * straddlePerVertex + 4 * (nv + 1);
    // A row: 3 (vertex, weight) pairs per front-facing occluded ray (about 3/4 of them), merged by
    // column; distinct columns saturate at the vertices a point sees, taken as 2% of the mesh.
    const double pairs = 3 * 0.75 * occludedPerVertex;
    const double seen = std::max(64.0, 0.02 * nv);
    const double perRow = pairs > 0 ? seen * (1 - std::exp(-pairs / seen)) : 0;
    L.rows = pairs > 0 ? referenced : 0;
    L.A = L.rows * (8 * perRow + 8);
    L.C = 3 * channels * nv * kIrWidth * 4 + 4 * channels * (L.rows + 2 * nv);
    if (o.compressKeep > 0 && r >= 3) {
      // Compact (shadeCompact): the kept values twice while they are assembled, masks (kept,
      // boundary, final), a scale and 63 details per row, a float per row and chunk, the chunk
      // buffer; the mask and straddle lists stay until the level is shaded.
      const double rows = channels * nv, keep = std::min<double>(o.compressKeep, double(cells));
      L.T = 2 * 2 * keep * rows + 3 * rows * double(cells) / 8 + rows * (4 + 63 * 4 + double(cells) / 16) +
            channels * nv * kIrWidth * 4;
      L.C += L.M + L.S;
    }
    L.tables = 408 * double(cells);  // the cached cellLevel tables (with the edge table)
    return L;
  };
  // Embree BVH (high quality: ~160 B per triangle with build scratch), the centred vertices, the
  // ray origins and near fields (48 B per vertex together); per ray thread, one vertex's cell
  // results, pairs and pending list.
  const double cellsR = double(cellCount(o.level));
  const int threads = std::max(1, o.threads > 0 ? o.threads : hardwareThreads());
  const double fixed = 160 * double(scene.triangleCount()) + 48 * nv + threads * cellsR * (16 + 4 + 24 * f) + (2 << 20);

  auto tracing = [](const Level& L) { return L.M + 1.15 * (L.I + L.A + L.S); };
  auto heldVisibility = [](const Level& L) { return L.I; };  // after its level: I only (M, S, A released)
  // DS holds the mask and the straddle list, and the horizon kernel's vertex per straddle entry
  // (as big as the list); IR then holds its chunk buffers.
  auto shadingLast = [](const Level& L) { return L.T + L.A + std::max(L.M + 2 * L.S, L.C); };
  double peak = 0, tables = 0;
  if (!o.progressive || o.level == 0) {
    Level L = level(o.level);
    tables = L.tables;
    peak = std::max(tracing(L), shadingLast(L));
  } else {
    Level prev{};
    for (int r = 0; r <= o.level; ++r) {
      Level L = level(r);
      tables += L.tables;
      // Tracing level r: level r-1's I (its rays are reused), its transport and, with overlap,
      // its IR chunk buffers (level r-1 is shaded meanwhile).
      double t = tracing(L) + heldVisibility(prev) + prev.T;
      if (o.overlap != 0 && r > 0) t += prev.C;
      peak = std::max(peak, t);
      if (r == o.level) {
        // The last level: its own I and the previous transport released before it is shaded.
        peak = std::max(peak, shadingLast(L));
      } else {
        peak = std::max(peak, shadingLast(L) + L.I);
      }
      prev = L;
    }
  }
  return int64_t(std::min(peak + fixed + tables, 9e18));
}

}  // namespace pprt
