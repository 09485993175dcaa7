// The threshold model (DESIGN §7; the paper's open problem, §3.3 and §5): for the last level,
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

// Measured on this run (costs per rank, each rank with its own thread budget).
struct Costs {
  double rayMs = 0;            // worker: per traced ray (visibility, incl. horizon tests and A rows)
  double dsMs = 0;             // per vertex x cell of the DS kernels
  double nzMs = 0;             // per non-zero x channel x chunk-bounce of pprt_ir (64 cells each)
  double taskMs = 0;           // per task: hand-out latency, setup, result framing
  double bcastBytesPerMs = 0;  // broadcast: wire bytes delivered to every receiver per ms
  double p2pBytesPerMs = 0;    // gather into the master
  double compressBytesPerMs = 0, decompressBytesPerMs = 0;  // zlib level 1, raw bytes per ms
  double ratioA = 1, ratioT0 = 1, ratioTb = 1;              // raw / compressed
  double publishBytesPerMs = 0;  // writing a level's .pprt (compressed, atomic)
  bool compress = true;
  nlohmann::json json() const;
};

struct Setup {
  int workers = 1;
  double masterSpeed = 1;  // master's compute speed relative to a worker (thread budgets)
  double blockBytes = 4 << 20;
};

struct Prediction {
  double traceMs = 0;    // workers: trace of the level, gather of the visibility parts
  double waitMs = 0;     // the previous level's master work (V2) still running when the trace ends
  double dsMs = 0;       // V1: the DS pass on the workers and its rows gathered (V2: in irMs)
  double irMs = 0;       // V1: worker IR compute; V2: master DS + IR
  double commMs = 0;     // V1: broadcasts of A and T_{b-1}, IR results gathered
  double publishMs = 0;
  double totalMs = 0;    // from the level's first task to its publication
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
