// pprt-cluster: the progressive bake on an MPI cluster (docs/cluster.md; Santos, Valentim, Fernandes,
// "Parallel Progressive Precomputed Radiance Transfer"). Rank 0 is the master, the others workers;
// every rank loads the scene and has its own OpenCL device and Embree device.
//
//   V1: trace + DS rows and every IR bounce on the workers; the master gathers, broadcasts A (the
//       merged form of I that IR reads) after DS and T_{b-1} before each bounce, zlib-compressed.
//   V2: trace on the workers; the master runs DS + all IR passes of level r (multithreaded, its own
//       device) while the workers trace level r+1, and publishes level r meanwhile.
//   auto: V2, and for the last level whichever the threshold model predicts faster.
//
// Results equal the single-node progressive bake (runBake): the same rays per vertex (the parent
// level's rows travel with each task, so rays are reused exactly as runBake reuses them), the same
// kernels per vertex and per row, and the IR adaptive stop decided on the master from the same
// per-row energies summed in the same order.
#pragma once
#include <cstdint>
#include <string>

namespace pprt::cluster {

struct ClusterOptions {
  std::string mesh, output = "T.pprt";
  std::string env, envLayout = "auto", radianceOut = "radiance.ply";
  std::string albedo;  // "R,G,B" or one value; empty: the file's colours, else 0.8
  std::string mode = "auto";
  int maxLevel = 4, bounces = 8;
  double threshold = 1e-3;
  std::string backFaces = "shading";  // the bake's back_faces rule: "shading" or "winding"
  bool resume = false, quiet = false;
  // zlib for broadcasts: 1 on, 0 off, -1 auto = per kind of broadcast (A, T0, T_b), whichever the
  // broadcast model says is faster with this run's measured bandwidth and zlib speed and ratio.
  int compress = -1;
  int threads = 0;               // per rank; 0 = the node's cores / ranks on the node
  std::string timeline;          // prefix for PREFIX.csv, PREFIX.levels.csv (default: the output's)
  std::string report;            // JSON report path (default: PREFIX.json)
  double heartbeatTimeout = 60;  // seconds without a message before a rank is declared dead
};

// Runs the bake on MPI_COMM_WORLD (MPI already initialised with MPI_Init_thread). Returns the exit
// code on rank 0 (0 = success); a failure anywhere ends the job through MPI_Abort with a message
// naming the rank and the cause. Test hooks, tuning and measurement switches: cluster/testing.h.
int runCluster(const ClusterOptions& options);

// MPI_Init_thread(FUNNELED) / MPI_Finalize, and the thread budget per rank.
// Call first in main, before MPI_Init. Under an MPI launcher (PMI_RANK set), the process forks: the
// child returns and runs the rank; the parent stays behind as its keeper, waits for it and exits
// with its status. If the rank is killed by a signal (SIGKILL, the OOM killer), the keeper first
// prints "rank R (pid P on HOST) was killed by signal S", so the job's end names the rank and the
// cause: mpiexec itself names only a PID, and not always the one that died first. Returns in the
// child (or when no launcher is seen, or fork fails); never returns in the keeper.
void keepRank();

class MpiSession {
public:
  MpiSession(int* argc, char*** argv);
  ~MpiSession();
  int rank() const { return rank_; }
  int size() const { return size_; }

private:
  int rank_ = 0, size_ = 1;
};

// Tools that need no MPI.
// Max relative difference of two .pprt files (|a-b| / max(|a|,|b|) over all values); prints it.
// Returns 0 when <= tolerance, 1 otherwise; throws on unreadable or mismatched files.
int compareTransports(const std::string& a, const std::string& b, double tolerance);
// Procedural scenes for tests and benchmarks: sphere (convex), sphere-plane (open), box (nearly
// closed: a box with a small opening in its lid, normals inward), bunny-plane:PATH (a mesh on a
// ground plane). detail scales the tessellation.
void makeScene(const std::string& kind, const std::string& path, int detail);
// MPI self-test of the transport layer: broadcasts `bytes` of mixed data (zlib and raw) and a
// chunked p2p message, checks every rank got them bit for bit. Returns 0 on success.
int selfTestComm(uint64_t bytes, size_t blockBytes, size_t maxMessageBytes);
// From a run's JSON report: the threshold model's prediction for another cluster (nodes, link
// bandwidth, threads per node), per level, V1 and V2, printed as a table and returned as JSON text.
std::string predictSetup(const std::string& reportPath, int nodes, double linkMBs, double threadsPerNode,
                         int fromLevel, int toLevel);

}  // namespace pprt::cluster
