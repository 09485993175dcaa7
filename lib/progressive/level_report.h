// What one level of a bake did (rays, occlusion, IR, times, memory), filled the same way by the
// single-node bake and the cluster master, and its one JSON form (the report's "levels" entries).
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

namespace pprt {

struct Visibility;

struct LevelReport {
  int level = 0;
  int64_t cells = 0, raysTraced = 0, raysReused = 0, cellsBelowHorizon = 0, occludedRays = 0, backFaceHits = 0;
  int64_t rowsWithOcclusion = 0, irRows = 0, nnzBeforeMerge = 0, nnz = 0;
  int64_t nearFieldRays = 0;  // traced rays started past their vertex's free near field
  int bouncesRun = 0;
  std::vector<double> bounceEnergy;     // sum over T_b (b = 0: direct)
  // IR runs in chunks of cells, each stopping on its own (adaptive): bounceChunks[b] chunks ran
  // bounce b, of irChunks, so a late bounce's energy sums fewer chunks than an early one's.
  std::vector<int> bounceChunks;
  int irChunks = 0;
  double traceMs = 0, mergeMs = 0, dsMs = 0, irMs = 0, publishedMs = 0;
  bool irSkipped = false;
  int channels = 1;
  double threshold = 0;                 // the adaptive stop's threshold (0: adaptive off)
  int64_t transportBytes = 0, visibilityBytes = 0, peakRssBytes = 0;
};

// A level's report as far as its visibility tells (DS, IR and publication fill the rest).
// threshold: the adaptive stop's, 0 when adaptive is off.
LevelReport levelReportOf(const Visibility& vis, uint32_t channels, double threshold);

// The report's JSON object for one level; the cluster adds its own keys (mode, passes, model).
nlohmann::json levelReportJson(const LevelReport& report);

}  // namespace pprt
