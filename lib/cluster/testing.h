// pprt-cluster's test hooks, tuning knobs and measurement switches: for the tests and the benchmarks
// (pprt-cluster's flags in its "Tuning" and "Measurement" groups, and hidden ones), not product
// options. A product run uses the defaults (runCluster(options) in cluster.h).
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>

#include "cluster/cluster.h"

namespace pprt::cluster {

struct ClusterTesting {
  // Measurement: switch one of the bake's skips off (as pprtToolsSetBakeMeasurement does for one node).
  bool adaptive = true, skipHorizon = true, skipGrey = true, skipUnoccluded = true, reuseRays = true;
  // Tuning.
  size_t maxMessageBytes = size_t(1) << 30;  // p2p chunk size (tests lower it to exercise chunking)
  size_t blockBytes = size_t(4) << 20;       // broadcast block size
  double taskFactor = 2;                     // task size = remaining / (factor * workers)
  uint64_t taskMin = 64;                     // smallest task (vertices)
  // Test hooks.
  uint64_t shuffleSeed = 0;  // hand tasks out in a seeded random order (0: in order)
  std::string injectFault;   // "rank=2,kind=error|opencl|kill|hang[,level=L][,task=N]"
  double loadDelayMs = 0;    // sleep before loading the scene (every rank): the clock's origin precedes it
};

// runCluster with test hooks, tuning or measurement switches set.
int runCluster(const ClusterOptions& options, const ClusterTesting& testing);

}  // namespace pprt::cluster
