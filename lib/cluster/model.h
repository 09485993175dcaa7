// The threshold model (docs/cluster.md; the paper's open problem, §3.3 and §5): for the last level,
// predict V1's time (IR on the workers, T_{b-1} broadcast before every bounce) and V2's (IR on the
// master, overlapped with nothing) from measured costs, so `--mode auto` can pick the faster.
#pragma once
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace pprt::cluster {

// What the model needs to know of a level. For the last level it is forecast from the previous one
// through the sparsity of I (forecastShape); after the run it is known exactly.
struct LevelShape {
  int level = 0;
  double vertices = 0, cells = 0, channels = 1;
  double raysTraced = 0;        // new rays traced at this level
  double raysTested = 0;        // traced + reused (cells above the horizon)
  double occludedFraction = 0;  // sparsity of I: occluded entries / (vertices * cells)
  double rowsA = 0, nnz = 0;    // the merged IR operator
  double chunks = 0;
  double chunkBounces = 0;      // sum over 64-cell chunks of the bounces run (adaptive stop)
  std::vector<double> activePerBounce;  // chunks still running at bounce 1, 2, ...
  double visBytes = 0;          // bytes of the visibility parts gathered from the workers
};

// Least squares y ~ a x1 + b x2 with a, b >= 0 (x1 = 1 gives a fixed cost plus a rate). When the
// joint fit makes one negative, the better of the one-term fits.
class Fit {
public:
  void add(double x1, double x2, double y);
  void solve(double* a, double* b) const;
  size_t size() const { return n_; }

private:
  double s11_ = 0, s12_ = 0, s22_ = 0, s1y_ = 0, s2y_ = 0, syy_ = 0;
  size_t n_ = 0;
};

// Measured on this run (costs per rank, each rank with its own thread budget), fitted as a fixed
// part per call plus a rate, so small early levels do not distort the large last one.
struct Costs {
  double rayMs = 0;            // worker: per traced ray (Embree, hit shading, A's pairs)
  double cellMs = 0;           // worker: per vertex x cell of a trace task (horizon test, reuse, I's rows)
  double taskMs = 0;           // per task: hand-out latency, setup, result framing
  double dsMs = 0;             // per vertex x cell of the DS kernels
  double dsFixedMs = 0;        // per DS call
  double nzMs = 0;             // master: per non-zero x channel x chunk-bounce of pprt_ir (64 cells each)
  double chunkBounceMs = 0;    // master: per chunk-bounce (launch, energy read-back)
  double nzMsWorker = 0, chunkBounceMsWorker = 0;  // the same on a worker (row ranges, rows copied out)
  double bcastBytesPerMs = 0;  // broadcast: wire bytes delivered to every receiver per ms
  double p2pBytesPerMs = 0;    // gather into the master
  double compressBytesPerMs = 0, decompressBytesPerMs = 0;  // zlib level 1, raw bytes per ms
  double ratioA = 1, ratioT0 = 1, ratioTb = 1;              // raw / compressed
  double publishBytesPerMs = 0;  // writing a level's .pprt (compressed, atomic): fixed + bytes / rate
  double publishFixedMs = 0;
  bool compress = true;
  // --compress auto: each broadcast is sent the faster way by this model (compressAuto overrides
  // compress in broadcastMs).
  bool compressAuto = false;
  nlohmann::json json() const;
};

struct Setup {
  int workers = 1;
  double masterSpeed = 1;  // master's compute speed relative to a worker (thread budgets)
  double blockBytes = 4 << 20;
  // Broadcast stages (compress, wire, decompress) overlap only when every rank has cores of its
  // own; with ranks sharing cores (several per node here) they add up.
  bool pipelined = true;
};

struct Prediction {
  double traceMs = 0;    // workers: trace of the level, gather of the visibility parts
  double waitMs = 0;     // the previous level's master work (V2) still running when the trace ends
  double dsMs = 0;       // V1: the DS pass on the workers and its rows gathered (V2: in irMs)
  double irMs = 0;       // V1: worker IR compute; V2: master DS + IR
  double commMs = 0;     // V1: broadcasts of A and T_{b-1}, IR results gathered
  double publishMs = 0;  // writing the level's file, after it is ready (a writer thread; not in totalMs)
  double totalMs = 0;    // from the level's first task until its transport is ready on the master
  double restMs() const { return totalMs - traceMs - waitMs; }  // after the trace: where V1 and V2 differ
  nlohmann::json json() const;
};

// Pipelined broadcast of `bytes` raw bytes: compress, wire, decompress overlap across blocks.
double broadcastMs(double bytes, double ratio, const Costs& c, const Setup& s);
// previousMasterMs: how long the master is still busy with the previous level's DS+IR (V2) after
// this level's trace starts; the level's publication waits for it in both modes.
Prediction predictV1(const LevelShape& shape, const Costs& c, const Setup& s, double previousMasterMs);
Prediction predictV2(const LevelShape& shape, const Costs& c, const Setup& s, double previousMasterMs);

// The last level's shape from the ones before it (needs at least one): cells above the horizon
// tend to half the cells as straddling cells shrink; the sparsity of I and the growth of nnz(A)
// per level continue their last trend, damped; bounces per chunk as at the previous level.
LevelShape forecastShape(const std::vector<LevelShape>& earlier, int level);

}  // namespace pprt::cluster
