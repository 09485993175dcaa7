// The master (rank 0): hands out tasks on demand, joins results, runs V2's DS+IR, drives V1's
// broadcasts and bounces, publishes every level (T.L{r}.pprt, atomically), watches the workers, and
// writes the timeline, the per-level publication table and the threshold model's report.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <deque>
#include <fstream>
#include <future>
#include <nlohmann/json.hpp>
#include <thread>

#include "cluster/internal.h"
#include "cluster/model.h"
#include "cluster/partition.h"
#include "cluster/parts.h"
#include "core/sysinfo.h"
#include "envmap/envmap.h"
#include "io/pprt_file.h"
#include "progressive/scheduler.h"
#include "sphere/cells.h"
#include "transport/transport_file.h"
#include "device/cl_device.h"
#include "visibility/visibility.h"

namespace pprt::cluster {

namespace {

using json = nlohmann::json;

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

  int run() {
    const double startup = std::max(c_.opt.heartbeatTimeout, 300.0);
    for (auto& w : info_) w.lastHeard = c_.now();
    graceUntil_ = c_.now() + startup * 1000;  // scene loading and kernel builds are not heartbeats
    runPumping([&] {
      std::map<std::string, std::string> cfg{{"threads", std::to_string(c_.threads)}};
      dev_ = std::make_shared<ClDevice>(cfg, nullptr);
      dev_->waitForProgram();
      calibrateDevice();
      if (!c_.opt.env.empty()) {
        EnvironmentMap env = loadEnvironment(c_.opt.env, c_.opt.envLayout);
        envLevels_ = projectEnvironmentLevels(env, c_.opt.maxLevel);
      }
    });
    waitReady();
    setupMs_ = c_.now();
    graceUntil_ = 0;
    calibrate();
    int first = resumeLevel();
    if (first > c_.opt.maxLevel) {
      log("resume: every level 0..%d is already there; nothing to do\n", c_.opt.maxLevel);
    } else {
      levels(first);
    }
    finish();
    return 0;
  }

private:
  struct WorkerInfo {
    int pid = 0, threads = 0;
    std::string host;
    double lastHeard = 0;
    std::string doing = "setting up";
  };

  // ---- plumbing ------------------------------------------------------------------------------
  template <typename... A>
  void log(const char* fmt, A... a) {
    if (c_.opt.quiet) return;
    std::lock_guard<std::mutex> g(printLock_);
    std::printf(fmt, a...);
    std::fflush(stdout);
  }

  std::string who(int r) const {
    const WorkerInfo& w = info_[size_t(r)];
    return "rank " + std::to_string(r) + (w.pid ? " (pid " + std::to_string(w.pid) + " on " + w.host + ")" : "");
  }

  [[noreturn]] void fatal(const std::string& msg) {
    std::fflush(stdout);
    std::fprintf(stderr, "pprt-cluster: error: %s\n", msg.c_str());
    std::fflush(stderr);
    // A level being written completes (atomically) before the job ends, if it does so soon.
    std::shared_future<void> w = currentWriter();
    if (w.valid()) w.wait_for(std::chrono::seconds(30));
    int done = -1;
    {
      std::lock_guard<std::mutex> g(pubLock_);
      done = writtenLevel_;
    }
    if (done >= 0)
      std::fprintf(stderr, "pprt-cluster: levels 0..%d are complete in %s; rerun with --resume to continue\n", done,
                   levelPath(c_.opt.output, done).c_str());
    std::fflush(stderr);
    // mpiexec forwards output through pipes; give it a moment before MPI_Abort kills every rank.
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    MPI_Abort(c_.world, 2);
    std::_Exit(2);
  }

  // MPI reported a failed operation. The rank it names is not always the one that died (a dead
  // peer can fail another endpoint's request), so listen to the heartbeats (every second) for 2.5 s:
  // a rank that stays silent is the one that failed; else the rank MPI named.
  void linkFailed(int peer, const std::string& what) {
    if (diagnosing_) fail(PPRT_ERROR_UNKNOWN, what);
    diagnosing_ = true;
    const double t0 = c_.now();
    while (c_.now() - t0 < 2500) {
      try {
        Header h;
        int from = 0;
        while (link_.probe(kTagBeat, MPI_ANY_SOURCE, &h, &from)) info_[size_t(from)].lastHeard = c_.now();
      } catch (const std::exception&) {
      }
      nap();
    }
    int worst = -1;
    for (int w = 1; w <= W_; ++w)
      if (c_.now() - info_[size_t(w)].lastHeard > 2000 &&
          (worst < 0 || info_[size_t(w)].lastHeard < info_[size_t(worst)].lastHeard))
        worst = w;
    if (worst > 0)
      fatal(who(worst) + " stopped responding (killed, or its node or link failed; MPI: " + what + ") while " +
            info_[size_t(worst)].doing);
    if (peer > 0) fatal(who(peer) + " is unreachable (MPI: " + what + ") while " + info_[size_t(peer)].doing);
    fatal("MPI reported a failure (" + what + "); " + suspect());
  }

  // When MPI cannot say which rank failed: the one silent the longest.
  std::string suspect() const {
    int worst = -1;
    for (int w = 1; w <= W_; ++w)
      if (worst < 0 || info_[size_t(w)].lastHeard < info_[size_t(worst)].lastHeard) worst = w;
    if (worst < 0) return "no worker";
    char b[64];
    std::snprintf(b, sizeof b, " was silent the longest (%.1f s)", (c_.now() - info_[size_t(worst)].lastHeard) / 1000);
    return who(worst) + b + ", while " + info_[size_t(worst)].doing;
  }

  void pump() {
    if (peerFailureSignalled() && !diagnosing_) linkFailed(-1, "mpiexec reported a failed process");
    link_.progress();
    Header h;
    int from = 0;
    if (link_.probe(kTagError, MPI_ANY_SOURCE, &h, &from)) {
      Bytes msg = link_.receive(from, kTagError, h, nullptr);
      fatal(who(from) + " failed while " + info_[size_t(from)].doing + ": " + std::string(msg.begin(), msg.end()));
    }
    while (link_.probe(kTagBeat, MPI_ANY_SOURCE, &h, &from)) info_[size_t(from)].lastHeard = c_.now();
    const double t = c_.now();
    if (t - lastBeat_ > 1000 && !stopping_) {
      for (int w = 1; w <= W_; ++w) {
        // Only to ranks heard from lately: a send to a dead peer can block inside MPI for seconds.
        if (t > graceUntil_ && t - info_[size_t(w)].lastHeard > 2500) continue;
        Header b;
        b.kind = kBeat;
        link_.send(w, kTagBeat, b);
      }
      lastBeat_ = t;
    }
    if (t > graceUntil_) {
      // The rank silent the longest is the one that failed first (a rank blocked on a dead peer
      // inside MPI goes silent later); the others silent too are named after it.
      int worst = -1;
      std::string others;
      for (int w = 1; w <= W_; ++w)
        if (t - info_[size_t(w)].lastHeard > c_.opt.heartbeatTimeout * 1000) {
          if (worst < 0 || info_[size_t(w)].lastHeard < info_[size_t(worst)].lastHeard) worst = w;
        }
      if (worst > 0) {
        for (int w = 1; w <= W_; ++w)
          if (w != worst && t - info_[size_t(w)].lastHeard > 2000) others += " " + std::to_string(w);
        fatal(who(worst) + " stopped responding: nothing from it for " + std::to_string(int((t - info_[size_t(worst)].lastHeard) / 1000)) +
              " s (killed, hung, or its node or link failed) while " + info_[size_t(worst)].doing +
              (others.empty() ? "" : "; silent since then too: rank" + others));
      }
    }
  }

  template <typename F>
  auto runPumping(F f) -> decltype(f()) {
    auto fut = std::async(std::launch::async, f);
    while (fut.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
    return fut.get();
  }

  // A level's shading (V2: the master's DS+IR job), pumping meanwhile: the workers keep being heard.
  void wait(std::future<void>& job) override {
    while (job.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
    try {
      job.get();
    } catch (const std::exception& e) {
      fatal(std::string("rank 0 (the master) failed in DS+IR of level ") + std::to_string(jobLevel_) + ": " + e.what());
    }
  }

  // Receives the next message on kTagUp from any worker.
  void nextUp(Header* h, int* from, Bytes* payload) {
    while (!link_.probe(kTagUp, MPI_ANY_SOURCE, h, from)) {
      pump();
      nap();
    }
    info_[size_t(*from)].lastHeard = c_.now();
    *payload = link_.receive(*from, kTagUp, *h, [&] { pump(); });
    info_[size_t(*from)].lastHeard = c_.now();
  }

  void waitReady() {
    int ready = 0;
    while (ready < W_) {
      Header h;
      int from = 0;
      Bytes p;
      nextUp(&h, &from, &p);
      if (h.kind != kReady) fatal("unexpected message from " + who(from) + " during setup");
      json id = json::parse(std::string(p.begin(), p.end()));
      WorkerInfo& w = info_[size_t(from)];
      w.pid = id.value("pid", 0);
      w.host = id.value("host", std::string("?"));
      w.threads = id.value("threads", 0);
      w.doing = "idle";
      if (id.value("vertices", uint64_t(0)) != nv_ || id.value("fingerprint", uint64_t(0)) != c_.fingerprint)
        fatal(who(from) + " loaded a different scene or options (check that every node sees the same mesh file)");
      waiting_.push_back(from);
      ++ready;
    }
    std::sort(waiting_.begin(), waiting_.end());
    std::string ranks;
    for (int r = 0; r < c_.size; ++r)
      ranks += (r ? ", " : "") + std::to_string(r) + ": pid " + std::to_string(r ? info_[size_t(r)].pid : c_.pid) + "@" +
               (r ? info_[size_t(r)].host : c_.host);
    // Always (also with --quiet), on stderr: a launcher that kills the job when a rank dies
    // (mpiexec without -disable-auto-cleanup) names the dead process by PID only; this maps it.
    {
      std::lock_guard<std::mutex> g(printLock_);
      std::fprintf(stderr, "pprt-cluster: ranks %s\n", ranks.c_str());
      std::fflush(stderr);
    }
    log("pprt-cluster: %d ranks, %d thread%s per rank, device %s\n", c_.size, c_.threads, c_.threads == 1 ? "" : "s",
        dev_->name().c_str());
  }

  // ---- tasks ---------------------------------------------------------------------------------
  struct Task {
    Header h;
    Bytes payload;
  };

  // Hands the plan's tasks out on demand (a worker gets the next one when it returns a result) and
  // hands each result to onResult. Workers left without a task wait for the next pass.
  void runPass(PassStat& stat, const std::vector<Range>& plan, uint64_t seed, const std::function<Task(size_t)>& make,
               const std::function<void(size_t, int, const Header&, Bytes&)>& onResult, const char* what) {
    const std::vector<size_t> order = taskOrder(plan.size(), seed);
    std::vector<long> busy(size_t(c_.size), -1);
    std::vector<double> sentAt(plan.size(), 0);
    size_t next = 0, done = 0;
    stat.startMs = c_.now();
    auto assign = [&](int w) {
      if (next >= plan.size()) {
        waiting_.push_back(w);
        info_[size_t(w)].doing = "idle";
        return;
      }
      size_t i = order[next++];
      Task t = make(i);
      t.h.task = i;
      busy[size_t(w)] = long(i);
      sentAt[i] = c_.now();
      info_[size_t(w)].doing = std::string(what) + " [" + std::to_string(plan[i].begin) + ", " +
                               std::to_string(plan[i].end) + ") of level " + std::to_string(t.h.level);
      link_.send(w, kTagDown, t.h, std::move(t.payload));
    };
    std::vector<int> idle;
    idle.swap(waiting_);
    for (int w : idle) assign(w);
    while (done < plan.size()) {
      Header h;
      int from = 0;
      Bytes p;
      nextUp(&h, &from, &p);
      if (h.kind != kResult || busy[size_t(from)] != long(h.task))
        fatal("unexpected message (kind " + std::to_string(h.kind) + ") from " + who(from));
      busy[size_t(from)] = -1;
      const double rtt = c_.now() - sentAt[h.task];
      std::string doing = info_[size_t(from)].doing;
      assign(from);  // the next task goes out before this result is joined
      try {
        onResult(size_t(h.task), from, h, p);
      } catch (const std::exception& e) {
        fatal(who(from) + " sent a bad result for " + doing + ": " + e.what());
      }
      meter_.overheadMs += std::max(0.0, rtt - h.x - h.y);
      meter_.tasks += 1;
      stat.computeMs += h.x + h.y;
      stat.decompressMs += h.w;
      stat.decompressRaw += h.w > 0 ? double(pendingBcastRaw_) : 0.0;  // each worker decompressed all of it
      ++stat.tasks;
      ++done;
    }
    stat.endMs = c_.now();
    if (stat.decompressMs > 0) compressSamples_.push_back({stat.decompressRaw, 0, stat.decompressMs});
    pendingBcastRaw_ = 0;
  }

  // Every worker must be waiting. what: kBcastA / kBcastT / kBcastCalib.
  BcastStats broadcast(int level, int bounce, uint32_t what, Bytes& data, Bytes ctrl, bool compress) {
    if (int(waiting_.size()) != W_) fatal("internal: broadcast while workers are busy");
    const double start = c_.now();
    for (int w : waiting_) {
      Header h;
      h.kind = kBcast;
      h.level = uint32_t(level);
      h.bounce = uint32_t(bounce);
      h.task = what;
      h.a = data.size();
      h.b = c_.opt.blockBytes;
      h.flags = compress ? uint32_t(kCompress) : 0u;
      link_.send(w, kTagDown, h, ctrl);
      info_[size_t(w)].doing = "receiving a broadcast";
    }
    if (compress && what != kBcastCalib) pendingBcastRaw_ += data.size();
    BcastStats st;
    try {
      st = broadcastBlocks(c_.bcast, 0, data, data.size(), compress, c_.opt.blockBytes, [&] { pump(); });
    } catch (const std::exception& e) {
      fatal(std::string(e.what()) + "; " + suspect());
    }
    c_.interval(level, "bcast", bounce, start, c_.now());
    return st;
  }

  // ---- calibration and resume ----------------------------------------------------------------
  void calibrate() {
    // Broadcast bandwidth: 16 MiB that zlib cannot shrink, sent raw. Gather bandwidth: 16 MiB from rank 1.
    const size_t n = size_t(16) << 20;
    Bytes data(n);
    uint64_t x = 88172645463325252ull;
    for (size_t i = 0; i < n; ++i) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;
      data[i] = uint8_t(x);
    }
    BcastStats st = broadcast(-1, 0, kBcastCalib, data, {}, false);
    costs_.bcastBytesPerMs = double(st.sentBytes) / std::max(1e-3, st.wallMs);
    std::vector<int> idle;
    idle.swap(waiting_);
    Header h;
    h.kind = kCalib;
    h.a = n;
    const double t0 = c_.now();
    link_.send(1, kTagDown, h);
    for (int w : idle)
      if (w != 1) waiting_.push_back(w);
    Header r;
    int from = 0;
    Bytes p;
    nextUp(&r, &from, &p);
    if (from != 1 || r.kind != kResult || p.size() != n) fatal("calibration: unexpected reply from " + who(from));
    costs_.p2pBytesPerMs = double(n) / std::max(1e-3, c_.now() - t0);
    waiting_.push_back(1);
    std::sort(waiting_.begin(), waiting_.end());
    costs_.compress = c_.opt.compress == 1;
    costs_.compressAuto = c_.opt.compress < 0;
  }

  // Whether to zlib a broadcast of this kind (0 A, 1 T0, 2 T_b): as --compress says, or in auto
  // mode the faster by the broadcast model, from the calibrated bandwidth and zlib's speed and ratio
  // on a sample of the first such broadcast (then kept for the run: the data's kind decides).
  bool compressBroadcast(const Bytes& data, int kind) {
    if (c_.opt.compress >= 0) return c_.opt.compress == 1;
    if (autoCompress_[kind] >= 0) return autoCompress_[kind] == 1;
    if (data.size() < (size_t(64) << 10)) return false;  // too small to matter: decide on a later one
    const size_t n = std::min(data.size(), size_t(256) << 10);
    Timer t;
    Block b = encodeBlock(data.data(), n, true);
    const double cms = t.ms();
    std::vector<uint8_t> back(n);
    Timer d;
    decodeBlock(b.payload.data(), b.payload.size(), b.compressed != 0, back.data(), n);
    compressSamples_.push_back({double(n), cms, d.ms()});
    const double ratio = double(n) / double(std::max<size_t>(1, b.payload.size()));
    Costs k = currentCosts();
    k.compressAuto = false;
    k.compress = true;
    const double with = broadcastMs(double(data.size()), ratio, k, setup());
    k.compress = false;
    const double without = broadcastMs(double(data.size()), 1, k, setup());
    autoCompress_[kind] = with < without ? 1 : 0;
    static const char* names[] = {"A", "T0", "T_b"};
    log("broadcast: %s %s zlib (model for %.1f MB: %.0f ms with, ratio %.2f at %.0f MB/s, %.0f ms without, link %.0f MB/s)\n",
        names[kind], with < without ? "with" : "without", double(data.size()) / 1e6, with, ratio, k.compressBytesPerMs / 1e3,
        without, k.bcastBytesPerMs / 1e3);
    return autoCompress_[kind] == 1;
  }

  // PoCL compiles each kernel's work-group function on its first launch (~0.1 s each): done once here
  // through shadeVisibility on a 64-vertex piece of the scene, so level 0 is not charged for it.
  void warmUpKernels() {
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
  void calibrateDevice() {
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

  std::string fingerprintText() const { return std::to_string(c_.fingerprint); }

  bool validLevelFile(const std::string& path, int level) const {
    try {
      TransportFile f = readTransportFile(path);
      if (f.vertexCount != nv_ || f.level != uint32_t(level) || f.cellCount != uint32_t(cellCount(level)) ||
          f.channels != c_.channels)
        return false;
      json j = json::parse(f.report);
      return j.value("cluster_fingerprint", std::string()) == fingerprintText();
    } catch (const std::exception&) {
      return false;
    }
  }

  int resumeLevel() {
    if (!c_.opt.resume) return 0;
    int first = 0;
    while (first <= c_.opt.maxLevel && validLevelFile(levelPath(c_.opt.output, first), first)) ++first;
    if (first > 0) {
      resumedFrom_ = first - 1;
      log("resume: levels 0..%d found intact in %s; continuing at level %d (its rays traced afresh)\n", first - 1,
          levelPath(c_.opt.output, first - 1).c_str(), first);
      if (first > c_.opt.maxLevel && !validLevelFile(c_.opt.output, c_.opt.maxLevel)) {
        TransportFile f = readTransportFile(levelPath(c_.opt.output, c_.opt.maxLevel));
        writeTransportFile(c_.opt.output, f);
      }
    } else {
      log("resume: no intact level file matching this scene and options; starting at level 0\n");
    }
    return first;
  }

  // ---- levels --------------------------------------------------------------------------------
  BakeOptions bakeOptions(int level) const {
    BakeOptions o = c_.bake;
    o.level = level;
    return o;
  }

  LevelShape shapeOf(const Visibility& vis, const LevelReport& rep, double visBytes) const {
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
    (void)rep;
    return s;
  }

  // V2's chunk-bounces are not observable from shadeVisibility: the bounce at which the level's
  // energy first drops below the threshold stands for every chunk's adaptive stop.
  void estimateBounces(LevelShape& s, const LevelReport& rep) const {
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

  Costs currentCosts() {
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
  double contention() const {
    return std::min(1.0, double(hardwareThreads()) / double(std::max(1, c_.localRanks * c_.threads)));
  }

  Setup setup() const {
    Setup s;
    s.workers = W_;
    s.masterSpeed = 1;  // every rank has the same thread budget here
    s.blockBytes = double(c_.opt.blockBytes);
    s.pipelined = c_.localRanks * c_.threads <= hardwareThreads();
    return s;
  }

  // zlib ratios and speeds on this run's data where no V1 broadcast measured them: A, a DS
  // transport (host formula from I's mask, as T0 is before bounce 1) and a bounce chunk (the last
  // published transport on A's rows, zeros elsewhere, as T_b is). No device: the master's device
  // may be busy with the previous level's IR.
  void sampleCompression(const Visibility& vis, const std::vector<float>& T) {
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
  void fillBounces(LevelShape& s) const {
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

  size_t addRun(const LevelRun& run) {
    std::lock_guard<std::mutex> g(pubLock_);
    levelRuns_.push_back(run);
    return levelRuns_.size() - 1;
  }

  // The master's DS+IR+publication time of the previous level, still running as this level starts (V2).
  double previousMasterMs() {
    std::lock_guard<std::mutex> g(pubLock_);
    if (levelRuns_.empty() || levelRuns_.back().mode != "V2") return 0;
    LevelShape s = levelRuns_.back().shape;
    fillBounces(s);
    Costs k = currentCosts();
    Prediction p = predictV2(s, k, setup(), 0);
    return p.irMs + p.publishMs;
  }

  // Before the last level: both modes' times from the earlier levels (sparsity of I, costs).
  void forecast(LevelRun& run, const Visibility* parent) {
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
    sampleCompression(*parent, lastTransport());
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
  std::string decide(LevelRun& run, const Visibility& vis) {
    LevelShape s = run.shape;
    fillBounces(s);
    sampleCompression(vis, lastTransport());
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

  std::vector<float> lastTransport() {
    std::lock_guard<std::mutex> g(pubLock_);
    return lastT_;
  }

  // Levels first..R through the level scheduler (progressive/scheduler.h), this class its backend:
  // each level traced in a distributed pass, then shaded in V1's passes or by V2's job on the
  // master's device (while the workers trace the next level), published by the writer thread.
  void levels(int first) {
    LevelPlan plan;
    plan.first = first;
    plan.last = c_.opt.maxLevel;
    runLevels(*this, plan);
    waitWriter();
    afterRun();
  }

  // The trace pass: vertex ranges, the parent level's rows with each for ray reuse.
  std::shared_ptr<Visibility> trace(int r, const Visibility* parent) override {
    const int R = c_.opt.maxLevel;
    LevelRun& run = tracedRun_;
    run = LevelRun();
    run.level = r;
    run.startMs = c_.now();
    if (r == R) forecast(run, parent);

    PassStat tp;
    tp.name = "trace";
    tp.level = r;
    std::vector<VisPart> parts;
    double visBytes = 0;
    PartitionRule rule{c_.opt.taskFactor, c_.opt.taskMin, 64};
    std::vector<Range> plan = planTasks(nv_, W_, rule);
    parts.reserve(plan.size());
    const bool withParent = parent && c_.bake.reuseRays;
    runPass(
        tp, plan, c_.opt.shuffleSeed ? c_.opt.shuffleSeed + uint64_t(r) : 0,
        [&](size_t i) {
          Task t;
          t.h.kind = kTrace;
          t.h.level = uint32_t(r);
          t.h.a = plan[i].begin;
          t.h.b = plan[i].end;
          t.h.flags = withParent ? uint32_t(kWithParent) : 0u;
          if (withParent) {
            ByteWriter w;
            writeParentRows(w, *parent, plan[i].begin, plan[i].end);
            t.payload = w.take();
          }
          return t;
        },
        [&](size_t i, int, const Header& h, Bytes& p) {
          ByteReader rd(p, "trace result");
          VisPart part = readPart(rd);
          if (part.begin != plan[i].begin || part.end != plan[i].end) fail(PPRT_ERROR_INVALID_ARGUMENT, "wrong range");
          visBytes += double(p.size());
          {
            std::lock_guard<std::mutex> g(fitLock_);
            fitTrace_.add(double(part.end - part.begin) * double(cellCount(r)), h.z, h.x);
          }
          parts.push_back(std::move(part));
        },
        "tracing");
    const double asmStart = c_.now();
    auto vis = std::make_shared<Visibility>(runPumping([&] { return assembleVisibility(parts, nv_, r); }));
    c_.interval(r, "assemble", 0, asmStart, c_.now());
    run.traceEndMs = c_.now();
    run.rep = levelReportOf(*vis, c_.channels, c_.bake.adaptive ? c_.bake.threshold : 0.0);
    run.rep.traceMs = tp.endMs - tp.startMs;
    run.passes.push_back(tp);
    run.shape = shapeOf(*vis, run.rep, visBytes);
    return vis;
  }

  // The level traced last (tracedRun_) is shaded: in V1's passes here, or by V2's job on the
  // master's device, which the scheduler waits for (wait) after the next level's trace.
  std::future<void> shade(int r, const std::shared_ptr<Visibility>& vis) override {
    const int R = c_.opt.maxLevel;
    LevelRun run = std::move(tracedRun_);
    std::string mode = c_.opt.mode == "v1" ? "V1" : "V2";
    if (r == R) mode = decide(run, *vis);
    run.mode = mode;
    const size_t idx = addRun(run);
    if (mode == "V2") {
      // V2: DS + IR of this level on the master's device while the workers trace the next level.
      jobLevel_ = r;
      return std::async(std::launch::async, [this, vis, r, idx] {
        const double s = c_.now();
        LevelReport rep;
        {
          std::lock_guard<std::mutex> g(pubLock_);
          rep = levelRuns_[idx].rep;
        }
        std::shared_ptr<Transport> t = shadeVisibility(dev_, *c_.scene, *vis, bakeOptions(r), c_.channels, rep, {});
        c_.interval(r, "master-ir", 0, s, c_.now());
        std::vector<float> host(t->floatCount());
        t->read(host.data());
        {
          std::lock_guard<std::mutex> g(pubLock_);
          LevelRun& L = levelRuns_[idx];
          L.rep = rep;
          L.masterMs = c_.now() - s;
          estimateBounces(L.shape, rep);
          // Before the last level the workers trace the next level meanwhile; where ranks share
          // cores that slows this job down: the fit keeps the time it would take alone.
          const double share = r < c_.opt.maxLevel ? contention() : 1.0;
          std::lock_guard<std::mutex> f(fitLock_);
          fitDs_.add(1, double(nv_) * double(vis->cells), rep.dsMs * share);
          if (!rep.irSkipped && L.shape.chunkBounces > 0)
            fitIrMaster_.add(L.shape.chunkBounces, L.shape.nnz * c_.channels * L.shape.chunkBounces, rep.irMs * share);
        }
        publish(idx, std::move(host), t);
      });
    }
    std::vector<float> T0 = dsPass(idx, *vis);
    std::vector<float> T = v1Ir(idx, *vis, std::move(T0));
    publish(idx, std::move(T), nullptr);
    std::promise<void> done;
    done.set_value();
    return done.get_future();
  }

  // V1's DS pass: vertex ranges with their masks and horizon lists; DS rows back into T0.
  std::vector<float> dsPass(size_t idx, const Visibility& vis) {
    const int r = vis.level;
    const uint32_t cells = uint32_t(vis.cells);
    std::vector<float> T0(size_t(c_.channels) * nv_ * cells, 0.0f);
    PassStat ps;
    ps.name = "ds";
    ps.level = r;
    PartitionRule rule{c_.opt.taskFactor, c_.opt.taskMin, 64};
    std::vector<Range> plan = planTasks(nv_, W_, rule);
    double dsMs = 0;
    runPass(
        ps, plan, c_.opt.shuffleSeed ? c_.opt.shuffleSeed * 7 + uint64_t(r) : 0,
        [&](size_t i) {
          Task t;
          t.h.kind = kDs;
          t.h.level = uint32_t(r);
          t.h.a = plan[i].begin;
          t.h.b = plan[i].end;
          VisPart p;
          p.begin = plan[i].begin;
          p.end = plan[i].end;
          p.wordsPerRow = vis.wordsPerRow;
          const size_t n = size_t(p.end - p.begin);
          p.entryCount.assign(n, 0);
          p.straddleCount.resize(n);
          for (size_t k = 0; k < n; ++k)
            p.straddleCount[k] = vis.straddleStart[p.begin + k + 1] - vis.straddleStart[p.begin + k];
          p.straddleCells.assign(vis.straddleCells.begin() + vis.straddleStart[p.begin],
                                 vis.straddleCells.begin() + vis.straddleStart[p.end]);
          p.mask.assign(vis.occludedMask.begin() + long(p.begin * vis.wordsPerRow),
                        vis.occludedMask.begin() + long(p.end * vis.wordsPerRow));
          ByteWriter w;
          writePart(w, p);
          t.payload = w.take();
          return t;
        },
        [&](size_t i, int, const Header& h, Bytes& p) {
          ByteReader rd(p, "DS result");
          std::vector<float> rows = rd.getVec<float>();
          const size_t n = plan[i].size();
          if (rows.size() != size_t(c_.channels) * n * cells) fail(PPRT_ERROR_INVALID_ARGUMENT, "DS rows of the wrong size");
          for (uint32_t ch = 0; ch < c_.channels; ++ch)
            std::copy(rows.begin() + long(size_t(ch) * n * cells), rows.begin() + long(size_t(ch + 1) * n * cells),
                      T0.begin() + long((size_t(ch) * nv_ + plan[i].begin) * cells));
          {
            std::lock_guard<std::mutex> g(fitLock_);
            fitDs_.add(1, double(n) * cells, h.y);
          }
          dsMs += h.y;
        },
        "computing DS rows");
    std::lock_guard<std::mutex> g(pubLock_);
    levelRuns_[idx].passes.push_back(ps);
    levelRuns_[idx].rep.dsMs = dsMs;
    return T0;
  }

  // ---- V1: IR bounces on the workers -----------------------------------------------------------
  std::vector<float> v1Ir(size_t idx, const Visibility& vis, std::vector<float> T) {
    LevelRun& run = levelRuns_[idx];
    LevelReport& rep = run.rep;
    const int level = vis.level;
    const uint32_t cells = uint32_t(vis.cells), ch = c_.channels, nvU = uint32_t(nv_);
    const SparseRows& A = vis.A;
    const double irStart = c_.now();
    rep.irRows = int64_t(A.rows());
    rep.nnz = int64_t(A.nnz());
    rep.nnzBeforeMerge = A.nnzBeforeMerge;
    const bool runIr = c_.bake.bounces > 0 && (A.nnz() > 0 || !c_.bake.skipUnoccluded);
    run.shape.chunkBounces = 0;
    run.shape.activePerBounce.clear();
    if (!runIr || A.rows() == 0) {
      rep.irSkipped = true;
      rep.bouncesRun = 0;
      rep.irMs = c_.now() - irStart;
      return T;
    }
    // I after DS, in the form IR reads: the merged operator A.
    {
      ByteWriter w;
      w.putVec(A.rowVertex);
      w.putVec(A.rowPtr);
      w.putVec(A.cols);
      w.putVec(A.vals);
      Bytes data = w.take();
      PassStat ps;
      ps.name = "bcast A";
      ps.level = level;
      ps.startMs = c_.now();
      const bool zlib = compressBroadcast(data, 0);
      ps.bcast = broadcast(level, 0, kBcastA, data, {}, zlib);
      ps.endMs = c_.now();
      noteBcast(ps.bcast, 0, zlib);
      run.passes.push_back(ps);
    }
    const size_t chunkFloats = size_t(ch) * nv_ * kIrWidth;
    const size_t rows = A.rows();
    PartitionRule rule{c_.opt.taskFactor, std::max<uint64_t>(c_.opt.taskMin, 256), 1};
    const std::vector<Range> plan = planTasks(rows, W_, rule);
    auto oneBounce = [&](int b, const std::vector<uint32_t>& activeIds, const std::vector<float>& prev,
                         const std::vector<uint32_t>& widths, std::vector<float>& energy, std::vector<float>& next) {
      // T_{b-1} of the running chunks to every worker, only the columns that carry data: a chunk
      // narrower than 64 cells is zero past its width (levels 0, 1), except runBake's stale columns
      // of a partial chunk after a full one (firstBounceChunk), which are sent.
      std::vector<uint32_t> packed;
      for (size_t c = 0; c < widths.size(); ++c)
        packed.push_back(widths[c] == uint32_t(kIrWidth) || activeIds[c] == 0 ? widths[c] : uint32_t(kIrWidth));
      ByteWriter cw;
      cw.putVec(widths);
      cw.putVec(packed);
      Bytes data = packChunks(prev, packed, size_t(ch) * nv_);
      PassStat bs;
      bs.name = "bcast T" + std::to_string(b - 1);
      bs.level = level;
      bs.bounce = b;
      bs.startMs = c_.now();
      const bool zlib = compressBroadcast(data, b == 1 ? 1 : 2);
      bs.bcast = broadcast(level, b, kBcastT, data, cw.take(), zlib);
      bs.endMs = c_.now();
      noteBcast(bs.bcast, b == 1 ? 1 : 2, zlib);
      run.passes.push_back(bs);
      data = Bytes();
      // IR pass: row ranges of A on demand.
      const size_t na = widths.size();
      PassStat ip;
      ip.name = "ir" + std::to_string(b);
      ip.level = level;
      ip.bounce = b;
      runPass(
          ip, plan, c_.opt.shuffleSeed ? c_.opt.shuffleSeed * 31 + uint64_t(b) : 0,
          [&](size_t i) {
            Task t;
            t.h.kind = kIr;
            t.h.level = uint32_t(level);
            t.h.bounce = uint32_t(b);
            t.h.a = plan[i].begin;
            t.h.b = plan[i].end;
            return t;
          },
          [&](size_t i, int, const Header& h, Bytes& p) {
            ByteReader rd(p, "IR result");
            std::vector<float> e = rd.getVec<float>(), vals = rd.getVec<float>();
            const size_t r0 = plan[i].begin, n = plan[i].size();
            if (e.size() != na * ch * n || vals.size() != na * ch * n * kIrWidth)
              fail(PPRT_ERROR_INVALID_ARGUMENT, "IR rows of the wrong size");
            for (size_t c = 0; c < na; ++c)
              for (uint32_t cc = 0; cc < ch; ++cc) {
                std::copy(e.begin() + long((c * ch + cc) * n), e.begin() + long((c * ch + cc + 1) * n),
                          energy.begin() + long((c * ch + cc) * rows + r0));
                for (size_t k = 0; k < n; ++k) {
                  const uint32_t v = A.rowVertex[r0 + k];
                  std::memcpy(next.data() + c * chunkFloats + (size_t(cc) * nv_ + v) * kIrWidth,
                              vals.data() + ((c * ch + cc) * n + k) * kIrWidth, kIrWidth * sizeof(float));
                }
              }
            {
              std::lock_guard<std::mutex> g(fitLock_);
              fitIrWorker_.add(double(na), double(A.rowPtr[plan[i].end] - A.rowPtr[plan[i].begin]) * ch * double(na), h.x);
            }
          },
          "IR rows");
      run.passes.push_back(ip);
    };
    bounceMajorIr(A, ch, nvU, cells, c_.bake, T, rep, run.shape.activePerBounce, oneBounce);
    run.shape.chunkBounces = 0;
    for (double x : run.shape.activePerBounce) run.shape.chunkBounces += x;
    rep.irMs = c_.now() - irStart;
    return T;
  }

  void noteBcast(const BcastStats& st, int what, bool compressed) {
    if (st.rawBytes < 4096) return;
    double ratio = double(st.rawBytes) / double(std::max<uint64_t>(1, st.sentBytes));
    if (!compressed) return;
    if (what == 0) costs_.ratioA = ratio, haveBcastA_ = true;
    if (what == 1) costs_.ratioT0 = ratio, haveBcastT0_ = true;
    if (what == 2) costs_.ratioTb = ratio, haveBcastTb_ = true;
    if (st.compressMs > 0) compressSamples_.push_back({double(st.rawBytes), st.compressMs, 0});
  }

  // ---- publication ---------------------------------------------------------------------------
  // The level's transport is complete on the master (the paper's publication instant, Table 2):
  // record it, then write it in a writer thread (level order), so disk time never holds the master's
  // next IR back. The file is written atomically; the last level's is copied to the output name.
  void publish(size_t idx, std::vector<float> T, std::shared_ptr<Transport> onDevice) {
    const double ready = c_.now();
    LevelRun snapshot;
    {
      std::lock_guard<std::mutex> g(pubLock_);
      LevelRun& L = levelRuns_[idx];
      L.readyMs = ready;
      L.rep.publishedMs = ready;
      L.rep.transportBytes = int64_t(T.size() * sizeof(float));
      L.rep.peakRssBytes = peakRssBytes();
      pubs_.push_back({L.level, int(cellCount(L.level)), L.mode, ready});
      lastT_ = T;
      snapshot = L;
    }
    const int r = snapshot.level;
    log("level %d (%d cells) ready at %.1f ms [%s]: %lld rays traced, %lld reused, %d bounces -> %s\n", r,
        int(cellCount(r)), ready, snapshot.mode.c_str(), (long long)snapshot.rep.raysTraced,
        (long long)snapshot.rep.raysReused, snapshot.rep.bouncesRun, levelPath(c_.opt.output, r).c_str());
    std::lock_guard<std::mutex> g(writerLock_);  // publish runs on the V2 job's thread too
    std::shared_future<void> before = writer_;
    writer_ = std::async(std::launch::async, [this, idx, snapshot, T = std::move(T), onDevice, before]() {
                if (before.valid()) before.get();
                writeLevel(idx, snapshot, T, onDevice.get());
              }).share();
  }

  void writeLevel(size_t idx, const LevelRun& snapshot, const std::vector<float>& T, Transport* onDevice) {
    const double s = c_.now();
    const int r = snapshot.level;
    json j = levelJson(snapshot);
    j["cluster_fingerprint"] = fingerprintText();
    TransportFile f = transportFileOf(c_.scene->positions, c_.scene->normals, c_.scene->triangles, uint32_t(r),
                                      c_.channels, uint32_t(snapshot.rep.bouncesRun), j.dump(2));
    f.transportView = T.data();  // written from the level's floats, not a copy of them
    f.transportViewCount = T.size();
    const std::string path = levelPath(c_.opt.output, r);
    writeTransportFile(path, f);
    if (r == c_.opt.maxLevel) {
      // The output is the last level's file: copied, not compressed a second time.
      writeAtomically(c_.opt.output, [&](const std::string& tmp) {
        std::ifstream in(path, std::ios::binary);
        std::ofstream out(tmp, std::ios::binary);
        out << in.rdbuf();
        out.flush();
        if (!in || !out) fail(PPRT_ERROR_IO, "cannot copy " + path + " to " + c_.opt.output);
      });
    }
    const double written = c_.now();
    c_.interval(r, "publish", 0, s, written);
    if (!envLevels_.empty()) {
      std::unique_ptr<Transport> own;
      if (!onDevice) {
        own = std::make_unique<Transport>(dev_, uint32_t(nv_), uint32_t(r), c_.channels);
        own->write(T.data());
        onDevice = own.get();
      }
      std::vector<float> rgb = relightHost(*onDevice, envLevels_[size_t(r)]);
      writeRadiancePly(levelPath(c_.opt.radianceOut, r), c_.scene->positions, c_.scene->normals, c_.scene->triangles, rgb);
    }
    {
      std::lock_guard<std::mutex> g(pubLock_);
      levelRuns_[idx].publishedMs = written;
      writtenLevel_ = std::max(writtenLevel_, r);
    }
    {
      std::lock_guard<std::mutex> g(fitLock_);
      fitPublish_.add(1, double(T.size()) * 4, written - s);
    }
  }

  std::shared_future<void> currentWriter() {
    std::lock_guard<std::mutex> g(writerLock_);
    return writer_;
  }

  void waitWriter() {
    std::shared_future<void> w = currentWriter();
    if (!w.valid()) return;
    while (w.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
    try {
      w.get();
    } catch (const std::exception& e) {
      fatal(std::string("rank 0 (the master) could not write a level: ") + e.what());
    }
  }

  json levelJson(const LevelRun& L) const {
    // The single-node bake's keys, then what only a cluster level has.
    json j = levelReportJson(L.rep);
    j["mode"] = L.mode;
    j["chunk_bounces"] = L.shape.chunkBounces;
    j["start_ms"] = L.startMs;
    j["trace_end_ms"] = L.traceEndMs;
    j["ready_ms"] = L.readyMs;
    j["written_ms"] = L.publishedMs;
    j["level_ms"] = L.readyMs - L.startMs;
    j["master_ds_ir_ms"] = L.masterMs;
    j["vis_bytes"] = L.shape.visBytes;
    json passes = json::array();
    for (const PassStat& p : L.passes) {
      json q = {{"pass", p.name}, {"bounce", p.bounce}, {"tasks", p.tasks}, {"wall_ms", p.endMs - p.startMs},
                {"worker_compute_ms", p.computeMs}};
      if (p.tasks > 0) {
        double wall = (p.endMs - p.startMs) * W_;
        q["compute_to_communication"] = wall > p.computeMs ? p.computeMs / (wall - p.computeMs) : 1e9;
      }
      if (p.bcast.rawBytes > 0)
        q["bcast"] = {{"raw_bytes", p.bcast.rawBytes}, {"sent_bytes", p.bcast.sentBytes},
                      {"ratio", double(p.bcast.rawBytes) / double(std::max<uint64_t>(1, p.bcast.sentBytes))},
                      {"compress_ms", p.bcast.compressMs}, {"wall_ms", p.bcast.wallMs}, {"blocks", p.bcast.blocks}};
      if (p.decompressMs > 0) q["worker_decompress_ms"] = p.decompressMs;
      passes.push_back(q);
    }
    j["passes"] = passes;
    if (L.predicted || L.decided) {
      json m;
      if (L.predicted) {
        m["forecast_v1"] = L.v1.json();
        m["forecast_v2"] = L.v2.json();
        m["forecast_shape"] = {{"rays_traced", L.forecastShape.raysTraced}, {"occluded_cell_fraction", L.forecastShape.occludedFraction},
                               {"nnz", L.forecastShape.nnz}, {"chunk_bounces", L.forecastShape.chunkBounces}};
      }
      if (L.decided) {
        m["after_trace_v1"] = L.v1Rest.json();
        m["after_trace_v2"] = L.v2Rest.json();
        m["costs"] = L.costs.json();
        m["actual_after_trace_ms"] = L.readyMs - L.decideMs;
      }
      m["actual_total_ms"] = L.readyMs - L.startMs;
      j["model"] = m;
    }
    return j;
  }

  void afterRun() {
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

  // ---- the end -------------------------------------------------------------------------------
  void finish() {
    stopping_ = true;  // no heartbeats once workers stop listening (see runCluster's shutdown)
    for (int w : waiting_) {
      Header h;
      h.kind = kStop;
      link_.send(w, kTagDown, h);
    }
    std::vector<Interval> all;
    {
      std::lock_guard<std::mutex> g(c_.lock);
      all = c_.intervals;
    }
    for (int got = 0; got < W_; ++got) {
      Header h;
      int from = 0;
      Bytes p;
      nextUp(&h, &from, &p);
      if (h.kind != kTimeline) fatal("unexpected message from " + who(from) + " at the end");
      ByteReader rd(p, "timeline");
      uint64_t n = rd.get<uint64_t>();
      for (uint64_t i = 0; i < n; ++i) {
        Interval iv;
        iv.rank = from;
        iv.level = rd.get<int>();
        iv.bounce = rd.get<int>();
        iv.pass = rd.getString();
        iv.startMs = rd.get<double>();
        iv.endMs = rd.get<double>();
        all.push_back(iv);
      }
      info_[size_t(from)].doing = "finished";
      info_[size_t(from)].lastHeard = 1e300;  // done: no more heartbeats expected
    }
    std::sort(all.begin(), all.end(),
              [](const Interval& a, const Interval& b) { return a.rank != b.rank ? a.rank < b.rank : a.startMs < b.startMs; });
    const std::string prefix = c_.opt.timeline.empty() ? stripExtension(c_.opt.output) + ".timeline" : c_.opt.timeline;
    std::vector<Publication> pubs;
    {
      std::lock_guard<std::mutex> g(pubLock_);
      pubs = pubs_;
    }
    writeTimelineCsv(prefix + ".csv", all);
    writePublicationsCsv(prefix + ".levels.csv", pubs);
    std::string title = "pprt-cluster " + c_.opt.mode + ", " + std::to_string(c_.size) + " ranks, " +
                        std::to_string(nv_) + " vertices, levels " +
                        std::to_string(levelRuns_.empty() ? 0 : levelRuns_.front().level) + "-" +
                        std::to_string(c_.opt.maxLevel);
    drawTimelinePng(prefix + ".png", all, pubs, c_.size, title);
    json j;
    j["ranks"] = c_.size;
    j["threads_per_rank"] = c_.threads;
    j["ranks_on_master_node"] = c_.localRanks;
    j["vertices"] = nv_;
    j["triangles"] = c_.scene->triangleCount();
    j["channels"] = c_.channels;
    j["mode"] = c_.opt.mode;
    j["max_level"] = c_.opt.maxLevel;
    j["bounces"] = c_.bake.bounces;
    j["threshold"] = c_.bake.threshold;
    j["back_faces"] = backFaceRuleName(c_.bake.backFaces);
    j["compress"] = c_.opt.compress < 0 ? "auto" : c_.opt.compress ? "on" : "off";
    if (c_.opt.compress < 0) {
      json chosen;
      const char* names[] = {"A", "T0", "T_b"};
      for (int k = 0; k < 3; ++k)
        if (autoCompress_[k] >= 0) chosen[names[k]] = autoCompress_[k] == 1;
      j["compress_chosen"] = chosen;
    }
    j["setup_ms"] = setupMs_;
    j["resumed_from_level"] = resumedFrom_;
    j["calibration"] = {{"bcast_mb_per_s", costs_.bcastBytesPerMs / 1e3}, {"p2p_mb_per_s", costs_.p2pBytesPerMs / 1e3}};
    j["costs"] = currentCosts().json();
    json levels = json::array(), shapes = json::array();
    for (const LevelRun& L : levelRuns_) {
      levels.push_back(levelJson(L));
      LevelShape s = L.shape;
      if (L.mode == "V2") estimateBounces(s, L.rep);
      shapes.push_back({{"level", s.level}, {"vertices", s.vertices}, {"cells", s.cells}, {"channels", s.channels},
                        {"rays_traced", s.raysTraced}, {"rays_tested", s.raysTested},
                        {"occluded_fraction", s.occludedFraction}, {"rows_A", s.rowsA}, {"nnz", s.nnz},
                        {"chunks", s.chunks}, {"chunk_bounces", s.chunkBounces},
                        {"active_per_bounce", s.activePerBounce}, {"vis_bytes", s.visBytes}});
    }
    j["levels"] = levels;
    j["shapes"] = shapes;
    j["publications"] = json::array();
    for (const Publication& p : pubs) j["publications"].push_back({{"level", p.level}, {"mode", p.mode}, {"ms", p.ms}});
    const std::string reportPath = c_.opt.report.empty() ? stripExtension(c_.opt.output) + ".report.json" : c_.opt.report;
    writeAtomically(reportPath, [&](const std::string& tmp) {
      FILE* f = std::fopen(tmp.c_str(), "w");
      if (!f) fail(PPRT_ERROR_IO, "cannot write " + reportPath);
      std::string s = j.dump(2);
      std::fwrite(s.data(), 1, s.size(), f);
      if (std::fclose(f) != 0) fail(PPRT_ERROR_IO, "cannot write " + reportPath);
    });
    if (!c_.opt.quiet) {
      std::printf("level  directions  mode  ready (ms)\n");
      for (const Publication& p : pubs) std::printf("%5d  %10d  %4s  %14.1f\n", p.level, p.cells, p.mode.c_str(), p.ms);
      std::printf("timeline: %s.csv, %s.png; levels: %s.levels.csv; report: %s\nwrote %s\n", prefix.c_str(),
                  prefix.c_str(), prefix.c_str(), reportPath.c_str(), c_.opt.output.c_str());
      std::fflush(stdout);
    }
    link_.flush(30, nullptr);
  }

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
  bool diagnosing_ = false, stopping_ = false;
  std::mutex printLock_, pubLock_;
  LevelRun tracedRun_;  // the level trace() returned last, until shade() takes it
  std::shared_future<void> writer_;
  std::mutex writerLock_;
  int writtenLevel_ = -1;
  std::mutex fitLock_;
  uint64_t pendingBcastRaw_ = 0;
  int jobLevel_ = -1;
  std::deque<LevelRun> levelRuns_;  // deque: the V2 job holds an index while runs are added
  std::vector<Publication> pubs_;
  std::vector<float> lastT_;
  Meter meter_;
  Costs costs_;
  bool haveBcastA_ = false, haveBcastT0_ = false, haveBcastTb_ = false;
  int autoCompress_[3] = {-1, -1, -1};  // --compress auto: the choice per kind of broadcast, -1 = not yet
  std::vector<std::array<double, 3>> compressSamples_;
  Fit fitTrace_, fitDs_, fitIrMaster_, fitIrWorker_, fitPublish_;
};

}  // namespace

int runMaster(Context& c) {
  Master m(c);
  return m.run();
}

}  // namespace pprt::cluster
