// The worker: traces vertex ranges (and their DS rows in V1) and IR row ranges on demand. Compute
// runs in a helper thread; the MPI thread keeps polling (heartbeats both ways, pending sends), so a
// long task never looks like a dead rank and a dead master never leaves a worker waiting forever.
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <future>
#include <nlohmann/json.hpp>
#include <thread>

#include "cluster/internal.h"
#include "cluster/parts.h"
#include "core/sysinfo.h"
#include "sphere/cells.h"
#include "device/cl_device.h"
#include "visibility/visibility.h"

namespace pprt::cluster {

namespace {

class Worker {
public:
  explicit Worker(Context& c)
      : c_(c), link_(c.world, c.opt.maxMessageBytes) {
    link_.onError = [this](int, const std::string& what) { die("lost contact with the master (MPI: " + what + ")"); };
  }

  int run() {
    lastHeard_ = c_.now();
    try {
      fault_ = Fault::parse(c_.opt.injectFault);
      runPumping([&] {
        prepareContext(c_);
        std::map<std::string, std::string> cfg{{"threads", std::to_string(c_.threads)}};
        dev_ = std::make_shared<ClDevice>(cfg, nullptr);
        bvh_ = std::make_unique<SceneBvh>(dev_->embree(), *c_.scene);
        std::string e = dev_->takeEmbreeError();
        if (!e.empty()) fail(PPRT_ERROR_EMBREE, e);
        dev_->waitForProgram();
      });
      nlohmann::json id = {{"pid", c_.pid},       {"host", c_.host},
                           {"threads", c_.threads}, {"local_ranks", c_.localRanks},
                           {"device", dev_->name()}, {"vertices", c_.scene->vertexCount()},
                           {"fingerprint", c_.fingerprint}};
      Header h;
      h.kind = kReady;
      std::string s = id.dump();
      link_.send(0, kTagUp, h, Bytes(s.begin(), s.end()));
      for (;;) {
        Header m;
        int from = 0;
        while (!link_.probe(kTagDown, 0, &m, &from)) {
          pump();
          nap();
        }
        lastHeard_ = c_.now();
        Bytes payload = link_.receive(0, kTagDown, m, [&] { pump(); });
        switch (m.kind) {
          case kTrace: trace(m, payload); break;
          case kDs: ds(m, payload); break;
          case kIr: ir(m); break;
          case kBcast: bcast(m, payload); break;
          case kCalib: calib(m); break;
          case kStop: return stop();
          default: fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown message kind " + std::to_string(m.kind) + " from the master");
        }
      }
    } catch (const std::exception& e) {
      die(e.what());
    }
    return 1;
  }

private:
  void pump() {
    link_.progress();
    Header h;
    int from = 0;
    while (link_.probe(kTagBeat, 0, &h, &from)) lastHeard_ = c_.now();
    double t = c_.now();
    if (t - lastBeat_ > 1000 && !stopping_) {
      Header b;
      b.kind = kBeat;
      link_.send(0, kTagBeat, b);
      lastBeat_ = t;
    }
    // Twice the master's patience: when a worker dies, the master (which can block inside MPI on the
    // dead peer for a while) should be the one to name it, not a worker that lost sight of the master.
    if (!dying_ && t - lastHeard_ > 2 * c_.opt.heartbeatTimeout * 1000)
      die("rank 0 (the master) sent nothing for " + std::to_string(int(2 * c_.opt.heartbeatTimeout)) + " s");
  }

  template <typename F>
  auto runPumping(F f) -> decltype(f()) {
    auto fut = std::async(std::launch::async, f);
    while (fut.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
    return fut.get();
  }

  // A failure here: tell the master (which names this rank and ends the job); if the master does
  // not end it in time, end it from here with the same message.
  [[noreturn]] void die(const std::string& what) {
    std::string msg = what;
    if (!dying_) {
      dying_ = true;
      try {
        Header h;
        h.kind = kError;
        link_.send(0, kTagError, h, Bytes(msg.begin(), msg.end()));
        if (link_.flush(5, nullptr)) std::this_thread::sleep_for(std::chrono::seconds(10));
      } catch (...) {
      }
    }
    std::fprintf(stderr, "pprt-cluster: error: rank %d (pid %d on %s) failed: %s\n", c_.rank, c_.pid, c_.host.c_str(),
                 msg.c_str());
    std::fflush(stderr);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));  // let mpiexec forward it
    MPI_Abort(c_.world, 3);
    std::_Exit(3);
  }

  // --inject-fault: tests make one rank fail the way real ranks do.
  void maybeFail(int level) {
    if (fault_.rank != c_.rank || (fault_.level >= 0 && fault_.level != level) || tasks_ < fault_.task) return;
    if (fault_.kind == "kill") raise(SIGKILL);
    if (fault_.kind == "hang") raise(SIGSTOP);  // the whole process stops: no heartbeats, no results
    if (fault_.kind == "opencl") {
      // A real OpenCL error through the same path as any other: a read past a buffer's end.
      const ClBuffer small(dev_->context(), CL_MEM_READ_WRITE, 16, nullptr, "clCreateBuffer (injected fault)");
      std::vector<char> dst(1 << 20);
      checkCL(clEnqueueReadBuffer(dev_->queue(), small.get(), CL_TRUE, 0, dst.size(), dst.data(), 0, nullptr, nullptr),
              "clEnqueueReadBuffer (injected fault)");
    }
    fail(PPRT_ERROR_INVALID_ARGUMENT, "injected fault: bad task at level " + std::to_string(level));
  }

  void trace(const Header& m, const Bytes& payload) {
    const int level = int(m.level);
    const uint64_t begin = m.a, end = m.b;
    const size_t nv = c_.scene->vertexCount();
    if (level < 0 || level > kMaxLevel || end > nv || begin > end) fail(PPRT_ERROR_INVALID_ARGUMENT, "bad trace task");
    double traceMs = 0, start = c_.now();
    int64_t rays = 0;
    Bytes out = runPumping([&] {
      maybeFail(level);
      Visibility parent;
      const bool withParent = (m.flags & kWithParent) != 0;
      if (withParent) {
        ByteReader r(payload, "parent rows");
        parent = readParentRows(r, nv, level - 1, begin, end);
      }
      Timer t;
      VisibilityOptions vo;
      vo.level = level;
      vo.threads = c_.threads;
      vo.skipHorizon = c_.bake.skipHorizon;
      vo.backFaces = c_.bake.backFaces;
      vo.previous = withParent ? &parent : nullptr;
      // As runBake: the last level's I entries are counted, not stored (no next level reuses them),
      // so neither this rank nor the master holds them, and they do not cross the network.
      vo.keepEntries = level < c_.opt.maxLevel;
      vo.vertexBegin = size_t(begin);
      vo.vertexEnd = size_t(end);
      Visibility vis = computeVisibility(*c_.scene, *bvh_, vo);
      std::string e = dev_->takeEmbreeError();
      if (!e.empty()) fail(PPRT_ERROR_EMBREE, e);
      VisPart part = extractPart(vis, begin, end);
      rays = vis.raysTraced;
      traceMs = t.ms();
      ByteWriter w;
      writePart(w, part);
      return w.take();
    });
    c_.interval(level, "trace", 0, start, start + traceMs);
    ++tasks_;
    Header h;
    h.kind = kResult;
    h.level = m.level;
    h.task = m.task;
    h.a = begin;
    h.b = end;
    h.x = traceMs;
    h.z = double(rays);
    h.w = pendingDecompressMs_;
    pendingDecompressMs_ = 0;
    link_.send(0, kTagUp, h, std::move(out));
  }

  // V1's DS pass: the rows' occlusion masks and horizon lists come with the task.
  void ds(const Header& m, const Bytes& payload) {
    const int level = int(m.level);
    double start = c_.now(), ms = 0;
    Bytes out = runPumping([&] {
      maybeFail(level);
      ByteReader r(payload, "DS task");
      VisPart part = readPart(r);
      if (part.begin != m.a || part.end != m.b || part.end > c_.scene->vertexCount() || level < 0 || level > kMaxLevel ||
          part.wordsPerRow != uint32_t((cellCount(level) + 31) / 32))
        fail(PPRT_ERROR_INVALID_ARGUMENT, "bad DS task");
      Timer t;
      std::vector<float> rows = directRows(dev_, *c_.scene, part, level, c_.channels, c_.bake);
      ms = t.ms();
      ByteWriter w;
      w.putVec(rows);
      return w.take();
    });
    c_.interval(level, "ds", 0, start, start + ms);
    ++tasks_;
    Header h;
    h.kind = kResult;
    h.level = m.level;
    h.task = m.task;
    h.a = m.a;
    h.b = m.b;
    h.y = ms;
    h.w = pendingDecompressMs_;
    pendingDecompressMs_ = 0;
    link_.send(0, kTagUp, h, std::move(out));
  }

  void ir(const Header& m) {
    const int level = int(m.level);
    if (!rowIr_ || aLevel_ != level || prevBounce_ != int(m.bounce))
      fail(PPRT_ERROR_INVALID_OPERATION, "IR task for level " + std::to_string(level) + " bounce " +
                                             std::to_string(m.bounce) + " without its broadcast data");
    double start = c_.now(), ms = 0;
    Bytes out = runPumping([&] {
      maybeFail(level);
      Timer t;
      std::vector<float> energy, values;
      rowIr_->run(prev_.data(), widths_, m.a, m.b, energy, values);
      ms = t.ms();
      ByteWriter w;
      w.putVec(energy);
      w.putVec(values);
      return w.take();
    });
    c_.interval(level, "ir", int(m.bounce), start, start + ms);
    ++tasks_;
    Header h;
    h.kind = kResult;
    h.level = m.level;
    h.bounce = m.bounce;
    h.task = m.task;
    h.a = m.a;
    h.b = m.b;
    h.x = ms;
    h.w = pendingDecompressMs_;
    pendingDecompressMs_ = 0;
    link_.send(0, kTagUp, h, std::move(out));
  }

  void bcast(const Header& m, const Bytes& payload) {
    double start = c_.now();
    Bytes data;
    BcastStats st = broadcastBlocks(c_.bcast, 0, data, m.a, (m.flags & kCompress) != 0, size_t(m.b), [&] { pump(); });
    c_.interval(int(m.level), "bcast", int(m.bounce), start, c_.now());
    pendingDecompressMs_ += st.decompressMs;
    if (m.task == kBcastA) {
      runPumping([&] {
        ByteReader r(data, "broadcast A");
        SparseRows A;
        A.rowVertex = r.getVec<uint32_t>();
        A.rowPtr = r.getVec<uint32_t>();
        A.cols = r.getVec<uint32_t>();
        A.vals = r.getVec<float>();
        const size_t nv = c_.scene->vertexCount();
        bool ok = A.rowPtr.size() == A.rowVertex.size() + 1 && A.cols.size() == A.vals.size() &&
                  A.rowPtr.back() == A.cols.size();
        for (uint32_t v : A.rowVertex) ok = ok && v < nv;
        for (uint32_t col : A.cols) ok = ok && col < nv;
        if (!ok) fail(PPRT_ERROR_INVALID_ARGUMENT, "broadcast A is inconsistent");
        rowIr_.reset();
        rowIr_ = std::make_unique<RowIr>(dev_, *c_.scene, std::move(A), c_.channels);
      });
      aLevel_ = int(m.level);
      prevBounce_ = 0;
      prev_.clear();
    } else if (m.task == kBcastT) {
      ByteReader r(payload, "bounce chunk list");
      widths_ = r.getVec<uint32_t>();
      std::vector<uint32_t> packed = r.getVec<uint32_t>();
      if (packed.size() != widths_.size()) fail(PPRT_ERROR_INVALID_ARGUMENT, "bounce chunk list is inconsistent");
      prev_ = unpackChunks(data, packed, size_t(c_.channels) * c_.scene->vertexCount());
      prevBounce_ = int(m.bounce);
    }
  }

  void calib(const Header& m) {
    Bytes b(size_t(m.a));
    for (size_t i = 0; i < b.size(); ++i) b[i] = uint8_t(i * 2654435761u >> 13);
    Header h;
    h.kind = kResult;
    h.task = m.task;
    link_.send(0, kTagUp, h, std::move(b));
  }

  int stop() {
    ByteWriter w;
    {
      std::lock_guard<std::mutex> g(c_.lock);
      w.put<uint64_t>(c_.intervals.size());
      for (const Interval& i : c_.intervals) {
        w.put(i.level);
        w.put(i.bounce);
        w.putString(i.pass);
        w.put(i.startMs);
        w.put(i.endMs);
      }
    }
    Header h;
    h.kind = kTimeline;
    stopping_ = true;
    link_.send(0, kTagUp, h, w.take());
    link_.flush(60, [&] { pump(); });
    return 0;
  }

  Context& c_;
  Link link_;
  Fault fault_;
  std::shared_ptr<ClDevice> dev_;
  std::unique_ptr<SceneBvh> bvh_;
  double lastHeard_ = 0, lastBeat_ = 0, pendingDecompressMs_ = 0;
  bool dying_ = false, stopping_ = false;
  int tasks_ = 0;
  // V1: the level's A (from its broadcast) and T_{b-1} of the running chunks.
  std::unique_ptr<RowIr> rowIr_;
  int aLevel_ = -1, prevBounce_ = -1;
  std::vector<float> prev_;
  std::vector<uint32_t> widths_;
};

}  // namespace

int runWorker(Context& c) {
  Worker w(c);
  return w.run();
}

}  // namespace pprt::cluster
