#include "progressive/level_report.h"

#include "visibility/visibility.h"

namespace pprt {

LevelReport levelReportOf(const Visibility& vis, uint32_t channels, double threshold) {
  LevelReport rep;
  rep.level = vis.level;
  rep.cells = vis.cells;
  rep.raysTraced = vis.raysTraced;
  rep.raysReused = vis.raysReused;
  rep.nearFieldRays = vis.nearFieldRays;
  rep.cellsBelowHorizon = vis.cellsBelowHorizon;
  rep.occludedRays = vis.occludedRays;
  rep.backFaceHits = vis.backFaceHits;
  rep.rowsWithOcclusion = vis.rowsWithOcclusion;
  rep.traceMs = vis.traceMs;
  rep.mergeMs = vis.mergeMs;
  rep.channels = int(channels);
  rep.threshold = threshold;
  rep.visibilityBytes = int64_t(vis.bytes());
  return rep;
}

nlohmann::json levelReportJson(const LevelReport& r) {
  nlohmann::json j;
  j["level"] = r.level;
  j["cells"] = r.cells;
  j["rays_traced"] = r.raysTraced;
  j["rays_reused"] = r.raysReused;
  j["near_field_rays"] = r.nearFieldRays;
  j["cells_below_horizon_skipped"] = r.cellsBelowHorizon;
  j["occluded_rays"] = r.occludedRays;
  j["back_face_hits"] = r.backFaceHits;
  double tested = double(r.raysTraced + r.raysReused);
  j["occluded_fraction"] = tested > 0 ? double(r.occludedRays) / tested : 0.0;
  j["rows_with_occlusion"] = r.rowsWithOcclusion;
  j["ir_rows"] = r.irRows;
  j["ir_nnz_before_merge"] = r.nnzBeforeMerge;
  j["ir_nnz"] = r.nnz;
  j["ir_skipped"] = r.irSkipped;
  j["bounces_run"] = r.bouncesRun;
  j["bounce_energy"] = r.bounceEnergy;
  if (r.irChunks > 0) {
    j["ir_chunks"] = r.irChunks;
    j["bounce_chunks"] = r.bounceChunks;
  }
  std::vector<double> rel;
  double total = 0;
  for (double e : r.bounceEnergy) total += e;
  for (double e : r.bounceEnergy) rel.push_back(total > 0 ? e / total : 0.0);
  j["bounce_energy_fraction"] = rel;
  // Stopped by the cap rather than the threshold: estimate what the remaining bounces would add
  // from the last two (a geometric tail, ratio q = E_b / E_{b-1}).
  const size_t nb = r.bounceEnergy.size();
  bool capped = !r.irSkipped && nb >= 2 && total > 0 && r.bounceEnergy[nb - 1] > r.threshold * total;
  j["stopped_at_bounce_cap"] = capped;
  // With a single bounce there is no ratio: the next bounce is taken to be as large as the last.
  double left = capped ? r.bounceEnergy[nb - 1] / total : 0.0;
  if (capped && nb >= 3 && r.bounceEnergy[nb - 2] > 0) {
    double q = r.bounceEnergy[nb - 1] / r.bounceEnergy[nb - 2];
    left = q < 1 ? r.bounceEnergy[nb - 1] * q / (1 - q) / total : -1.0;  // -1: not converging
  }
  j["energy_left_fraction_estimate"] = left;
  j["channels"] = r.channels;
  j["trace_ms"] = r.traceMs;
  j["merge_ms"] = r.mergeMs;
  j["ds_ms"] = r.dsMs;
  j["ir_ms"] = r.irMs;
  j["published_ms"] = r.publishedMs;
  j["transport_bytes"] = r.transportBytes;
  j["visibility_bytes"] = r.visibilityBytes;
  j["peak_rss_bytes"] = r.peakRssBytes;
  return j;
}

}  // namespace pprt
