#include "cluster/cluster.h"

#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <chrono>

#include "cluster/budget.h"
#include "cluster/internal.h"
#include "core/sysinfo.h"
#include "io/pprt_file.h"
#include "transport/transport_file.h"
#include "sphere/cells.h"
#include "device/cl_device.h"

namespace pprt::cluster {

namespace {
volatile std::sig_atomic_t gPeerFailure = 0;
extern "C" void onPeerFailure(int) { gPeerFailure = 1; }
}  // namespace

bool peerFailureSignalled() { return gPeerFailure != 0; }

void keepRank() {
  const char* rank = std::getenv("PMI_RANK");
  if (!rank || std::getenv("PPRT_CLUSTER_NO_KEEPER")) return;
  std::fflush(nullptr);
  const pid_t child = fork();
  if (child <= 0) return;  // the rank itself (or no fork: run unkept)
  // The keeper: the launcher's signals reach the whole process group, so the rank gets them itself;
  // the keeper only outlives it long enough to report.
  std::signal(SIGINT, SIG_IGN);
  std::signal(SIGTERM, SIG_IGN);
  std::signal(SIGUSR1, SIG_IGN);
  std::signal(SIGPIPE, SIG_IGN);
  int status = 0;
  while (waitpid(child, &status, 0) < 0) {
    if (errno != EINTR) _exit(70);
  }
  if (WIFEXITED(status)) _exit(WEXITSTATUS(status));
  const int sig = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  std::fprintf(stderr, "pprt-cluster: error: rank %s (pid %d on %s) was killed by signal %d (%s)\n", rank, int(child),
               host, sig, strsignal(sig));
  std::fflush(stderr);
  _exit(128 + sig);
}

MpiSession::MpiSession(int* argc, char*** argv) {
  // A peer that dies can make the transport write to a closed socket; that must be an error the
  // watchdog reports, not a SIGPIPE that silently ends this rank too.
  std::signal(SIGPIPE, SIG_IGN);
  // The launcher's "a process failed" notice (see peerFailureSignalled), unless the application
  // embedding us handles SIGUSR1 itself.
  struct sigaction current {};
  if (sigaction(SIGUSR1, nullptr, &current) == 0 && current.sa_handler == SIG_DFL) {
    struct sigaction sa {};
    sa.sa_handler = onPeerFailure;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    sigaction(SIGUSR1, &sa, nullptr);
  }
  // FUNNELED: only the main thread of each rank calls MPI; compute runs in helper threads.
  int provided = 0;
  MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
  if (provided < MPI_THREAD_FUNNELED) {
    if (rank_ == 0) std::fprintf(stderr, "pprt-cluster: error: the MPI library does not provide MPI_THREAD_FUNNELED\n");
    MPI_Abort(MPI_COMM_WORLD, 2);
  }
}

MpiSession::~MpiSession() { MPI_Finalize(); }

Fault Fault::parse(const std::string& spec) {
  Fault f;
  if (spec.empty()) return f;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    size_t eq = item.find('=');
    if (eq == std::string::npos) fail(PPRT_ERROR_INVALID_ARGUMENT, "--inject-fault: expected key=value, got '" + item + "'");
    std::string k = item.substr(0, eq), v = item.substr(eq + 1);
    if (k == "rank") f.rank = std::atoi(v.c_str());
    else if (k == "level") f.level = std::atoi(v.c_str());
    else if (k == "task") f.task = std::atoi(v.c_str());
    else if (k == "kind") f.kind = v;
    else fail(PPRT_ERROR_INVALID_ARGUMENT, "--inject-fault: unknown key '" + k + "'");
  }
  if (f.kind != "error" && f.kind != "opencl" && f.kind != "kill" && f.kind != "hang")
    fail(PPRT_ERROR_INVALID_ARGUMENT, "--inject-fault: kind must be error, opencl, kill or hang");
  return f;
}

std::string levelPath(const std::string& path, int level) {
  size_t slash = path.find_last_of('/');
  size_t dot = path.find_last_of('.');
  std::string tag = ".L" + std::to_string(level);
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return path + tag;
  return path.substr(0, dot) + tag + path.substr(dot);
}

std::string stripExtension(const std::string& path) {
  size_t slash = path.find_last_of('/');
  size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return path;
  return path.substr(0, dot);
}

std::shared_ptr<SceneData> loadClusterScene(const ClusterOptions& o) {
  auto scene = std::make_shared<SceneData>(loadScene(o.mesh));
  if (!o.albedo.empty()) {
    std::vector<float> rgb;
    std::stringstream ss(o.albedo);
    std::string item;
    while (std::getline(ss, item, ',')) rgb.push_back(std::strtof(item.c_str(), nullptr));
    if (rgb.size() == 1) rgb = {rgb[0], rgb[0], rgb[0]};
    if (rgb.size() != 3) fail(PPRT_ERROR_INVALID_ARGUMENT, "--albedo: expected R,G,B or one value");
    for (float a : rgb)
      if (!(a >= 0 && a <= 1)) fail(PPRT_ERROR_INVALID_ARGUMENT, "--albedo: values must be in [0, 1]");
    for (size_t i = 0; i < scene->vertexCount(); ++i)
      for (int k = 0; k < 3; ++k) scene->albedo[3 * i + size_t(k)] = rgb[size_t(k)];
  }
  return scene;
}

namespace {
uint64_t fnv(uint64_t h, const void* data, size_t n) {
  const unsigned char* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}
}  // namespace

uint64_t sceneFingerprint(const SceneData& s, const RunOptions& o) {
  uint64_t h = 14695981039346656037ull;
  h = fnv(h, s.positions.data(), s.positions.size() * sizeof(float));
  h = fnv(h, s.triangles.data(), s.triangles.size() * sizeof(uint32_t));
  h = fnv(h, s.normals.data(), s.normals.size() * sizeof(float));
  h = fnv(h, s.albedo.data(), s.albedo.size() * sizeof(float));
  // Options that change the result (the mode, rank count and task order do not).
  char opts[256];
  std::snprintf(opts, sizeof opts, "b%d t%.17g a%d h%d g%d u%d", o.bounces, o.threshold, int(o.adaptive),
                int(o.skipHorizon), int(o.skipGrey), int(o.skipUnoccluded));
  h = fnv(h, opts, std::strlen(opts));
  // The back-face rule only when not the default, so a default run's fingerprint is unchanged.
  if (o.backFaces != "shading") h = fnv(h, o.backFaces.data(), o.backFaces.size());
  return h;
}

void prepareContext(Context& c) {
  // Test hook: a slow load, so a test can see that every rank's clock starts before loading.
  if (c.opt.loadDelayMs > 0) std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(c.opt.loadDelayMs));
  c.scene = loadClusterScene(c.opt);
  c.channels = (c.opt.skipGrey && c.scene->greyAlbedo()) ? 1u : 3u;
  c.fingerprint = sceneFingerprint(*c.scene, c.opt);
  BakeOptions& b = c.bake;
  b.level = c.opt.maxLevel;
  b.bounces = c.opt.bounces;
  b.threshold = c.opt.threshold;
  b.progressive = true;
  b.skipHorizon = c.opt.skipHorizon;
  if (!parseBackFaceRule(c.opt.backFaces, &b.backFaces))
    fail(PPRT_ERROR_INVALID_ARGUMENT, "--back-faces must be shading or winding, got '" + c.opt.backFaces + "'");
  b.skipGrey = c.opt.skipGrey;
  b.skipUnoccluded = c.opt.skipUnoccluded;
  b.adaptive = c.opt.adaptive;
  b.reuseRays = c.opt.reuseRays;
  b.threads = c.threads;
}

namespace {
// The CPUs each rank of the node may use (sched_getaffinity), gathered over the node's communicator.
std::vector<std::vector<int>> nodeAffinity(MPI_Comm node, int ranks) {
  cpu_set_t own;
  CPU_ZERO(&own);
  if (sched_getaffinity(0, sizeof own, &own) != 0) {
    // No mask: every CPU the system has (as hardwareThreads() assumes then).
    for (int cpu = 0; cpu < hardwareThreads() && cpu < CPU_SETSIZE; ++cpu) CPU_SET(cpu, &own);
  }
  std::vector<cpu_set_t> all(static_cast<size_t>(ranks));
  MPI_Allgather(&own, int(sizeof own), MPI_BYTE, all.data(), int(sizeof own), MPI_BYTE, node);
  std::vector<std::vector<int>> cpus(static_cast<size_t>(ranks));
  for (size_t r = 0; r < all.size(); ++r)
    for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu)
      if (CPU_ISSET(cpu, &all[r])) cpus[r].push_back(cpu);
  return cpus;
}
}  // namespace

int runCluster(const ClusterOptions& options) { return runCluster(options, ClusterTesting{}); }

int runCluster(const ClusterOptions& options, const ClusterTesting& testing) {
  Context c;
  c.opt = RunOptions{options, testing};
  MPI_Comm_rank(MPI_COMM_WORLD, &c.rank);
  MPI_Comm_size(MPI_COMM_WORLD, &c.size);
  c.pid = int(getpid());
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  c.host = host;
  if (c.opt.mode != "v1" && c.opt.mode != "v2" && c.opt.mode != "auto") {
    if (c.rank == 0) std::fprintf(stderr, "pprt-cluster: error: --mode must be v1, v2 or auto\n");
    return 2;
  }
  if (c.opt.maxLevel < 0 || c.opt.maxLevel > kMaxLevel || c.opt.bounces < 0 || !(c.opt.threshold >= 0)) {
    if (c.rank == 0) std::fprintf(stderr, "pprt-cluster: error: --max-level 0..%d, --bounces >= 0, --threshold >= 0\n", kMaxLevel);
    return 2;
  }
  // Thread budget: the node's cores shared by the ranks on it, so P ranks on one machine do not
  // oversubscribe it; PoCL reads its pool size before the first OpenCL call, Embree gets it directly.
  // From every local rank's affinity mask (threadBudget): a bound rank's mask is already its own share.
  MPI_Comm node;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, c.rank, MPI_INFO_NULL, &node);
  MPI_Comm_size(node, &c.localRanks);
  int localRank = 0;
  MPI_Comm_rank(node, &localRank);
  const std::vector<std::vector<int>> masks = nodeAffinity(node, c.localRanks);
  MPI_Comm_free(&node);
  c.nodeCpus = nodeCpus(masks);
  c.threads = c.opt.threads > 0 ? c.opt.threads : threadBudget(masks, size_t(localRank));
  setenv("POCL_MAX_PTHREAD_COUNT", std::to_string(c.threads).c_str(), 1);
  // Errors come back as codes: a dead peer is reported with its rank, not as an abort inside MPI.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  MPI_Comm_dup(MPI_COMM_WORLD, &c.bcast);  // broadcasts never match point-to-point traffic
  MPI_Barrier(MPI_COMM_WORLD);
  c.t0 = wallMs();
  int rc = 0;
  try {
    if (c.size == 1) {
      prepareContext(c);
      rc = runSingleNode(c);
    } else if (c.rank == 0) {
      prepareContext(c);
      rc = runMaster(c);
    } else {
      rc = runWorker(c);  // prepares in its setup thread, so failures reach the master
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-cluster: error: rank %d (pid %d on %s): %s\n", c.rank, c.pid, c.host.c_str(), e.what());
    std::fflush(stderr);
    MPI_Abort(MPI_COMM_WORLD, 2);
  }
  // Shutdown: nobody sends any more; drain stray heartbeats, then a barrier, so MPI_Finalize finds
  // no endpoint with traffic in flight (UCX would wait for a peer already inside Finalize).
  auto drain = [&] {
    for (int quiet = 0; quiet < 20; ++quiet) {
      int flag = 0;
      MPI_Status st;
      while (MPI_Iprobe(MPI_ANY_SOURCE, kTagBeat, MPI_COMM_WORLD, &flag, &st) == MPI_SUCCESS && flag) {
        Header h;
        MPI_Recv(&h, int(sizeof h), MPI_BYTE, st.MPI_SOURCE, kTagBeat, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        quiet = 0;
      }
      nap();
    }
  };
  drain();
  MPI_Barrier(MPI_COMM_WORLD);
  drain();
  MPI_Comm_free(&c.bcast);
  return rc;
}

// One rank: the single-node bake (runBake) with the cluster's outputs, the P = 1 baseline.
int runSingleNode(Context& c) {
  std::map<std::string, std::string> cfg{{"threads", std::to_string(c.threads)}};
  auto dev = std::make_shared<ClDevice>(cfg, nullptr);
  std::vector<Publication> pubs;
  const double start = c.now();
  BakeCallbacks cb;
  cb.onLevel = [&](const std::shared_ptr<Transport>& t, const LevelReport& rep) {
    TransportFile f = transportFileOf(
        c.scene->positions, c.scene->normals, c.scene->triangles, t->level, t->channels, uint32_t(rep.bouncesRun),
        nlohmann::json{{"cluster_fingerprint", std::to_string(c.fingerprint)}, {"mode", "single"}}.dump());
    // Written from the mapped device buffer (as pprt bake's saveTransport): no host copy of T.
    t->withHostView([&](const float* data) {
      f.transportView = data;
      f.transportViewCount = t->floatCount();
      writeTransportFile(levelPath(c.opt.output, rep.level), f);
      if (rep.level == c.opt.maxLevel) writeTransportFile(c.opt.output, f);
    });
    const double now = start + rep.publishedMs;  // ready, as the cluster's times (the file follows)
    const double pub = now;
    c.interval(rep.level, "trace", 0, pub - rep.irMs - rep.dsMs - rep.traceMs, pub - rep.irMs - rep.dsMs);
    c.interval(rep.level, "master-ir", 0, pub - rep.irMs - rep.dsMs, pub);
    pubs.push_back({rep.level, int(rep.cells), "single", now});
    if (!c.opt.quiet)
      std::printf("level %d (%lld cells) ready at %.1f ms [single node]\n", rep.level, (long long)rep.cells, now);
    return true;
  };
  BakeResult res = runBake(dev, c.scene, c.bake, cb);
  const std::string prefix = c.opt.timeline.empty() ? stripExtension(c.opt.output) + ".timeline" : c.opt.timeline;
  writeTimelineCsv(prefix + ".csv", c.intervals);
  writePublicationsCsv(prefix + ".levels.csv", pubs);
  const std::string reportPath = c.opt.report.empty() ? stripExtension(c.opt.output) + ".report.json" : c.opt.report;
  nlohmann::json j = nlohmann::json::parse(res.reportJson);
  // runBake times its levels from its own start, after loading; the cluster's times (P >= 2 too)
  // start at the barrier before loading, so every published_ms here shares that origin.
  for (auto& L : j["levels"]) L["published_ms"] = L.value("published_ms", 0.0) + start;
  j["time_origin"] = "start barrier, before loading the scene";
  j["node_cpus"] = c.nodeCpus;
  j["final_transport_bytes"] = int64_t(c.channels) * int64_t(c.scene->vertexCount()) *
                               int64_t(cellCount(c.opt.maxLevel)) * int64_t(sizeof(float));
  j["ranks"] = 1;
  j["threads_per_rank"] = c.threads;
  j["publications"] = nlohmann::json::array();
  for (auto& p : pubs) j["publications"].push_back({{"level", p.level}, {"mode", p.mode}, {"ms", p.ms}});
  writeAtomically(reportPath, [&](const std::string& tmp) {
    FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) fail(PPRT_ERROR_IO, "cannot write " + reportPath);
    std::string s = j.dump(2);
    std::fwrite(s.data(), 1, s.size(), f);
    std::fclose(f);
  });
  return 0;
}

}  // namespace pprt::cluster
