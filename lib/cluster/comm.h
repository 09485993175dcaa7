// MPI plumbing of the cluster: framed point-to-point messages whose payloads are cut into chunks
// (no single MPI message exceeds maxChunk bytes, far below the int count limit), non-blocking sends
// that the caller's polling loop completes, and the zlib-block broadcast pipeline. Only the thread
// that called MPI_Init_thread calls these (MPI_THREAD_FUNNELED); helper threads compute.
#pragma once
#include <mpi.h>

#include <functional>
#include <list>
#include <string>

#include "cluster/codec.h"
#include "cluster/wire.h"

namespace pprt::cluster {

// Tag families: a header on the tag, its payload chunks on tag + 1.
enum Tag : int { kTagDown = 10, kTagUp = 20, kTagError = 30, kTagBeat = 40, kTagTest = 50 };

struct Header {
  uint32_t kind = 0, level = 0, bounce = 0, flags = 0;
  uint64_t a = 0, b = 0, task = 0, bytes = 0;
  double x = 0, y = 0, z = 0, w = 0;  // timings a result carries (ms)
};

class Link {
public:
  Link(MPI_Comm comm, size_t maxChunk) : comm_(comm), maxChunk_(maxChunk ? maxChunk : (size_t(1) << 30)) {}
  ~Link();
  // Non-blocking: the header and payload are kept until their sends complete (progress()).
  void send(int dest, int tag, const Header& h, Bytes payload = {});
  // Receives a waiting header of this tag (source may be MPI_ANY_SOURCE); false when none waits.
  bool probe(int tag, int source, Header* h, int* from);
  // The payload announced by h, chunk by chunk; pump() runs while it arrives.
  Bytes receive(int from, int tag, const Header& h, const std::function<void()>& pump);
  void progress();
  size_t pendingSends() const { return pending_.size(); }
  // Waits (pumping) until every send completed or `seconds` passed; true when all completed.
  bool flush(double seconds, const std::function<void()>& pump);
  MPI_Comm comm() const { return comm_; }
  uint64_t bytesSent() const { return bytesSent_; }
  // Called when MPI reports a failed operation (the communicator returns errors instead of
  // aborting): peer is the rank involved, or -1 when MPI cannot say (a wildcard probe). It must not
  // return (the cluster ends the job naming the rank).
  std::function<void(int peer, const std::string& what)> onError;
  void check(int rc, int peer, const char* what);

private:
  struct Pending {
    int dest = 0;
    Header h;
    Bytes data;
    std::vector<MPI_Request> reqs;
  };
  MPI_Comm comm_;
  size_t maxChunk_;
  std::list<Pending> pending_;
  uint64_t bytesSent_ = 0;
};

struct BcastStats {
  uint64_t rawBytes = 0, sentBytes = 0;
  size_t blocks = 0;
  double compressMs = 0;    // root: compression work (in its helper thread)
  double decompressMs = 0;  // receiver: decompression work (in its helper thread)
  double wallMs = 0;        // from the first block to the last, this rank
};

// Broadcast of `rawBytes` bytes from root (data holds them there; elsewhere it is resized and
// filled). Collective over comm; every rank must pass the same rawBytes, compress and blockBytes.
// Pipelined: the root compresses block k+1 in a helper thread while block k travels (MPI_Ibcast),
// and receivers decompress block k in a helper thread while k+1 arrives.
// rootView: at the root, the bytes to send instead of `data` (not copied into it).
BcastStats broadcastBlocks(MPI_Comm comm, int root, Bytes& data, uint64_t rawBytes, bool compress, size_t blockBytes,
                           const std::function<void()>& pump, const uint8_t* rootView = nullptr);

// The text of an MPI error code.
std::string mpiErrorText(int rc);

// Short sleep for polling loops: MPICH's blocking calls spin, which would steal the cores that the
// ranks' compute threads need (several ranks share a node here).
void nap();

double wallMs();  // a monotonic clock in ms, callable from any thread (no MPI call)

}  // namespace pprt::cluster
