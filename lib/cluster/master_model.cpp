// The master's use of the cost model (cluster/model.h): device calibration, level shapes, fitted
// costs, the forecast before the last level and the V1/V2 decision after its trace.
#include "cluster/master.h"

namespace pprt::cluster {

using json = nlohmann::json;

namespace {
std::shared_ptr<const std::vector<float>> lastOrEmpty(std::shared_ptr<const std::vector<float>> T) {
  return T ? T : std::make_shared<const std::vector<float>>();
}
}  // namespace

// Whether to zlib a broadcast of this kind (0 A, 1 T0, 2 T_b): as --compress says, or in auto
// mode the faster by the broadcast model, from the calibrated bandwidth and zlib's speed and ratio
// on a sample of the first such broadcast (then kept for the run: the data's kind decides).
bool Master::compressBroadcast(const uint8_t* data, size_t bytes, int kind) {
  if (c_.opt.compress >= 0) return c_.opt.compress == 1;
  if (autoCompress_[kind] >= 0) return autoCompress_[kind] == 1;
  if (bytes < (size_t(64) << 10)) return false;  // too small to matter: decide on a later one
  const size_t n = std::min(bytes, size_t(256) << 10);
  Timer t;
  Block b = encodeBlock(data, n, true);
  const double cms = t.ms();
  std::vector<uint8_t> back(n);
  Timer d;
  decodeBlock(b.payload.data(), b.payload.size(), b.compressed != 0, back.data(), n);
  compressSamples_.push_back({double(n), cms, d.ms()});
  const double ratio = double(n) / double(std::max<size_t>(1, b.payload.size()));
  Costs k = currentCosts();
  k.compressAuto = false;
  k.compress = true;
  const double with = broadcastMs(double(bytes), ratio, k, setup());
  k.compress = false;
  const double without = broadcastMs(double(bytes), 1, k, setup());
  autoCompress_[kind] = with < without ? 1 : 0;
  static const char* names[] = {"A", "T0", "T_b"};
  log("broadcast: %s %s zlib (model for %.1f MB: %.0f ms with, ratio %.2f at %.0f MB/s, %.0f ms without, link %.0f MB/s)\n",
      names[kind], with < without ? "with" : "without", double(bytes) / 1e6, with, ratio, k.compressBytesPerMs / 1e3,
      without, k.bcastBytesPerMs / 1e3);
  return autoCompress_[kind] == 1;
}

// PoCL compiles each kernel's work-group function on its first launch: done once here
// through shadeVisibility on a 64-vertex piece of the scene, so level 0 is not charged for it.
void Master::warmUpKernels() {
  const size_t n = std::min<size_t>(64, nv_);
  SceneData sub;
  sub.positions.assign(c_.scene->positions.begin(), c_.scene->positions.begin() + long(3 * n));
  sub.normals.assign(c_.scene->normals.begin(), c_.scene->normals.begin() + long(3 * n));
  sub.albedo.assign(c_.scene->albedo.begin(), c_.scene->albedo.begin() + long(3 * n));
  Visibility v;
  v.level = 0;
  v.cells = cellCount(0);
  v.wordsPerRow = 1;
  v.occludedMask.assign(n, 0u);
  v.straddleStart.assign(n + 1, 0);
  v.rowStart.assign(n + 1, 0);
  for (size_t i = 0; i < n; ++i) {
    v.A.rowVertex.push_back(uint32_t(i));
    v.A.cols.push_back(uint32_t((i + 1) % n));
    v.A.vals.push_back(0.1f);
    v.A.rowPtr.push_back(uint32_t(i + 1));
  }
  BakeOptions o = c_.bake;
  o.bounces = 1;
  LevelReport rep;
  shadeVisibility(dev_, sub, v, o, c_.channels, rep, {});
}

// Fallback costs for the model before any level measured them: the DS kernels over every vertex
// at level 2, and pprt_ir over a synthetic operator on this scene's vertices (60 random columns
// per row, so the chunk gathers miss the cache as a real A's do, or somewhat more).
void Master::calibrateDevice() {
  const int level = 2;
  const size_t cells = size_t(cellCount(level));
  VisPart p;
  p.begin = 0;
  p.end = nv_;
  p.wordsPerRow = uint32_t((cells + 31) / 32);
  p.entryCount.assign(nv_, 0);
  p.straddleCount.assign(nv_, 0);
  p.mask.assign(nv_ * p.wordsPerRow, 0u);
  warmUpKernels();
  directRows(dev_, *c_.scene, p, level, c_.channels, c_.bake);  // first call compiles for this size
  Timer t;
  directRows(dev_, *c_.scene, p, level, c_.channels, c_.bake);
  calDsMs_ = t.ms() / double(nv_ * cells);
  SparseRows A;
  const size_t rows = std::min<size_t>(nv_, 8192), perRow = 60;
  uint64_t x = 0x9E3779B97F4A7C15ull;
  for (size_t r = 0; r < rows; ++r) {
    A.rowVertex.push_back(uint32_t(r * nv_ / rows));
    for (size_t k = 0; k < perRow; ++k) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;
      A.cols.push_back(uint32_t(x % nv_));
      A.vals.push_back(0.01f);
    }
    A.rowPtr.push_back(uint32_t(A.cols.size()));
  }
  const double nnz = double(A.nnz());
  RowIr ir(dev_, *c_.scene, std::move(A), c_.channels);
  std::vector<float> prev(size_t(c_.channels) * nv_ * kIrWidth, 0.5f), e, v;
  std::vector<uint32_t> widths{uint32_t(kIrWidth)};
  ir.run(prev.data(), widths, 0, rows, e, v);
  Timer u;
  ir.run(prev.data(), widths, 0, rows, e, v);
  calNzMs_ = u.ms() / (nnz * c_.channels);
}

LevelShape Master::shapeOf(const Visibility& vis, double visBytes) const {
  LevelShape s;
  s.level = vis.level;
  s.vertices = double(nv_);
  s.cells = double(vis.cells);
  s.channels = c_.channels;
  s.raysTraced = double(vis.raysTraced);
  s.raysTested = double(vis.raysTraced + vis.raysReused);
  s.occludedFraction = double(vis.occludedRays) / std::max(1.0, s.vertices * s.cells);
  s.rowsA = double(vis.A.rows());
  s.nnz = double(vis.A.nnz());
  s.chunks = std::ceil(s.cells / kIrWidth);
  s.visBytes = visBytes;
  return s;
}

// V2's chunk-bounces are not observable from shadeVisibility: the bounce at which the level's
// energy first drops below the threshold stands for every chunk's adaptive stop.
void Master::estimateBounces(LevelShape& s, const LevelReport& rep) const {
  int b = rep.bouncesRun;
  if (c_.bake.adaptive) {
    double total = rep.bounceEnergy.empty() ? 0 : rep.bounceEnergy[0];
    for (int k = 1; k < int(rep.bounceEnergy.size()); ++k) {
      total += rep.bounceEnergy[size_t(k)];
      if (rep.bounceEnergy[size_t(k)] <= c_.bake.threshold * total) {
        b = k;
        break;
      }
    }
  }
  if (rep.irSkipped) b = 0;
  s.chunkBounces = s.chunks * b;
  s.activePerBounce.assign(size_t(b), s.chunks);
}

Costs Master::currentCosts() {
  std::lock_guard<std::mutex> g(fitLock_);
  Costs k = costs_;
  double a = 0, b = 0;
  fitTrace_.solve(&a, &b);
  k.cellMs = a;
  k.rayMs = b;
  k.taskMs = meter_.tasks > 0 ? meter_.overheadMs / meter_.tasks : 0;
  fitDs_.solve(&a, &b);
  k.dsFixedMs = a;
  k.dsMs = fitDs_.size() ? b : calDsMs_;
  fitIrMaster_.solve(&a, &b);
  k.chunkBounceMs = a;
  k.nzMs = fitIrMaster_.size() ? b : calNzMs_;
  fitIrWorker_.solve(&a, &b);
  k.chunkBounceMsWorker = a;
  k.nzMsWorker = b;
  fitPublish_.solve(&a, &b);
  k.publishFixedMs = a;
  k.publishBytesPerMs = b > 0 ? 1 / b : 0;
  double bytes = 0, cms = 0, dbytes = 0, dms = 0;
  for (auto& x : compressSamples_) {
    if (x[1] > 0) bytes += x[0], cms += x[1];
    if (x[2] > 0) dbytes += x[0], dms += x[2];
  }
  if (cms > 0) k.compressBytesPerMs = bytes / cms;
  if (dms > 0) k.decompressBytesPerMs = dbytes / dms;
  return k;
}

// The share of its threads' time a rank gets while every rank on the node computes.
double Master::contention() const {
  return std::min(1.0, double(c_.nodeCpus) / double(std::max(1, c_.localRanks * c_.threads)));
}

Setup Master::setup() const {
  Setup s;
  s.workers = W_;
  s.masterSpeed = 1;  // every rank has the same thread budget here
  s.blockBytes = double(c_.opt.blockBytes);
  s.pipelined = c_.localRanks * c_.threads <= c_.nodeCpus;
  return s;
}

// zlib ratios and speeds on this run's data where no V1 broadcast measured them: A, a DS
// transport (host formula from I's mask, as T0 is before bounce 1) and a bounce chunk (the last
// published transport on A's rows, zeros elsewhere, as T_b is). No device: the master's device
// may be busy with the previous level's IR.
void Master::sampleCompression(const Visibility& vis, const std::vector<float>& T) {
  if (haveBcastA_ && haveBcastT0_ && haveBcastTb_) return;
  const uint32_t cells = T.empty() ? 0 : uint32_t(T.size() / (size_t(c_.channels) * nv_));
  auto measure = [&](const uint8_t* p, size_t n, double* ratio) {
    n = std::min(n, size_t(1) << 20);  // 1 MiB says enough about the ratio; this is on the critical path
    if (n < 4096) return;
    Timer t;
    Block b = encodeBlock(p, n, true);
    double cms = t.ms();
    std::vector<uint8_t> back(n);
    Timer d;
    decodeBlock(b.payload.data(), b.payload.size(), b.compressed != 0, back.data(), n);
    double dms = d.ms();
    *ratio = double(n) / double(std::max<size_t>(1, b.payload.size()));
    compressSamples_.push_back({double(n), cms, dms});
  };
  if (!haveBcastA_) {
    ByteWriter a;
    a.putVec(vis.A.rowVertex);
    a.putVec(vis.A.rowPtr);
    a.putVec(vis.A.cols);
    a.putVec(vis.A.vals);
    measure(a.bytes().data(), a.bytes().size(), &costs_.ratioA);
  }
  if (!haveBcastT0_) {
    const CellLevel& cl = cellLevel(vis.level);
    const size_t want = (size_t(1) << 20) / 4, vs = std::min(nv_, std::max<size_t>(1, want / size_t(vis.cells)));
    std::vector<float> t0(vs * size_t(vis.cells), 0.0f);
    for (size_t v = 0; v < vs; ++v) {
      const float* n = &c_.scene->normals[3 * v];
      const float rho = c_.scene->albedo[3 * v];
      for (int64_t j = 0; j < vis.cells; ++j) {
        if ((vis.occludedMask[v * vis.wordsPerRow + size_t(j >> 5)] >> (j & 31)) & 1u) continue;
        double f = n[0] * cl.vectorIrradiance[3 * j] + n[1] * cl.vectorIrradiance[3 * j + 1] + n[2] * cl.vectorIrradiance[3 * j + 2];
        t0[v * size_t(vis.cells) + size_t(j)] = f > 0 ? float(rho * f / kPi) : 0.0f;
      }
    }
    measure(reinterpret_cast<const uint8_t*>(t0.data()), t0.size() * 4, &costs_.ratioT0);
  }
  if (!haveBcastTb_ && cells >= 1 && T.size() == size_t(c_.channels) * nv_ * cells) {
    std::vector<float> chunk(size_t(c_.channels) * nv_ * kIrWidth, 0.0f);
    for (uint32_t ch = 0; ch < c_.channels; ++ch)
      for (uint32_t v : vis.A.rowVertex)
        for (uint32_t k = 0; k < std::min<uint32_t>(kIrWidth, cells); ++k)
          chunk[(size_t(ch) * nv_ + v) * kIrWidth + k] = T[(size_t(ch) * nv_ + v) * cells + k];
    measure(reinterpret_cast<const uint8_t*>(chunk.data()), chunk.size() * 4, &costs_.ratioTb);
  }
}

// Bounces per chunk for a level whose IR has not run (or ran where chunks are not observable):
// the latest level that knows them, scaled to the chunk count; else energy decaying by the mean
// albedo times the occluded share of traced rays per bounce, until the threshold stops it.
void Master::fillBounces(LevelShape& s) const {
  if (s.chunkBounces > 0) return;
  for (auto it = levelRuns_.rbegin(); it != levelRuns_.rend(); ++it)
    if (it->shape.chunkBounces > 0 && it->shape.chunks > 0) {
      s.chunkBounces = it->shape.chunkBounces / it->shape.chunks * s.chunks;
      s.activePerBounce.clear();
      for (double x : it->shape.activePerBounce) s.activePerBounce.push_back(x / it->shape.chunks * s.chunks);
      return;
    }
  double rho = 0;
  for (size_t i = 0; i < c_.scene->albedo.size(); ++i) rho += c_.scene->albedo[i];
  rho /= std::max<size_t>(1, c_.scene->albedo.size());
  const double q = std::clamp(rho * s.occludedFraction * s.cells / std::max(1.0, s.raysTested / s.vertices), 1e-6, 0.99);
  int b = c_.bake.bounces;
  if (c_.bake.adaptive && c_.bake.threshold > 0)
    b = std::clamp(int(std::ceil(std::log(c_.bake.threshold) / std::log(q))), 1, c_.bake.bounces);
  if (s.nnz == 0) b = 0;
  s.chunkBounces = s.chunks * b;
  s.activePerBounce.assign(size_t(b), s.chunks);
}

// The master's DS+IR+publication time of the previous level, still running as this level starts (V2).
double Master::previousMasterMs() {
  std::lock_guard<std::mutex> g(pubLock_);
  if (levelRuns_.empty() || levelRuns_.back().mode != "V2") return 0;
  LevelShape s = levelRuns_.back().shape;
  fillBounces(s);
  Costs k = currentCosts();
  Prediction p = predictV2(s, k, setup(), 0);
  return p.irMs + p.publishMs;
}

// Before the last level: both modes' times from the earlier levels (sparsity of I, costs).
void Master::forecast(LevelRun& run, const Visibility* parent) {
  std::vector<LevelShape> earlier;
  {
    std::lock_guard<std::mutex> g(pubLock_);
    for (const LevelRun& L : levelRuns_) {
      LevelShape s = L.shape;
      fillBounces(s);
      earlier.push_back(s);
    }
  }
  if (earlier.empty() || !parent) {
    if (c_.opt.mode == "auto") log("model: no earlier level in this run to calibrate from; level %d decides after its trace\n", run.level);
    return;
  }
  sampleCompression(*parent, *lastOrEmpty(lastTransport()));
  const double prevMaster = previousMasterMs();
  LevelShape f = forecastShape(earlier, run.level);
  Costs k = currentCosts();
  run.v1 = predictV1(f, k, setup(), prevMaster);
  run.v2 = predictV2(f, k, setup(), prevMaster);
  run.predicted = true;
  run.forecastShape = f;
  log("model: level %d forecast from level %d (sparsity of I %.2f%% -> %.2f%%, nnz(A) %.3g -> %.3g): "
      "V1 %.0f ms, V2 %.0f ms\n",
      run.level, earlier.back().level, 100 * earlier.back().occludedFraction, 100 * f.occludedFraction,
      earlier.back().nnz, f.nnz, run.v1.totalMs, run.v2.totalMs);
}

// After the last level's trace, where the modes part: the rest of each from the measured shape.
std::string Master::decide(LevelRun& run, const Visibility& vis) {
  LevelShape s = run.shape;
  fillBounces(s);
  sampleCompression(vis, *lastOrEmpty(lastTransport()));
  {
    // Its last use: the previous level's copy is not held through the last level's shading.
    std::lock_guard<std::mutex> g(pubLock_);
    lastT_.reset();
  }
  Costs k = currentCosts();
  run.costs = k;
  run.v1Rest = predictV1(s, k, setup(), 0);
  run.v2Rest = predictV2(s, k, setup(), 0);
  run.decided = true;
  run.decideMs = c_.now();
  std::string mode = c_.opt.mode == "v1" ? "V1" : "V2";
  if (c_.opt.mode == "auto") mode = run.v1Rest.restMs() < run.v2Rest.restMs() ? "V1" : "V2";
  log("model: level %d after its trace (sparsity of I %.2f%%, nnz(A) %.3g, ~%.1f bounces per chunk): "
      "V1 needs %.0f ms more (DS %.0f, IR %.0f, broadcasts+gathers %.0f), V2 %.0f ms (master DS+IR %.0f)%s\n",
      run.level, 100 * s.occludedFraction, s.nnz, s.chunks > 0 ? s.chunkBounces / s.chunks : 0.0,
      run.v1Rest.restMs(), run.v1Rest.dsMs, run.v1Rest.irMs, run.v1Rest.commMs, run.v2Rest.restMs(),
      run.v2Rest.irMs, c_.opt.mode == "auto" ? (" -> " + mode).c_str() : "");
  return mode;
}

void Master::noteBcast(const BcastStats& st, int what, bool compressed) {
  if (st.rawBytes < 4096) return;
  double ratio = double(st.rawBytes) / double(std::max<uint64_t>(1, st.sentBytes));
  if (!compressed) return;
  if (what == 0) costs_.ratioA = ratio, haveBcastA_ = true;
  if (what == 1) costs_.ratioT0 = ratio, haveBcastT0_ = true;
  if (what == 2) costs_.ratioTb = ratio, haveBcastTb_ = true;
  if (st.compressMs > 0) compressSamples_.push_back({double(st.rawBytes), st.compressMs, 0});
}

void Master::afterRun() {
  if (levelRuns_.empty()) return;
  const LevelRun& L = levelRuns_.back();
  const bool v1 = L.mode == "V1";
  if (L.predicted) {
    const double actual = L.readyMs - L.startMs;
    const Prediction& f = v1 ? L.v1 : L.v2;
    log("model: level %d ran %s: %.0f ms from its first task until ready; forecast %.0f ms (error %+.0f%%); "
        "forecast for %s: %.0f ms\n",
        L.level, L.mode.c_str(), actual, f.totalMs, 100 * (f.totalMs - actual) / actual, v1 ? "V2" : "V1",
        v1 ? L.v2.totalMs : L.v1.totalMs);
  }
  if (L.decided) {
    const double rest = L.readyMs - L.decideMs;
    const Prediction& p = v1 ? L.v1Rest : L.v2Rest;
    log("model: level %d after its trace took %.0f ms in %s; predicted %.0f ms (error %+.0f%%); predicted for %s: "
        "%.0f ms\n",
        L.level, rest, L.mode.c_str(), p.restMs(), 100 * (p.restMs() - rest) / std::max(1e-9, rest), v1 ? "V2" : "V1",
        v1 ? L.v2Rest.restMs() : L.v1Rest.restMs());
  }
}

}  // namespace pprt::cluster
