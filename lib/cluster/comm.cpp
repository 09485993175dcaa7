#include "cluster/comm.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "core/common.h"
#include "core/sysinfo.h"

namespace pprt::cluster {

void nap() { std::this_thread::sleep_for(std::chrono::microseconds(300)); }

// steady_clock, not MPI_Wtime: the clock is read from helper threads too (the V2 job, the writer),
// and under MPI_THREAD_FUNNELED only the main thread may call MPI. The timeline's origin is each
// rank's own reading at the start barrier, as it was with MPI_Wtime (not a global clock either).
double wallMs() {
  using namespace std::chrono;
  return duration<double, std::milli>(steady_clock::now().time_since_epoch()).count();
}

Link::~Link() {
  // Never block in a destructor; a clean shutdown flushes first.
  for (auto& p : pending_)
    for (auto& r : p.reqs)
      if (r != MPI_REQUEST_NULL) MPI_Request_free(&r);
}

std::string mpiErrorText(int rc) {
  char text[MPI_MAX_ERROR_STRING];
  int n = 0;
  MPI_Error_string(rc, text, &n);
  // MPICH's text is a multi-line stack; its last line says what failed.
  std::string t(text, size_t(std::max(0, n)));
  while (!t.empty() && (t.back() == '\n' || t.back() == ' ')) t.pop_back();
  size_t nl = t.find_last_of('\n');
  std::string last = nl == std::string::npos ? t : t.substr(nl + 1);
  size_t colon = last.find(":");
  if (colon != std::string::npos && colon + 1 < last.size()) last = last.substr(colon + 1);
  while (!last.empty() && last.front() == ' ') last.erase(last.begin());
  return last.empty() ? t : last;
}

void Link::check(int rc, int peer, const char* what) {
  if (rc == MPI_SUCCESS) return;
  std::string msg = std::string(what) + ": " + mpiErrorText(rc);
  if (onError) onError(peer, msg);
  fail(PPRT_ERROR_UNKNOWN, "MPI: " + msg);
}

void Link::send(int dest, int tag, const Header& h, Bytes payload) {
  pending_.emplace_back();
  Pending& p = pending_.back();
  p.dest = dest;
  p.h = h;
  p.h.bytes = payload.size();
  p.data = std::move(payload);
  MPI_Request r;
  check(MPI_Isend(&p.h, int(sizeof(Header)), MPI_BYTE, dest, tag, comm_, &r), dest, "MPI_Isend");
  p.reqs.push_back(r);
  for (size_t off = 0; off < p.data.size(); off += maxChunk_) {
    size_t n = std::min(maxChunk_, p.data.size() - off);
    check(MPI_Isend(p.data.data() + off, int(n), MPI_BYTE, dest, tag + 1, comm_, &r), dest, "MPI_Isend");
    p.reqs.push_back(r);
  }
  bytesSent_ += p.data.size() + sizeof(Header);
  progress();
}

void Link::progress() {
  for (auto it = pending_.begin(); it != pending_.end();) {
    int done = 0;
    check(MPI_Testall(int(it->reqs.size()), it->reqs.data(), &done, MPI_STATUSES_IGNORE), it->dest,
          "a send (MPI_Testall)");
    if (done)
      it = pending_.erase(it);
    else
      ++it;
  }
}

bool Link::flush(double seconds, const std::function<void()>& pump) {
  Timer t;
  while (!pending_.empty()) {
    progress();
    if (pending_.empty()) break;
    if (t.ms() > seconds * 1000.0) return false;
    if (pump) pump();
    nap();
  }
  return true;
}

bool Link::probe(int tag, int source, Header* h, int* from) {
  int flag = 0;
  MPI_Status st;
  check(MPI_Iprobe(source, tag, comm_, &flag, &st), source == MPI_ANY_SOURCE ? -1 : source, "MPI_Iprobe");
  if (!flag) return false;
  check(MPI_Recv(h, int(sizeof(Header)), MPI_BYTE, st.MPI_SOURCE, tag, comm_, MPI_STATUS_IGNORE), st.MPI_SOURCE,
        "MPI_Recv");
  *from = st.MPI_SOURCE;
  return true;
}

Bytes Link::receive(int from, int tag, const Header& h, const std::function<void()>& pump) {
  Bytes out(size_t(h.bytes));
  std::vector<MPI_Request> reqs;
  for (size_t off = 0; off < out.size(); off += maxChunk_) {
    size_t n = std::min(maxChunk_, out.size() - off);
    MPI_Request r;
    check(MPI_Irecv(out.data() + off, int(n), MPI_BYTE, from, tag + 1, comm_, &r), from, "MPI_Irecv");
    reqs.push_back(r);
  }
  for (;;) {
    int done = 0;
    check(MPI_Testall(int(reqs.size()), reqs.data(), &done, MPI_STATUSES_IGNORE), from, "a receive (MPI_Testall)");
    if (done) break;
    if (pump) pump();
    nap();
  }
  return out;
}

namespace {

// A bounded queue between the MPI thread and a codec thread.
template <typename T>
class Channel {
public:
  void push(T v) {
    std::unique_lock<std::mutex> g(m_);
    cv_.wait(g, [&] { return q_.size() < cap_ || closed_; });
    q_.push_back(std::move(v));
    cv_.notify_all();
  }
  bool tryPop(T* v) {
    std::lock_guard<std::mutex> g(m_);
    if (q_.empty()) return false;
    *v = std::move(q_.front());
    q_.pop_front();
    cv_.notify_all();
    return true;
  }
  bool pop(T* v) {  // blocking; false once closed and empty
    std::unique_lock<std::mutex> g(m_);
    cv_.wait(g, [&] { return !q_.empty() || closed_; });
    if (q_.empty()) return false;
    *v = std::move(q_.front());
    q_.pop_front();
    cv_.notify_all();
    return true;
  }
  void close() {
    std::lock_guard<std::mutex> g(m_);
    closed_ = true;
    cv_.notify_all();
  }

private:
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<T> q_;
  size_t cap_ = 4;
  bool closed_ = false;
};

void bcastCheck(int rc) {
  if (rc != MPI_SUCCESS) fail(PPRT_ERROR_UNKNOWN, "MPI broadcast failed: " + mpiErrorText(rc));
}

void waitAll(std::vector<MPI_Request>& reqs, const std::function<void()>& pump) {
  for (;;) {
    int done = 0;
    bcastCheck(MPI_Testall(int(reqs.size()), reqs.data(), &done, MPI_STATUSES_IGNORE));
    if (done) return;
    if (pump) pump();
    nap();
  }
}

}  // namespace

BcastStats broadcastBlocks(MPI_Comm comm, int root, Bytes& data, uint64_t rawBytes, bool compress, size_t blockBytes,
                           const std::function<void()>& pump, const uint8_t* rootView) {
  BcastStats st;
  st.rawBytes = rawBytes;
  if (blockBytes == 0) blockBytes = kDefaultBlockBytes;
  const size_t n = blockCount(size_t(rawBytes), blockBytes);
  st.blocks = n;
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  const double t0 = wallMs();
  if (n == 0) {
    if (rank != root) data.clear();
    return st;
  }
  if (rank == root) {
    if (!rootView && data.size() != rawBytes) fail(PPRT_ERROR_INVALID_ARGUMENT, "broadcast: root data size mismatch");
    const uint8_t* src = rootView ? rootView : data.data();
    Channel<Block> ready;
    double compressMs = 0;
    std::exception_ptr error;
    std::thread producer([&] {
      try {
        for (size_t k = 0; k < n; ++k) {
          Timer t;
          size_t off = k * blockBytes, len = std::min(blockBytes, size_t(rawBytes) - off);
          Block b = encodeBlock(src + off, len, compress);
          compressMs += t.ms();
          ready.push(std::move(b));
        }
      } catch (...) {
        error = std::current_exception();
      }
      ready.close();
    });
    struct InFlight {
      Block block;
      uint64_t sizes[3];
      std::vector<MPI_Request> reqs;
    };
    std::list<InFlight> flying;
    size_t next = 0;
    while (next < n || !flying.empty()) {
      bool worked = false;
      if (next < n && flying.size() < 4) {
        Block b;
        if (ready.tryPop(&b)) {
          flying.emplace_back();
          InFlight& f = flying.back();
          f.block = std::move(b);
          f.sizes[0] = f.block.rawBytes;
          f.sizes[1] = f.block.payloadBytes;
          f.sizes[2] = f.block.compressed;
          f.reqs.resize(2);
          bcastCheck(MPI_Ibcast(f.sizes, 3, MPI_UINT64_T, root, comm, &f.reqs[0]));
          bcastCheck(MPI_Ibcast(f.block.payload.data(), int(f.block.payloadBytes), MPI_BYTE, root, comm, &f.reqs[1]));
          st.sentBytes += f.block.payloadBytes;
          ++next;
          worked = true;
        } else if (error) {
          break;
        }
      }
      while (!flying.empty()) {
        int done = 0;
        bcastCheck(MPI_Testall(2, flying.front().reqs.data(), &done, MPI_STATUSES_IGNORE));
        if (!done) break;
        flying.pop_front();
        worked = true;
      }
      if (!worked) {
        if (pump) pump();
        nap();
      }
    }
    producer.join();
    if (error) std::rethrow_exception(error);
    st.compressMs = compressMs;
  } else {
    data.assign(size_t(rawBytes), 0);
    struct Got {
      size_t k;
      uint64_t sizes[3];
      Bytes payload;
    };
    Channel<Got> got;
    double decompressMs = 0;
    std::exception_ptr error;
    std::thread consumer([&] {
      Got g;
      while (got.pop(&g)) {
        try {
          Timer t;
          size_t off = g.k * blockBytes, len = std::min(blockBytes, data.size() - off);
          if (g.sizes[0] != len) fail(PPRT_ERROR_INVALID_ARGUMENT, "broadcast block has the wrong raw size");
          decodeBlock(g.payload.data(), g.payload.size(), g.sizes[2] != 0, data.data() + off, len);
          decompressMs += t.ms();
        } catch (...) {
          if (!error) error = std::current_exception();
        }
      }
    });
    uint64_t sizes[3] = {0, 0, 0};
    MPI_Request sreq;
    bcastCheck(MPI_Ibcast(sizes, 3, MPI_UINT64_T, root, comm, &sreq));
    for (size_t k = 0; k < n; ++k) {
      std::vector<MPI_Request> one{sreq};
      waitAll(one, pump);
      Got g;
      g.k = k;
      std::copy(sizes, sizes + 3, g.sizes);
      if (g.sizes[1] > (uint64_t(1) << 31) - 1) {
        got.close();
        consumer.join();
        fail(PPRT_ERROR_INVALID_ARGUMENT, "broadcast block announces an impossible size");
      }
      g.payload.resize(size_t(g.sizes[1]));
      std::vector<MPI_Request> dreq(1);
      bcastCheck(MPI_Ibcast(g.payload.data(), int(g.sizes[1]), MPI_BYTE, root, comm, &dreq[0]));
      if (k + 1 < n) bcastCheck(MPI_Ibcast(sizes, 3, MPI_UINT64_T, root, comm, &sreq));
      waitAll(dreq, pump);
      st.sentBytes += g.sizes[1];
      got.push(std::move(g));
    }
    got.close();
    consumer.join();
    if (error) std::rethrow_exception(error);
    st.decompressMs = decompressMs;
  }
  st.wallMs = wallMs() - t0;
  return st;
}

}  // namespace pprt::cluster
