// The master's side of the communication: heartbeats and failure diagnosis, task passes handed
// out on demand, broadcasts, and the link's calibration.
#include "cluster/master.h"

namespace pprt::cluster {

using json = nlohmann::json;

std::string Master::who(int r) const {
  const WorkerInfo& w = info_[size_t(r)];
  return "rank " + std::to_string(r) + (w.pid ? " (pid " + std::to_string(w.pid) + " on " + w.host + ")" : "");
}

void Master::fatal(const std::string& msg) {
  std::fflush(stdout);
  std::fprintf(stderr, "pprt-cluster: error: %s\n", msg.c_str());
  std::fflush(stderr);
  // A level being written completes (atomically) before the job ends, if it does so soon.
  std::shared_future<void> w = currentWriter();
  if (w.valid()) w.wait_for(std::chrono::seconds(30));
  // And the checkpoint being written, so the resume finds it whole (not a stale temporary).
  std::shared_future<void> ck;
  {
    std::unique_lock<std::mutex> g(ckptLock_, std::try_to_lock);
    if (g.owns_lock()) ck = ckptWrite_;
  }
  if (ck.valid()) ck.wait_for(std::chrono::seconds(30));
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
void Master::linkFailed(int peer, const std::string& what) {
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
std::string Master::suspect() const {
  int worst = -1;
  for (int w = 1; w <= W_; ++w)
    if (worst < 0 || info_[size_t(w)].lastHeard < info_[size_t(worst)].lastHeard) worst = w;
  if (worst < 0) return "no worker";
  char b[64];
  std::snprintf(b, sizeof b, " was silent the longest (%.1f s)", (c_.now() - info_[size_t(worst)].lastHeard) / 1000);
  return who(worst) + b + ", while " + info_[size_t(worst)].doing;
}

void Master::pump() {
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

// A level's shading (V2: the master's DS+IR job), pumping meanwhile: the workers keep being heard.
void Master::wait(std::future<void>& job) {
  while (job.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
  try {
    job.get();
  } catch (const std::exception& e) {
    fatal(std::string("rank 0 (the master) failed in DS+IR of level ") + std::to_string(jobLevel_) + ": " + e.what());
  }
}

// Receives the next message on kTagUp from any worker.
void Master::nextUp(Header* h, int* from, Bytes* payload) {
  while (!link_.probe(kTagUp, MPI_ANY_SOURCE, h, from)) {
    pump();
    nap();
  }
  info_[size_t(*from)].lastHeard = c_.now();
  *payload = link_.receive(*from, kTagUp, *h, [&] { pump(); });
  info_[size_t(*from)].lastHeard = c_.now();
}

void Master::waitReady() {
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

// Hands the plan's tasks out on demand (a worker gets the next one when it returns a result) and
// hands each result to onResult. Workers left without a task wait for the next pass.
void Master::runPass(PassStat& stat, const std::vector<Range>& plan, uint64_t seed,
                     const std::function<Task(size_t)>& make,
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
BcastStats Master::broadcast(int level, int bounce, uint32_t what, const uint8_t* data, size_t bytes, Bytes ctrl,
                             bool compress) {
  if (int(waiting_.size()) != W_) fatal("internal: broadcast while workers are busy");
  const double start = c_.now();
  for (int w : waiting_) {
    Header h;
    h.kind = kBcast;
    h.level = uint32_t(level);
    h.bounce = uint32_t(bounce);
    h.task = what;
    h.a = bytes;
    h.b = c_.opt.blockBytes;
    h.flags = compress ? uint32_t(kCompress) : 0u;
    link_.send(w, kTagDown, h, ctrl);
    info_[size_t(w)].doing = "receiving a broadcast";
  }
  if (compress && what != kBcastCalib) pendingBcastRaw_ += bytes;
  BcastStats st;
  try {
    Bytes none;  // the root reads `data`
    st = broadcastBlocks(c_.bcast, 0, none, bytes, compress, c_.opt.blockBytes, [&] { pump(); }, data);
  } catch (const std::exception& e) {
    fatal(std::string(e.what()) + "; " + suspect());
  }
  c_.interval(level, "bcast", bounce, start, c_.now());
  return st;
}

void Master::calibrate() {
  // Broadcast bandwidth: 16 MiB that zlib cannot shrink, sent raw. Gather bandwidth: 16 MiB from rank 1.
  const size_t n = size_t(16) << 20;
  Bytes data(n);
  uint64_t x = 88172645463325252ull;
  for (size_t i = 0; i < n; ++i) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;
    data[i] = uint8_t(x);
  }
  BcastStats st = broadcast(-1, 0, kBcastCalib, data.data(), data.size(), {}, false);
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

}  // namespace pprt::cluster
