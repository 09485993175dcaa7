// The master's levels: setup and resume, then each level as the level scheduler's backend
// (progressive/scheduler.h): the trace pass, V1's DS and IR passes or V2's job, publication.
#include "cluster/master.h"

namespace pprt::cluster {

using json = nlohmann::json;

int Master::run() {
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
  ckptFingerprint_ = checkpointFingerprint(*c_.scene, c_.bake.skipHorizon, c_.bake.backFaces);
  std::shared_ptr<Visibility> resumed;
  int first = resumeLevel(&resumed);
  if (first > c_.opt.maxLevel) {
    log("resume: every level 0..%d is already there; nothing to do\n", c_.opt.maxLevel);
    removeCheckpoints(c_.opt.output, c_.opt.maxLevel);
  } else {
    rssBeforeLevels_ = currentRssBytes();
    levels(first, std::move(resumed));
  }
  finish();
  return 0;
}

bool Master::validLevelFile(const std::string& path, int level) const {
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

int Master::resumeLevel(std::shared_ptr<Visibility>* resumed) {
  if (!c_.opt.resume) return 0;
  const int R = c_.opt.maxLevel;
  int intact = 0;  // level files 0..intact-1 are there, whole and of this scene and options
  while (intact <= R && validLevelFile(levelPath(c_.opt.output, intact), intact)) ++intact;
  if (intact > R) {
    // A complete run: every level is there (the output too, or copied here from the last level's).
    resumedFrom_ = R;
    if (!validLevelFile(c_.opt.output, R)) {
      TransportFile f = readTransportFile(levelPath(c_.opt.output, R));
      writeTransportFile(c_.opt.output, f);
    }
    return R + 1;
  }
  // The single node's scheme: after the newest intact checkpoint that matches the scene, reusing its
  // rays; it counts only where its level's file (and those before) are intact.
  Visibility v;
  const int r = readNewestCheckpoint(c_.opt.output, std::min(intact, R), ckptFingerprint_, *c_.scene, &v);
  if (r < 0) {
    log("resume: no intact checkpoint matching this scene and options; starting at level 0\n");
    return 0;
  }
  resumedFrom_ = r;
  *resumed = std::make_shared<Visibility>(std::move(v));
  log("resume: levels 0..%d found intact; continuing at level %d from %s (its rays reused)\n", r, r + 1,
      checkpointPath(c_.opt.output, r).c_str());
  return r + 1;
}

// Written once level r's file is: by whichever of this and writeLevel comes second.
void Master::checkpoint(int r, const std::shared_ptr<const Visibility>& vis) {
  std::lock_guard<std::mutex> g(ckptLock_);
  ckptPending_[r] = vis;
  int written;
  {
    std::lock_guard<std::mutex> p(pubLock_);
    written = writtenLevel_;
  }
  startCheckpointsLocked(written);
}

void Master::startCheckpointsLocked(int written) {
  while (!ckptPending_.empty() && ckptPending_.begin()->first <= written) {
    const int r = ckptPending_.begin()->first;
    std::shared_ptr<const Visibility> vis = std::move(ckptPending_.begin()->second);
    ckptPending_.erase(ckptPending_.begin());
    std::shared_future<void> before = ckptWrite_;
    const std::string path = checkpointPath(c_.opt.output, r);
    const uint64_t fingerprint = ckptFingerprint_;
    // Drops the rays and the previous write once done (see publish: std::async keeps its callable).
    ckptWrite_ = std::async(std::launch::async, [before, vis, path, fingerprint]() mutable {
                   if (before.valid()) before.wait();
                   before = std::shared_future<void>();
                   writeCheckpoint(path, *vis, fingerprint);
                   vis.reset();
                 }).share();
  }
}

void Master::waitCheckpoint() {
  std::shared_future<void> w;
  {
    std::lock_guard<std::mutex> g(ckptLock_);
    ckptPending_.clear();  // a level not written by now is not checkpointed
    w = ckptWrite_;
  }
  if (!w.valid()) return;
  while (w.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
  try {
    w.get();
  } catch (const std::exception& e) {
    fatal(std::string("rank 0 (the master) could not write a checkpoint: ") + e.what());
  }
}

BakeOptions Master::bakeOptions(int level) const {
  BakeOptions o = c_.bake;
  o.level = level;
  return o;
}

size_t Master::addRun(const LevelRun& run) {
  std::lock_guard<std::mutex> g(pubLock_);
  levelRuns_.push_back(run);
  return levelRuns_.size() - 1;
}

// Levels first..R through the level scheduler (progressive/scheduler.h), this class its backend:
// each level traced in a distributed pass, then shaded in V1's passes or by V2's job on the
// master's device (while the workers trace the next level), published by the writer thread.
void Master::levels(int first, std::shared_ptr<Visibility> resumed) {
  LevelPlan plan;
  plan.first = first;
  plan.last = c_.opt.maxLevel;
  plan.resumed = std::move(resumed);
  runLevels(*this, plan);
  waitWriter();
  // Complete: the checkpoints are no longer needed.
  waitCheckpoint();
  removeCheckpoints(c_.opt.output, c_.opt.maxLevel);
  afterRun();
}

// The trace pass: vertex ranges, the parent level's rows with each for ray reuse.
std::shared_ptr<Visibility> Master::trace(int r, const Visibility* parent) {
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
        VisPart part = readPart(rd, r < R);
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
  run.shape = shapeOf(*vis, visBytes);
  return vis;
}

// The level traced last (tracedRun_) is shaded: in V1's passes here, or by V2's job on the
// master's device, which the scheduler waits for (wait) after the next level's trace.
std::future<void> Master::shade(int r, const std::shared_ptr<Visibility>& vis) {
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
      // As runBake at its last level: the heap freed so far (the trace's parts and payloads, the
      // previous level's copies) goes back to the system before the largest allocations.
      if (r == c_.opt.maxLevel) releaseFreedMemory();
      std::shared_ptr<Transport> t = shadeVisibility(dev_, *c_.scene, *vis, bakeOptions(r), c_.channels, rep, {});
      c_.interval(r, "master-ir", 0, s, c_.now());
      // No host copy of the last level: the writer writes it from the mapped device buffer. A level
      // before it keeps one (a quarter of the next level or less) for the last level's model.
      std::shared_ptr<std::vector<float>> host;
      if (r < c_.opt.maxLevel) {
        host = std::make_shared<std::vector<float>>(t->floatCount());
        t->read(host->data());
      }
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
  if (r == R) releaseFreedMemory();  // see the V2 job
  std::vector<float> T0 = dsPass(idx, *vis);
  if (r == R) releaseFreedMemory();
  std::vector<float> T = v1Ir(idx, *vis, std::move(T0));
  publish(idx, std::make_shared<const std::vector<float>>(std::move(T)), nullptr);
  std::promise<void> done;
  done.set_value();
  return done.get_future();
}

// V1's DS pass: vertex ranges with their masks and horizon lists; DS rows back into T0.
std::vector<float> Master::dsPass(size_t idx, const Visibility& vis) {
  const int r = vis.level;
  const uint32_t cells = uint32_t(vis.cells);
  std::vector<float> T0(size_t(c_.channels) * nv_ * cells, 0.0f);
  PassStat ps;
  ps.name = "ds";
  ps.level = r;
  // At most 1/16 of the vertices per task: a result (its rows of T0) is held beside T0 as it lands.
  PartitionRule rule{c_.opt.taskFactor, c_.opt.taskMin, 64, (nv_ + 15) / 16};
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
        const size_t n = plan[i].size();
        // Straight from the payload into T0 (no second copy of the rows).
        if (rd.get<uint64_t>() != uint64_t(c_.channels) * n * cells || rd.left() != size_t(c_.channels) * n * cells * 4)
          fail(PPRT_ERROR_INVALID_ARGUMENT, "DS rows of the wrong size");
        for (uint32_t ch = 0; ch < c_.channels; ++ch)
          rd.take(T0.data() + (size_t(ch) * nv_ + plan[i].begin) * cells, n * cells * sizeof(float));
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

std::vector<float> Master::v1Ir(size_t idx, const Visibility& vis, std::vector<float> T) {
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
    const bool zlib = compressBroadcast(data.data(), data.size(), 0);
    ps.bcast = broadcast(level, 0, kBcastA, data.data(), data.size(), {}, zlib);
    ps.endMs = c_.now();
    noteBcast(ps.bcast, 0, zlib);
    run.passes.push_back(ps);
  }
  const size_t chunkFloats = size_t(ch) * nv_ * kIrWidth;
  const size_t rows = A.rows();
  // At most 1/16 of A's rows per task: a result (its rows of T_b) is held beside T and T_b.
  PartitionRule rule{c_.opt.taskFactor, std::max<uint64_t>(c_.opt.taskMin, 256), 1, (rows + 15) / 16};
  const std::vector<Range> plan = planTasks(rows, W_, rule);
  auto oneBounce = [&](int b, const std::vector<uint32_t>& activeIds, std::vector<float>& prev,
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
    // Packed and broadcast in prev's own storage, then freed before T_b is allocated: the master
    // holds T and one of T_{b-1}, T_b (its peak within 2x the final T; tests/cli_cluster.sh).
    const size_t prevFloats = prev.size();
    const size_t packedFloats = packChunksInPlace(prev, packed, size_t(ch) * nv_);
    const uint8_t* data = reinterpret_cast<const uint8_t*>(prev.data());
    const size_t dataBytes = packedFloats * sizeof(float);
    PassStat bs;
    bs.name = "bcast T" + std::to_string(b - 1);
    bs.level = level;
    bs.bounce = b;
    bs.startMs = c_.now();
    const bool zlib = compressBroadcast(data, dataBytes, b == 1 ? 1 : 2);
    bs.bcast = broadcast(level, b, kBcastT, data, dataBytes, cw.take(), zlib);
    bs.endMs = c_.now();
    noteBcast(bs.bcast, b == 1 ? 1 : 2, zlib);
    run.passes.push_back(bs);
    prev = std::vector<float>();
    if (level == c_.opt.maxLevel) releaseFreedMemory();  // T_{b-1}'s pages back before T_b's
    next.assign(prevFloats, 0.0f);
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
          // Straight from the payload into energy and T_b (no second copy of the rows).
          ByteReader rd(p, "IR result");
          const size_t r0 = plan[i].begin, n = plan[i].size();
          const bool sized = rd.get<uint64_t>() == na * ch * n && rd.left() >= na * ch * n * 4 + 8;
          if (!sized) fail(PPRT_ERROR_INVALID_ARGUMENT, "IR rows of the wrong size");
          for (size_t c = 0; c < na; ++c)
            for (uint32_t cc = 0; cc < ch; ++cc) rd.take(energy.data() + (c * ch + cc) * rows + r0, n * sizeof(float));
          if (rd.get<uint64_t>() != na * ch * n * kIrWidth || rd.left() != na * ch * n * kIrWidth * 4)
            fail(PPRT_ERROR_INVALID_ARGUMENT, "IR rows of the wrong size");
          for (size_t c = 0; c < na; ++c)
            for (uint32_t cc = 0; cc < ch; ++cc)
              for (size_t k = 0; k < n; ++k)
                rd.take(next.data() + c * chunkFloats + (size_t(cc) * nv_ + A.rowVertex[r0 + k]) * kIrWidth,
                        kIrWidth * sizeof(float));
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

int runMaster(Context& c) {
  Master m(c);
  return m.run();
}

}  // namespace pprt::cluster
