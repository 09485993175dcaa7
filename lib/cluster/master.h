// The master (rank 0), docs/cluster.md: hands out tasks on demand, joins results, runs V2's DS+IR,
// drives V1's broadcasts and bounces, publishes every level (T.L{r}.pprt, atomically) and
// checkpoints it (T.pprt.L{r}.ckpt, the single node's, for --resume), watches the
// workers, and writes the timeline, the per-level publication table and the threshold model's
// report. One class; its methods are defined by concept: master.cpp (the levels, as the level
// scheduler's backend), master_comm.cpp (the link, heartbeats, task passes, broadcasts),
// master_model.cpp (the cost model's inputs, forecasts and decisions), master_publish.cpp (the
// writer thread, level files and the report).
#pragma once
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <deque>
#include <fstream>
#include <map>
#include <future>
#include <nlohmann/json.hpp>
#include <thread>
#include <unistd.h>

#include "cluster/internal.h"
#include "cluster/model.h"
#include "cluster/partition.h"
#include "cluster/parts.h"
#include "core/sysinfo.h"
#include "device/cl_device.h"
#include "envmap/envmap.h"
#include "io/pprt_file.h"
#include "progressive/checkpoint.h"
#include "progressive/scheduler.h"
#include "sphere/cells.h"
#include "transport/transport_file.h"
#include "visibility/visibility.h"

namespace pprt::cluster {

struct PassStat {
  std::string name;
  int level = 0, bounce = 0, tasks = 0;
  double startMs = 0, endMs = 0, computeMs = 0;
  BcastStats bcast;
  double decompressMs = 0, decompressRaw = 0;
};

struct LevelRun {
  int level = 0;
  std::string mode;
  LevelReport rep;
  LevelShape shape;
  double startMs = 0, traceEndMs = 0, readyMs = 0, publishedMs = 0, masterMs = 0;  // published = file written
  std::vector<PassStat> passes;
  bool predicted = false, decided = false;
  LevelShape forecastShape;
  Prediction v1, v2;          // forecast at the level's start (last level), from the earlier levels
  Prediction v1Rest, v2Rest;  // at the decision, after the level's trace, from its measured shape
  double decideMs = 0;
  Costs costs;
};

// Work and time totals the model's costs come from.
struct Meter {
  double overheadMs = 0, tasks = 0;  // task round trips beyond the worker's compute
};

class Master final : public LevelBackend {
public:
  explicit Master(Context& c) : c_(c), link_(c.world, c.opt.maxMessageBytes), W_(c.size - 1) {
    info_.resize(size_t(c.size));
    nv_ = c.scene->vertexCount();
    link_.onError = [this](int peer, const std::string& what) { linkFailed(peer, what); };
  }

  int run();

private:
  // ---- communication (master_comm.cpp): the link, heartbeats, failure diagnosis, task passes, broadcasts
  struct WorkerInfo {
    int pid = 0, threads = 0;
    std::string host;
    double lastHeard = 0;
    std::string doing = "setting up";
  };

  template <typename... A>
  void log(const char* fmt, A... a) {
    if (c_.opt.quiet) return;
    std::lock_guard<std::mutex> g(printLock_);
    std::printf(fmt, a...);
    std::fflush(stdout);
  }

  std::string who(int r) const;

  [[noreturn]] void fatal(const std::string& msg);

  // MPI reported a failed operation. The rank it names is not always the one that died (a dead
  // peer can fail another endpoint's request), so listen to the heartbeats (every second) for 2.5 s:
  // a rank that stays silent is the one that failed; else the rank MPI named.
  void linkFailed(int peer, const std::string& what);

  // When MPI cannot say which rank failed: the one silent the longest.
  std::string suspect() const;

  void pump();

  template <typename F>
  auto runPumping(F f) -> decltype(f()) {
    auto fut = std::async(std::launch::async, f);
    while (fut.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
    return fut.get();
  }

  // A level's shading (V2: the master's DS+IR job), pumping meanwhile: the workers keep being heard.
  void wait(std::future<void>& job) override;

  // Receives the next message on kTagUp from any worker.
  void nextUp(Header* h, int* from, Bytes* payload);

  void waitReady();

  struct Task {
    Header h;
    Bytes payload;
  };

  // Hands the plan's tasks out on demand (a worker gets the next one when it returns a result) and
  // hands each result to onResult. Workers left without a task wait for the next pass.
  void runPass(PassStat& stat, const std::vector<Range>& plan, uint64_t seed, const std::function<Task(size_t)>& make,
               const std::function<void(size_t, int, const Header&, Bytes&)>& onResult, const char* what);

  // Every worker must be waiting. what: kBcastA / kBcastT / kBcastCalib.
  BcastStats broadcast(int level, int bounce, uint32_t what, const uint8_t* data, size_t bytes, Bytes ctrl, bool compress);

  void calibrate();

  // ---- cost model (master_model.cpp): calibration, level shapes, fitted costs, forecast and V1/V2 decision
  // Whether to zlib a broadcast of this kind (0 A, 1 T0, 2 T_b): as --compress says, or in auto
  // mode the faster by the broadcast model, from the calibrated bandwidth and zlib's speed and ratio
  // on a sample of the first such broadcast (then kept for the run: the data's kind decides).
  bool compressBroadcast(const uint8_t* data, size_t bytes, int kind);

  // PoCL compiles each kernel's work-group function on its first launch (~0.1 s each): done once here
  // through shadeVisibility on a 64-vertex piece of the scene, so level 0 is not charged for it.
  void warmUpKernels();

  // Fallback costs for the model before any level measured them: the DS kernels over every vertex
  // at level 2, and pprt_ir over a synthetic operator on this scene's vertices (60 random columns
  // per row, so the chunk gathers miss the cache as a real A's do, or somewhat more).
  void calibrateDevice();

  LevelShape shapeOf(const Visibility& vis, double visBytes) const;

  // V2's chunk-bounces are not observable from shadeVisibility: the bounce at which the level's
  // energy first drops below the threshold stands for every chunk's adaptive stop.
  void estimateBounces(LevelShape& s, const LevelReport& rep) const;

  Costs currentCosts();

  // The share of its threads' time a rank gets while every rank on the node computes.
  double contention() const;

  Setup setup() const;

  // zlib ratios and speeds on this run's data where no V1 broadcast measured them: A, a DS
  // transport (host formula from I's mask, as T0 is before bounce 1) and a bounce chunk (the last
  // published transport on A's rows, zeros elsewhere, as T_b is). No device: the master's device
  // may be busy with the previous level's IR.
  void sampleCompression(const Visibility& vis, const std::vector<float>& T);

  // Bounces per chunk for a level whose IR has not run (or ran where chunks are not observable):
  // the latest level that knows them, scaled to the chunk count; else energy decaying by the mean
  // albedo times the occluded share of traced rays per bounce, until the threshold stops it.
  void fillBounces(LevelShape& s) const;

  // The master's DS+IR+publication time of the previous level, still running as this level starts (V2).
  double previousMasterMs();

  // Before the last level: both modes' times from the earlier levels (sparsity of I, costs).
  void forecast(LevelRun& run, const Visibility* parent);

  // After the last level's trace, where the modes part: the rest of each from the measured shape.
  std::string decide(LevelRun& run, const Visibility& vis);

  void noteBcast(const BcastStats& st, int what, bool compressed);

  void afterRun();

  // ---- levels (master.cpp): resume, and the level scheduler's backend (trace, shade: V1 passes or V2 job)
  std::string fingerprintText() const { return std::to_string(c_.fingerprint); }

  bool validLevelFile(const std::string& path, int level) const;

  // --resume, the single node's scheme (progressive/checkpoint.h): after the newest intact checkpoint
  // that matches the scene (its level files 0..r intact too), reusing its rays (*resumed); R + 1
  // when every level file is already there (nothing to do); else 0.
  int resumeLevel(std::shared_ptr<Visibility>* resumed);

  // Level r (not the last) is published: its rays are checkpointed once its level file is written
  // (writeLevel), in a thread of their own, so a resume never skips a level whose file is missing.
  void checkpoint(int r, const std::shared_ptr<const Visibility>& vis) override;
  // ckptLock_ held: writes the pending checkpoints of levels <= written, after the one in flight.
  void startCheckpointsLocked(int written);
  void waitCheckpoint();

  BakeOptions bakeOptions(int level) const;

  size_t addRun(const LevelRun& run);

  // Levels first..R through the level scheduler (progressive/scheduler.h), this class its backend:
  // each level traced in a distributed pass, then shaded in V1's passes or by V2's job on the
  // master's device (while the workers trace the next level), published by the writer thread.
  // resumed: level first-1's checkpointed rays, or null.
  void levels(int first, std::shared_ptr<Visibility> resumed);

  // The trace pass: vertex ranges, the parent level's rows with each for ray reuse.
  std::shared_ptr<Visibility> trace(int r, const Visibility* parent) override;

  // The level traced last (tracedRun_) is shaded: in V1's passes here, or by V2's job on the
  // master's device, which the scheduler waits for (wait) after the next level's trace.
  std::future<void> shade(int r, const std::shared_ptr<Visibility>& vis) override;

  // V1's DS pass: vertex ranges with their masks and horizon lists; DS rows back into T0.
  std::vector<float> dsPass(size_t idx, const Visibility& vis);

  std::vector<float> v1Ir(size_t idx, const Visibility& vis, std::vector<float> T);

  // ---- publication (master_publish.cpp): the writer thread, level files, the end's report
  // The last published level before the last one (host floats), for the model's compression samples.
  std::shared_ptr<const std::vector<float>> lastTransport();

  // The level's transport is complete on the master (the paper's publication instant, Table 2):
  // record it, then write it in a writer thread (level order), so disk time never holds the master's
  // next IR back. The file is written atomically; the last level's is copied to the output name.
  // host or onDevice holds the level (V1: host; V2: the device's, plus a host copy before the last
  // level): no other copy of it is made, so the master's peak stays within 2x the final transport.
  void publish(size_t idx, std::shared_ptr<const std::vector<float>> host, std::shared_ptr<Transport> onDevice);

  void writeLevel(size_t idx, const LevelRun& snapshot, const std::vector<float>* host, Transport* onDevice);

  std::shared_future<void> currentWriter();

  void waitWriter();

  nlohmann::json levelJson(const LevelRun& L) const;

  void finish();

  // ---- state
  Context& c_;
  Link link_;
  int W_;
  size_t nv_ = 0;
  std::vector<WorkerInfo> info_;
  std::vector<int> waiting_;
  std::shared_ptr<ClDevice> dev_;
  std::vector<std::vector<float>> envLevels_;
  double lastBeat_ = 0, graceUntil_ = 0, setupMs_ = 0, calDsMs_ = 0, calNzMs_ = 0;
  int resumedFrom_ = -1;
  int64_t rssBeforeLevels_ = 0;  // VmRSS once set up (runtime, scene, kernels), before level 0
  bool diagnosing_ = false, stopping_ = false;
  std::mutex printLock_, pubLock_;
  LevelRun tracedRun_;  // the level trace() returned last, until shade() takes it
  std::shared_future<void> writer_;
  std::mutex writerLock_;
  // Checkpoints (prefix: the output, as the CLI's): the level waiting for its file, the write in flight.
  uint64_t ckptFingerprint_ = 0;
  std::mutex ckptLock_;
  std::map<int, std::shared_ptr<const Visibility>> ckptPending_;  // level -> its rays, file not written yet
  std::shared_future<void> ckptWrite_;
  int writtenLevel_ = -1;
  std::mutex fitLock_;
  uint64_t pendingBcastRaw_ = 0;
  int jobLevel_ = -1;
  std::deque<LevelRun> levelRuns_;  // deque: the V2 job holds an index while runs are added
  std::vector<Publication> pubs_;
  std::shared_ptr<const std::vector<float>> lastT_;
  Meter meter_;
  Costs costs_;
  bool haveBcastA_ = false, haveBcastT0_ = false, haveBcastTb_ = false;
  int autoCompress_[3] = {-1, -1, -1};  // --compress auto: the choice per kind of broadcast, -1 = not yet
  std::vector<std::array<double, 3>> compressSamples_;
  Fit fitTrace_, fitDs_, fitIrMaster_, fitIrWorker_, fitPublish_;
};

}  // namespace pprt::cluster
