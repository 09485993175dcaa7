// Shared pieces of the master and the worker (not part of the cluster layer's interface).
#pragma once
#include <mpi.h>

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "cluster/cluster.h"
#include "cluster/comm.h"
#include "cluster/testing.h"
#include "cluster/timeline.h"
#include "scene/scene.h"
#include "transport/bake.h"

namespace pprt::cluster {

// Message kinds (Header::kind).
enum Kind : uint32_t {
  kReady = 1,     // worker -> master: set up; payload: identity JSON
  kTrace = 2,     // master -> worker: trace vertices [a, b) of `level`; payload: parent rows
  kIr = 3,        // master -> worker: IR rows [a, b) of A for `bounce`
  kBcast = 4,     // master -> workers: join a broadcast (bounce: what), a = raw bytes, b = block bytes
  kStop = 5,      // master -> worker: send the timeline and finish
  kResult = 6,    // worker -> master: a task's result
  kError = 7,     // worker -> master (kTagError): payload = the message
  kBeat = 8,      // heartbeat, both ways (kTagBeat)
  kTimeline = 9,  // worker -> master at the end: intervals and counters
  kCalib = 10,    // master -> worker 1: send `a` bytes back (p2p bandwidth)
  kDs = 11,       // master -> worker: DS rows [a, b) of `level`; payload: their masks and horizon lists
};
enum BcastWhat : uint32_t { kBcastCalib = 0, kBcastA = 1, kBcastT = 2 };
enum Flags : uint32_t { kWithParent = 2, kCompress = 4 };

// Set when the launcher signals that a process of the job failed (hydra's mpiexec
// -disable-auto-cleanup sends SIGUSR1 to the survivors; left at its default, that signal would end
// them too, silently). The master then finds the silent rank and names it.
bool peerFailureSignalled();

struct Fault {
  int rank = -1, level = -1, task = 0;
  std::string kind = "error";  // error | opencl | kill | hang
  static Fault parse(const std::string& spec);
};

// A run's options: the product's and the test hooks, tuning and measurement switches, in one place.
struct RunOptions : ClusterOptions, ClusterTesting {};

struct Context {
  RunOptions opt;
  int rank = 0, size = 1, threads = 1, localRanks = 1, pid = 0;
  int nodeCpus = 1;  // CPUs the ranks of this node may use together (the union of their masks)
  std::string host;
  MPI_Comm world = MPI_COMM_WORLD, bcast = MPI_COMM_NULL;
  std::shared_ptr<SceneData> scene;
  uint32_t channels = 1;
  BakeOptions bake;
  uint64_t fingerprint = 0;
  double t0 = 0;  // wallMs() at the start barrier, before loading: the origin of every time, P = 1 too
  std::mutex lock;
  std::vector<Interval> intervals;

  double now() const { return wallMs() - t0; }
  void interval(int level, const char* pass, int bounce, double start, double end) {
    std::lock_guard<std::mutex> g(lock);
    intervals.push_back({rank, level, bounce, pass, start, end});
  }
};

std::shared_ptr<SceneData> loadClusterScene(const ClusterOptions& o);
// Loads the scene and fills channels, fingerprint and the bake options.
void prepareContext(Context& c);
uint64_t sceneFingerprint(const SceneData& s, const RunOptions& o);
std::string levelPath(const std::string& path, int level);
std::string stripExtension(const std::string& path);

int runWorker(Context& c);
int runMaster(Context& c);
int runSingleNode(Context& c);  // one rank: runBake, with the same outputs

}  // namespace pprt::cluster
