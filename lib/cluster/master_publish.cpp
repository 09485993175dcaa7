// Publication: each level's transport recorded when ready and written by a writer thread in level
// order (T.L{r}.pprt, the output, radiance PLYs), and the end: timeline CSVs, publications, report.
#include "cluster/master.h"

namespace pprt::cluster {

using json = nlohmann::json;

std::shared_ptr<const std::vector<float>> Master::lastTransport() {
  std::lock_guard<std::mutex> g(pubLock_);
  return lastT_;
}

// The level's transport is complete on the master (the paper's publication instant, Table 2):
// record it, then write it in a writer thread (level order), so disk time never holds the master's
// next IR back. The file is written atomically; the last level's is copied to the output name.
void Master::publish(size_t idx, std::shared_ptr<const std::vector<float>> host, std::shared_ptr<Transport> onDevice) {
  const double ready = c_.now();
  const size_t floats = host ? host->size() : onDevice->floatCount();
  LevelRun snapshot;
  {
    std::lock_guard<std::mutex> g(pubLock_);
    LevelRun& L = levelRuns_[idx];
    L.readyMs = ready;
    L.rep.publishedMs = ready;
    L.rep.transportBytes = int64_t(floats * sizeof(float));
    L.rep.peakRssBytes = peakRssBytes();
    pubs_.push_back({L.level, int(cellCount(L.level)), L.mode, ready});
    // Kept for the last level's model (its compression samples); the last level needs none after it.
    if (L.level < c_.opt.maxLevel)
      lastT_ = host;
    else
      lastT_.reset();
    snapshot = L;
  }
  const int r = snapshot.level;
  log("level %d (%d cells) ready at %.1f ms [%s]: %lld rays traced, %lld reused, %d bounces -> %s\n", r,
      int(cellCount(r)), ready, snapshot.mode.c_str(), (long long)snapshot.rep.raysTraced,
      (long long)snapshot.rep.raysReused, snapshot.rep.bouncesRun, levelPath(c_.opt.output, r).c_str());
  std::lock_guard<std::mutex> g(writerLock_);  // publish runs on the V2 job's thread too
  std::shared_future<void> before = writer_;
  // The task drops what it holds once written: std::async keeps the callable until the future's
  // state goes, and each task holds the one before, so captures kept would pin every level's T.
  writer_ = std::async(std::launch::async, [this, idx, snapshot, host = std::move(host), onDevice, before]() mutable {
              if (before.valid()) before.get();
              before = std::shared_future<void>();
              writeLevel(idx, snapshot, host.get(), onDevice.get());
              host.reset();
              onDevice.reset();
            }).share();
}

void Master::writeLevel(size_t idx, const LevelRun& snapshot, const std::vector<float>* host, Transport* onDevice) {
  const double s = c_.now();
  const int r = snapshot.level;
  json j = levelJson(snapshot);
  j["cluster_fingerprint"] = fingerprintText();
  TransportFile f = transportFileOf(c_.scene->positions, c_.scene->normals, c_.scene->triangles, uint32_t(r),
                                    c_.channels, uint32_t(snapshot.rep.bouncesRun), j.dump(2));
  const std::string path = levelPath(c_.opt.output, r);
  // Written from the level's floats, not a copy of them: the host's, or the mapped device buffer.
  const size_t floats = host ? host->size() : onDevice->floatCount();
  auto write = [&](const float* data) {
    f.transportView = data;
    f.transportViewCount = floats;
    writeTransportFile(path, f);
  };
  if (host)
    write(host->data());
  else
    onDevice->withHostView(write);
  if (r == c_.opt.maxLevel) {
    // The output is the last level's file: copied, not compressed a second time.
    writeAtomically(c_.opt.output, [&](const std::string& tmp) {
      std::ifstream in(path, std::ios::binary);
      std::ofstream out(tmp, std::ios::binary);
      out << in.rdbuf();
      out.flush();
      if (!in || !out) fail(PPRT_ERROR_IO, "cannot copy " + path + " to " + c_.opt.output);
    });
  }
  const double written = c_.now();
  c_.interval(r, "publish", 0, s, written);
  if (!envLevels_.empty()) {
    std::unique_ptr<Transport> own;
    if (!onDevice) {
      own = std::make_unique<Transport>(dev_, uint32_t(nv_), uint32_t(r), c_.channels);
      own->write(host->data());
      onDevice = own.get();
    }
    std::vector<float> rgb = relightHost(*onDevice, envLevels_[size_t(r)]);
    writeRadiancePly(levelPath(c_.opt.radianceOut, r), c_.scene->positions, c_.scene->normals, c_.scene->triangles, rgb);
  }
  {
    std::lock_guard<std::mutex> g(pubLock_);
    levelRuns_[idx].publishedMs = written;
    writtenLevel_ = std::max(writtenLevel_, r);
  }
  {
    // Level r's rays, if the scheduler checkpointed them before its file was written.
    std::lock_guard<std::mutex> g(ckptLock_);
    startCheckpointsLocked(r);
  }
  {
    std::lock_guard<std::mutex> g(fitLock_);
    fitPublish_.add(1, double(floats) * 4, written - s);
  }
}

std::shared_future<void> Master::currentWriter() {
  std::lock_guard<std::mutex> g(writerLock_);
  return writer_;
}

void Master::waitWriter() {
  std::shared_future<void> w = currentWriter();
  if (!w.valid()) return;
  while (w.wait_for(std::chrono::milliseconds(2)) != std::future_status::ready) pump();
  try {
    w.get();
  } catch (const std::exception& e) {
    fatal(std::string("rank 0 (the master) could not write a level: ") + e.what());
  }
}

nlohmann::json Master::levelJson(const LevelRun& L) const {
  // The single-node bake's keys, then what only a cluster level has.
  json j = levelReportJson(L.rep);
  j["mode"] = L.mode;
  j["chunk_bounces"] = L.shape.chunkBounces;
  j["start_ms"] = L.startMs;
  j["trace_end_ms"] = L.traceEndMs;
  j["ready_ms"] = L.readyMs;
  j["written_ms"] = L.publishedMs;
  j["level_ms"] = L.readyMs - L.startMs;
  j["master_ds_ir_ms"] = L.masterMs;
  j["vis_bytes"] = L.shape.visBytes;
  json passes = json::array();
  for (const PassStat& p : L.passes) {
    json q = {{"pass", p.name}, {"bounce", p.bounce}, {"tasks", p.tasks}, {"wall_ms", p.endMs - p.startMs},
              {"worker_compute_ms", p.computeMs}};
    if (p.tasks > 0) {
      double wall = (p.endMs - p.startMs) * W_;
      q["compute_to_communication"] = wall > p.computeMs ? p.computeMs / (wall - p.computeMs) : 1e9;
    }
    if (p.bcast.rawBytes > 0)
      q["bcast"] = {{"raw_bytes", p.bcast.rawBytes}, {"sent_bytes", p.bcast.sentBytes},
                    {"ratio", double(p.bcast.rawBytes) / double(std::max<uint64_t>(1, p.bcast.sentBytes))},
                    {"compress_ms", p.bcast.compressMs}, {"wall_ms", p.bcast.wallMs}, {"blocks", p.bcast.blocks}};
    if (p.decompressMs > 0) q["worker_decompress_ms"] = p.decompressMs;
    passes.push_back(q);
  }
  j["passes"] = passes;
  if (L.predicted || L.decided) {
    json m;
    if (L.predicted) {
      m["forecast_v1"] = L.v1.json();
      m["forecast_v2"] = L.v2.json();
      m["forecast_shape"] = {{"rays_traced", L.forecastShape.raysTraced}, {"occluded_cell_fraction", L.forecastShape.occludedFraction},
                             {"nnz", L.forecastShape.nnz}, {"chunk_bounces", L.forecastShape.chunkBounces}};
    }
    if (L.decided) {
      m["after_trace_v1"] = L.v1Rest.json();
      m["after_trace_v2"] = L.v2Rest.json();
      m["costs"] = L.costs.json();
      m["actual_after_trace_ms"] = L.readyMs - L.decideMs;
    }
    m["actual_total_ms"] = L.readyMs - L.startMs;
    j["model"] = m;
  }
  return j;
}

void Master::finish() {
  stopping_ = true;  // no heartbeats once workers stop listening (see runCluster's shutdown)
  for (int w : waiting_) {
    Header h;
    h.kind = kStop;
    link_.send(w, kTagDown, h);
  }
  std::vector<Interval> all;
  {
    std::lock_guard<std::mutex> g(c_.lock);
    all = c_.intervals;
  }
  for (int got = 0; got < W_; ++got) {
    Header h;
    int from = 0;
    Bytes p;
    nextUp(&h, &from, &p);
    if (h.kind != kTimeline) fatal("unexpected message from " + who(from) + " at the end");
    ByteReader rd(p, "timeline");
    uint64_t n = rd.get<uint64_t>();
    for (uint64_t i = 0; i < n; ++i) {
      Interval iv;
      iv.rank = from;
      iv.level = rd.get<int>();
      iv.bounce = rd.get<int>();
      iv.pass = rd.getString();
      iv.startMs = rd.get<double>();
      iv.endMs = rd.get<double>();
      all.push_back(iv);
    }
    info_[size_t(from)].doing = "finished";
    info_[size_t(from)].lastHeard = 1e300;  // done: no more heartbeats expected
  }
  std::sort(all.begin(), all.end(),
            [](const Interval& a, const Interval& b) { return a.rank != b.rank ? a.rank < b.rank : a.startMs < b.startMs; });
  const std::string prefix = c_.opt.timeline.empty() ? stripExtension(c_.opt.output) + ".timeline" : c_.opt.timeline;
  std::vector<Publication> pubs;
  {
    std::lock_guard<std::mutex> g(pubLock_);
    pubs = pubs_;
  }
  writeTimelineCsv(prefix + ".csv", all);
  writePublicationsCsv(prefix + ".levels.csv", pubs);
  json j;
  j["ranks"] = c_.size;
  j["threads_per_rank"] = c_.threads;
  j["ranks_on_master_node"] = c_.localRanks;
  j["node_cpus"] = c_.nodeCpus;
  j["time_origin"] = "start barrier, before loading the scene";
  j["vertices"] = nv_;
  j["triangles"] = c_.scene->triangleCount();
  j["channels"] = c_.channels;
  j["mode"] = c_.opt.mode;
  j["max_level"] = c_.opt.maxLevel;
  j["bounces"] = c_.bake.bounces;
  j["threshold"] = c_.bake.threshold;
  j["back_faces"] = backFaceRuleName(c_.bake.backFaces);
  j["compress"] = c_.opt.compress < 0 ? "auto" : c_.opt.compress ? "on" : "off";
  if (c_.opt.compress < 0) {
    json chosen;
    const char* names[] = {"A", "T0", "T_b"};
    for (int k = 0; k < 3; ++k)
      if (autoCompress_[k] >= 0) chosen[names[k]] = autoCompress_[k] == 1;
    j["compress_chosen"] = chosen;
  }
  j["setup_ms"] = setupMs_;
  // The master's memory: its whole-process peak against the final transport (at most 2x: issue 22,
  // bench/cluster_master_peak.sh), and what it held before the levels began.
  j["peak_rss_bytes"] = peakRssBytes();
  j["rss_before_levels_bytes"] = rssBeforeLevels_;
  j["final_transport_bytes"] =
      int64_t(c_.channels) * int64_t(nv_) * int64_t(cellCount(c_.opt.maxLevel)) * int64_t(sizeof(float));
  j["resumed_from_level"] = resumedFrom_;
  j["calibration"] = {{"bcast_mb_per_s", costs_.bcastBytesPerMs / 1e3}, {"p2p_mb_per_s", costs_.p2pBytesPerMs / 1e3}};
  j["costs"] = currentCosts().json();
  json levels = json::array(), shapes = json::array();
  for (const LevelRun& L : levelRuns_) {
    levels.push_back(levelJson(L));
    LevelShape s = L.shape;
    if (L.mode == "V2") estimateBounces(s, L.rep);
    shapes.push_back({{"level", s.level}, {"vertices", s.vertices}, {"cells", s.cells}, {"channels", s.channels},
                      {"rays_traced", s.raysTraced}, {"rays_tested", s.raysTested},
                      {"occluded_fraction", s.occludedFraction}, {"rows_A", s.rowsA}, {"nnz", s.nnz},
                      {"chunks", s.chunks}, {"chunk_bounces", s.chunkBounces},
                      {"active_per_bounce", s.activePerBounce}, {"vis_bytes", s.visBytes}});
  }
  j["levels"] = levels;
  j["shapes"] = shapes;
  j["publications"] = json::array();
  for (const Publication& p : pubs) j["publications"].push_back({{"level", p.level}, {"mode", p.mode}, {"ms", p.ms}});
  const std::string reportPath = c_.opt.report.empty() ? stripExtension(c_.opt.output) + ".report.json" : c_.opt.report;
  writeAtomically(reportPath, [&](const std::string& tmp) {
    FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) fail(PPRT_ERROR_IO, "cannot write " + reportPath);
    std::string s = j.dump(2);
    std::fwrite(s.data(), 1, s.size(), f);
    if (std::fclose(f) != 0) fail(PPRT_ERROR_IO, "cannot write " + reportPath);
  });
  if (!c_.opt.quiet) {
    std::printf("level  directions  mode  ready (ms)\n");
    for (const Publication& p : pubs) std::printf("%5d  %10d  %4s  %14.1f\n", p.level, p.cells, p.mode.c_str(), p.ms);
    std::printf("timeline: %s.csv; levels: %s.levels.csv; report: %s\nwrote %s\n", prefix.c_str(), prefix.c_str(),
                reportPath.c_str(), c_.opt.output.c_str());
    std::fflush(stdout);
  }
  link_.flush(30, nullptr);
}

}  // namespace pprt::cluster
