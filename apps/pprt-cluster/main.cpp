// pprt-cluster: the progressive bake on an MPI cluster (rank 0 = master), plus helpers.
//   mpiexec -n P pprt-cluster MESH --max-level R --bounces N --mode v1|v2|auto -o T.pprt
//   pprt-cluster compare A.pprt B.pprt [--tolerance 1e-6]
//   pprt-cluster make-scene sphere|sphere-plane|box|bunny-plane:PATH -o scene.ply [--detail N]
//   mpiexec -n 3 pprt-cluster selftest-comm [--bytes N]
//   pprt-cluster predict T.report.json --nodes 12 --link-mbs 117 --threads-per-node 4 --levels 0 4
// The cluster layer (lib/cluster) is this tool's library: it sits on the engine's internals, which
// the public C API does not expose (vertex-range visibility, shading of gathered visibility).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>

#include "cluster/cluster.h"
#include "cluster/testing.h"

int main(int argc, char** argv) {
  using namespace pprt::cluster;
  keepRank();
  CLI::App app{"pprt-cluster: progressive precomputed radiance transfer on an MPI cluster"};
  ClusterOptions o;
  ClusterTesting t;  // tests, tuning and measurement (cluster/testing.h)
  app.add_option("mesh", o.mesh, "input mesh (PLY, OBJ, OFF, STL); every rank reads it");
  app.add_option("-o,--output", o.output, "output transport (.pprt); every level also as T.L{r}.pprt")->capture_default_str();
  app.add_option("--max-level,--level", o.maxLevel, "last direction level r (6*4^r cells)")->capture_default_str()->check(CLI::Range(0, 7));
  app.add_option("--bounces", o.bounces, "IR bounce cap")->capture_default_str()->check(CLI::Range(0, 1000));
  app.add_option("--threshold", o.threshold, "a chunk stops when a bounce adds less than this fraction of its energy")->capture_default_str();
  app.add_option("--mode", o.mode, "v1 (IR on the workers), v2 (IR on the master), auto (the model picks the last level's)")
      ->capture_default_str()->check(CLI::IsMember({"v1", "v2", "auto"}));
  app.add_option("--albedo", o.albedo, "one albedo R,G,B (default: file colours, else 0.8)");
  app.add_option("--env", o.env, "relight each level under this environment to radiance.L{r}.ply");
  app.add_option("--env-layout", o.envLayout, "environment layout")->capture_default_str();
  app.add_option("--radiance-out", o.radianceOut, "with --env: radiance PLY name (per level .L{r})")->capture_default_str();
  app.add_option("--threads", o.threads, "threads per rank (0 = the node's cores / ranks on the node)")->capture_default_str();
  app.add_option("--back-faces", o.backFaces,
                 "which side of a hit surface reflects: shading (the shading normal's) or winding (the triangle's)")
      ->capture_default_str()
      ->check(CLI::IsMember({"shading", "winding"}));
  app.add_flag("--resume", o.resume, "continue after the last intact level file of a failed run");
  app.add_option("--timeline", o.timeline,
                 "prefix of the timeline CSV and the levels CSV (default: OUTPUT.timeline; plot: bench/plot_timeline.py)");
  app.add_option("--report", o.report, "JSON report (default: OUTPUT.report.json)");
  bool noCompress = false, noAdaptive = false, noSkipHorizon = false, noSkipGrey = false, noSkipUnoccluded = false, noReuse = false;
  std::string compress = "auto";
  app.add_option("--compress", compress,
                 "zlib for broadcasts: auto (whichever the broadcast model says is faster on this run's measured "
                 "link), on, off")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  app.add_flag("--no-compress", noCompress, "the same as --compress off");
  app.add_flag("-q,--quiet", o.quiet, "print nothing but errors");
  app.add_option("--heartbeat-timeout", o.heartbeatTimeout, "seconds of silence after which a rank is declared dead")->capture_default_str();
  // Measurement, tuning and tests (cluster/testing.h); the test hooks are hidden from --help.
  const std::string measurement = "Measurement (switch a skip off)", tuning = "Tuning";
  app.add_flag("--no-adaptive", noAdaptive, "run every bounce up to --bounces")->group(measurement);
  app.add_flag("--no-skip-horizon", noSkipHorizon, "trace cells below the horizon too")->group(measurement);
  app.add_flag("--no-skip-grey", noSkipGrey, "three channels for a grey albedo")->group(measurement);
  app.add_flag("--no-skip-unoccluded", noSkipUnoccluded, "run IR even when nothing is occluded")->group(measurement);
  app.add_flag("--no-reuse-rays", noReuse, "retrace every level's rays")->group(measurement);
  app.add_option("--task-factor", t.taskFactor, "task size = remaining / (factor * workers)")->capture_default_str()->group(tuning);
  app.add_option("--task-min", t.taskMin, "smallest task (vertices)")->capture_default_str()->group(tuning);
  app.add_option("--block-bytes", t.blockBytes, "broadcast block size")->capture_default_str()->group(tuning);
  app.add_option("--max-message", t.maxMessageBytes, "tests: largest single MPI message in bytes")->group("");
  app.add_option("--shuffle-tasks", t.shuffleSeed, "tests: hand tasks out in a seeded random order")->group("");
  app.add_option("--inject-fault", t.injectFault, "tests: rank=R,kind=error|opencl|kill|hang[,level=L][,task=N]")->group("");
  app.add_option("--test-load-delay-ms", t.loadDelayMs, "tests: sleep before loading the scene")->group("");

  std::string ca, cb;
  double tolerance = 1e-6;
  CLI::App* compare = app.add_subcommand("compare", "max relative difference of two .pprt files (exit 1 above --tolerance)");
  compare->add_option("a", ca)->required();
  compare->add_option("b", cb)->required();
  compare->add_option("--tolerance", tolerance)->capture_default_str();
  std::string kind, scenePath;
  int detail = 1;
  CLI::App* make = app.add_subcommand("make-scene", "write a procedural scene: sphere, sphere-plane, box, bunny-plane:PATH");
  make->add_option("kind", kind)->required();
  make->add_option("-o,--output", scenePath)->required();
  make->add_option("--detail", detail)->capture_default_str();
  uint64_t testBytes = 3000000;
  CLI::App* self = app.add_subcommand("selftest-comm", "MPI: broadcast (zlib and raw) and chunked p2p round trip");
  self->add_option("--bytes", testBytes)->capture_default_str();
  std::string reportPath, predictOut;
  int nodes = 12;
  double linkMBs = 117, threadsPerNode = 4;
  std::vector<int> levelRange{0, 4};
  CLI::App* predict = app.add_subcommand("predict", "the threshold model's times for another cluster, from a run's report");
  predict->add_option("report", reportPath)->required();
  predict->add_option("--nodes", nodes)->capture_default_str();
  predict->add_option("--link-mbs", linkMBs, "link bandwidth, MB/s (Gigabit Ethernet: 117)")->capture_default_str();
  predict->add_option("--threads-per-node", threadsPerNode)->capture_default_str();
  predict->add_option("--levels", levelRange)->expected(2);
  predict->add_option("--json", predictOut, "also write the prediction as JSON");
  CLI11_PARSE(app, argc, argv);
  o.compress = noCompress || compress == "off" ? 0 : compress == "on" ? 1 : -1;
  t.adaptive = !noAdaptive;
  t.skipHorizon = !noSkipHorizon;
  t.skipGrey = !noSkipGrey;
  t.skipUnoccluded = !noSkipUnoccluded;
  t.reuseRays = !noReuse;
  try {
    if (*compare) return compareTransports(ca, cb, tolerance);
    if (*make) {
      makeScene(kind, scenePath, detail);
      return 0;
    }
    if (*predict) {
      std::string j = predictSetup(reportPath, nodes, linkMBs, threadsPerNode, levelRange[0], levelRange[1]);
      if (!predictOut.empty()) std::ofstream(predictOut) << j << "\n";
      return 0;
    }
    MpiSession mpi(&argc, &argv);
    if (*self) {
      // Small defaults, so the self-test crosses block and message boundaries.
      const ClusterTesting defaults;
      return selfTestComm(testBytes, t.blockBytes == defaults.blockBytes ? 256 << 10 : t.blockBytes,
                          t.maxMessageBytes == defaults.maxMessageBytes ? 100000 : t.maxMessageBytes);
    }
    if (o.mesh.empty()) {
      if (mpi.rank() == 0) std::fprintf(stderr, "pprt-cluster: error: no mesh given (see --help)\n");
      return 2;
    }
    return runCluster(o, t);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-cluster: error: %s\n", e.what());
    return 1;
  }
}
