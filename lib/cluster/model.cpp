#include "cluster/model.h"

#include <algorithm>
#include <cmath>

namespace pprt::cluster {

void Fit::add(double x1, double x2, double y) {
  s11_ += x1 * x1, s12_ += x1 * x2, s22_ += x2 * x2, s1y_ += x1 * y, s2y_ += x2 * y, syy_ += y * y;
  ++n_;
}

void Fit::solve(double* a, double* b) const {
  *a = 0, *b = 0;
  if (n_ == 0) return;
  const double det = s11_ * s22_ - s12_ * s12_;
  if (n_ >= 2 && det > 1e-12 * s11_ * s22_) {
    double ja = (s1y_ * s22_ - s2y_ * s12_) / det, jb = (s2y_ * s11_ - s1y_ * s12_) / det;
    if (ja >= 0 && jb >= 0) {
      *a = ja, *b = jb;
      return;
    }
  }
  // One term: the residual of y ~ b x2 is syy - s2y^2 / s22 (and likewise for x1).
  double rb = s22_ > 0 ? syy_ - s2y_ * s2y_ / s22_ : 1e300, ra = s11_ > 0 ? syy_ - s1y_ * s1y_ / s11_ : 1e300;
  if (rb <= ra && s22_ > 0)
    *b = std::max(0.0, s2y_ / s22_);
  else if (s11_ > 0)
    *a = std::max(0.0, s1y_ / s11_);
}

nlohmann::json Costs::json() const {
  return {{"ray_ms", rayMs},
          {"cell_ms", cellMs},
          {"ds_ms_per_vertex_cell", dsMs},
          {"ds_fixed_ms", dsFixedMs},
          {"nz_ms", nzMs},
          {"chunk_bounce_ms", chunkBounceMs},
          {"nz_ms_worker", nzMsWorker},
          {"chunk_bounce_ms_worker", chunkBounceMsWorker},
          {"task_ms", taskMs},
          {"bcast_mb_per_s", bcastBytesPerMs / 1e3},
          {"p2p_mb_per_s", p2pBytesPerMs / 1e3},
          {"compress_mb_per_s", compressBytesPerMs / 1e3},
          {"decompress_mb_per_s", decompressBytesPerMs / 1e3},
          {"ratio_A", ratioA},
          {"ratio_T0", ratioT0},
          {"ratio_Tb", ratioTb},
          {"publish_mb_per_s", publishBytesPerMs / 1e3},
          {"publish_fixed_ms", publishFixedMs},
          {"compress", compress},
          {"compress_auto", compressAuto}};
}

nlohmann::json Prediction::json() const {
  return {{"trace_ms", traceMs}, {"wait_ms", waitMs}, {"ds_ms", dsMs}, {"ir_ms", irMs}, {"comm_ms", commMs},
          {"publish_ms", publishMs}, {"total_ms", totalMs}, {"after_trace_ms", restMs()}};
}

namespace {
double safeDiv(double a, double b) { return b > 0 ? a / b : 0.0; }
}  // namespace

double broadcastMs(double bytes, double ratio, const Costs& c, const Setup& s) {
  if (bytes <= 0) return 0;
  if (c.compressAuto) {
    Costs on = c, off = c;
    on.compressAuto = off.compressAuto = false;
    on.compress = true;
    off.compress = false;
    return std::min(broadcastMs(bytes, ratio, on, s), broadcastMs(bytes, ratio, off, s));
  }
  const double r = c.compress ? std::max(ratio, 1.0) : 1.0;
  const double comp = c.compress ? safeDiv(bytes, c.compressBytesPerMs) : 0.0;
  const double wire = safeDiv(bytes / r, c.bcastBytesPerMs);
  const double dec = c.compress ? safeDiv(bytes, c.decompressBytesPerMs) : 0.0;
  // Three stages over nb blocks: the slowest stage for all blocks plus one block of the others.
  if (!s.pipelined) return comp + wire + dec;
  const double nb = std::max(1.0, std::ceil(bytes / s.blockBytes));
  const double slow = std::max({comp, wire, dec});
  return slow + (comp + wire + dec - slow) / nb;
}

Prediction predictV1(const LevelShape& L, const Costs& c, const Setup& s, double previousMasterMs) {
  Prediction p;
  const double W = std::max(1, s.workers);
  const double tasks = 2.0 * W + 8.0;  // planTasks with factor 2: about 2W tasks plus a short tail per pass
  const double passMs = tasks * c.taskMs / W;
  p.traceMs = (L.raysTraced * c.rayMs + L.vertices * L.cells * c.cellMs) / W + passMs + safeDiv(L.visBytes, c.p2pBytesPerMs);
  p.waitMs = std::max(0.0, previousMasterMs - p.traceMs);
  // DS pass: mask rows out (1 bit per cell), T0 rows back.
  p.dsMs = (L.vertices * L.cells * c.dsMs + tasks * c.dsFixedMs) / W + passMs +
           safeDiv(L.vertices * L.cells / 8.0 + L.channels * L.vertices * L.cells * 4.0, c.p2pBytesPerMs);
  const double nz = c.nzMsWorker > 0 ? c.nzMsWorker : c.nzMs;
  const double cb = c.nzMsWorker > 0 ? c.chunkBounceMsWorker : c.chunkBounceMs;
  // Each IR task launches every running chunk: tasks x chunk-bounces launches over W workers.
  p.irMs = (L.nnz * L.channels * L.chunkBounces * nz + tasks * L.chunkBounces * cb) / W;
  double comm = 0;
  if (L.nnz > 0 && !L.activePerBounce.empty()) {
    const double aBytes = 8.0 * L.rowsA + 8.0 * L.nnz;
    comm += broadcastMs(aBytes, c.ratioA, c, s);
    for (size_t b = 0; b < L.activePerBounce.size(); ++b) {
      const double active = L.activePerBounce[b];
      const double tBytes = L.channels * L.vertices * std::min(64.0, L.cells) * 4.0 * active;  // columns sent
      comm += broadcastMs(tBytes, b == 0 ? c.ratioT0 : c.ratioTb, c, s);
      comm += safeDiv(L.channels * L.rowsA * 65.0 * 4.0 * active, c.p2pBytesPerMs);  // rows + energies back
      comm += passMs;
    }
  }
  p.commMs = comm;
  p.publishMs = c.publishFixedMs + safeDiv(L.channels * L.vertices * L.cells * 4.0, c.publishBytesPerMs);
  p.totalMs = p.traceMs + p.waitMs + p.dsMs + p.irMs + p.commMs;  // ready on the master; the file follows
  return p;
}

Prediction predictV2(const LevelShape& L, const Costs& c, const Setup& s, double previousMasterMs) {
  Prediction p;
  const double W = std::max(1, s.workers);
  const double tasks = 2.0 * W + 8.0;
  p.traceMs = (L.raysTraced * c.rayMs + L.vertices * L.cells * c.cellMs) / W + tasks * c.taskMs / W +
              safeDiv(L.visBytes, c.p2pBytesPerMs);
  p.waitMs = std::max(0.0, previousMasterMs - p.traceMs);
  const double speed = std::max(1e-6, s.masterSpeed);
  p.irMs = (c.dsFixedMs + L.vertices * L.cells * c.dsMs + L.nnz * L.channels * L.chunkBounces * c.nzMs +
            L.chunkBounces * c.chunkBounceMs) /
           speed;
  p.publishMs = c.publishFixedMs + safeDiv(L.channels * L.vertices * L.cells * 4.0, c.publishBytesPerMs);
  p.totalMs = p.traceMs + p.waitMs + p.irMs;
  return p;
}

LevelShape forecastShape(const std::vector<LevelShape>& e, int level) {
  const LevelShape& a = e.back();
  LevelShape f = a;
  const int steps = std::max(1, level - a.level);
  f.level = level;
  f.cells = a.cells * std::pow(4.0, steps);
  f.chunks = std::ceil(f.cells / 64.0);
  // Cells above the horizon: half the sphere plus the straddling cells, whose excess halves per level.
  double tested = safeDiv(a.raysTested, a.vertices * a.cells);
  double excess = std::max(0.0, tested - 0.5);
  for (int i = 0; i < steps; ++i) excess *= 0.5;
  f.raysTested = (0.5 + excess) * f.vertices * f.cells;
  f.raysTraced = std::max(0.0, f.raysTested - a.raysTested * std::pow(4.0, steps - 1));
  // Sparsity of I: the last level-to-level ratio, its distance from 1 halved (a damped trend).
  double ratio = 1.0;
  if (e.size() >= 2 && e[e.size() - 2].occludedFraction > 0)
    ratio = a.occludedFraction / e[e.size() - 2].occludedFraction;
  double phi = a.occludedFraction;
  for (int i = 0; i < steps; ++i) {
    ratio = 1.0 - (1.0 - ratio) * 0.5;
    phi *= ratio;
  }
  f.occludedFraction = std::min(1.0, phi);
  // nnz(A) grows with the occluded rays, less what merging saves: the last growth factor per level,
  // or, with one level only, the occluded-ray growth times a typical merge retention (0.65).
  double occA = a.occludedFraction * a.vertices * a.cells, occF = f.occludedFraction * f.vertices * f.cells;
  double g = e.size() >= 2 && e[e.size() - 2].nnz > 0 ? a.nnz / e[e.size() - 2].nnz
                                                      : 0.65 * safeDiv(occF, occA) / std::pow(4.0, steps - 1);
  g = std::clamp(g, 1.0, 4.0);
  f.nnz = a.nnz * std::pow(g, steps);
  f.rowsA = std::min(f.vertices, a.rowsA);
  const double perChunk = safeDiv(a.chunkBounces, a.chunks);
  f.chunkBounces = perChunk * f.chunks;
  f.activePerBounce.clear();
  for (double x : a.activePerBounce) f.activePerBounce.push_back(safeDiv(x, a.chunks) * f.chunks);
  f.visBytes = a.visBytes * safeDiv(occF, occA > 0 ? occA : 1.0);
  return f;
}

}  // namespace pprt::cluster
