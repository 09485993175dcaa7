// runBake: the single-node bake, its levels run by the level scheduler (progressive/scheduler.h)
// with a local backend: Embree traces on this process's threads, DS and IR on its device.
#include <cstdio>
#include <future>
#include <nlohmann/json.hpp>

#include "core/sysinfo.h"
#include "progressive/checkpoint.h"
#include "progressive/scheduler.h"
#include "transport/bake.h"
#include "visibility/visibility.h"

namespace pprt {

namespace {

// The single-node backend of the level scheduler (progressive/scheduler.h): traces with Embree on
// this process's threads, shades on the local device, publishes through the caller's onLevel and
// checkpoints each level's rays to a file (progressive/checkpoint.h).
class LocalLevels final : public LevelBackend {
public:
  LocalLevels(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, const SceneBvh& bvh, const BakeOptions& o,
              const BakeCallbacks& cb, uint32_t channels, int threads, const Timer& total, BakeResult& result)
      : dev_(dev), scene_(scene), bvh_(bvh), o_(o), cb_(cb), channels_(channels), threads_(threads), total_(total),
        result_(result), checkpoints_(o.progressive && !o.checkpoint.empty()),
        fingerprint_(checkpoints_ ? checkpointFingerprint(scene, o.skipHorizon, o.backFaces) : 0),
        irBuffers_(o.progressive ? newIrBuffers() : nullptr) {}

  // The levels to run: from 0 (one-shot: the level alone), or after the newest intact checkpoint
  // that matches this scene, reusing its rays.
  LevelPlan plan(bool overlap) {
    LevelPlan p;
    p.first = o_.progressive ? 0 : o_.level;
    p.last = o_.level;
    p.traceAhead = o_.progressive && overlap;
    if (!checkpoints_ || !o_.resume) return p;
    Visibility v;
    const int r = readNewestCheckpoint(o_.checkpoint, o_.level, fingerprint_, scene_, &v);
    if (r < 0) return p;
    p.resumed = std::make_shared<Visibility>(std::move(v));
    p.first = r + 1;
    result_.resumedFromLevel = r;
    return p;
  }

  std::shared_ptr<Visibility> trace(int level, const Visibility* previous) override {
    VisibilityOptions vo;
    vo.level = level;
    vo.threads = threads_;
    vo.skipHorizon = o_.skipHorizon;
    vo.backFaces = o_.backFaces;
    vo.previous = (o_.reuseRays && previous) ? previous : nullptr;
    vo.keepEntries = level < o_.level;  // only a next level reads I's entries
    // Finding near fields has a fixed cost that a one-shot bake at level 1 does not earn back (the
    // saving grows with the rays per vertex); a progressive bake finds them once for levels 1 to R.
    vo.nearField = o_.progressive || level >= 2;
    // Levels before the last keep their freed memory with the allocator for the next level, which
    // reuses it at once (cheaper than faulting fresh pages in); the last level, where the peak
    // comes, starts by handing back what they left and releases as it goes.
    vo.releaseMemory = !o_.progressive || level == o_.level;
    vo.spatialBlocks = !vo.releaseMemory;
    if (o_.progressive && level == o_.level && level > 0) releaseFreedMemory();
    if (cb_.live) {
      cb_.live->raysTraced = 0;
      vo.raysTraced = &cb_.live->raysTraced;
    }
    const BakeCallbacks& cb = cb_;
    if (cb.onProgress)
      vo.progress = [&cb, level](int64_t done, int64_t all) { return cb.onProgress(level, "trace", double(done), double(all)); };
    return std::make_shared<Visibility>(computeVisibility(scene_, bvh_, vo));
  }

  // DS and IR on the device, then the caller's onLevel; done when it returns.
  std::future<void> shade(int level, const std::shared_ptr<Visibility>& vis) override {
    if (level == o_.level) {
      // The last level's I is not needed once A is built (no later level reuses its rays): it was
      // not stored (keepEntries), or, resumed from a checkpoint, is released here.
      std::vector<OccludedEntry>().swap(vis->entries);
    }
    LevelReport rep = levelReportOf(*vis, channels_, o_.adaptive ? o_.threshold : 0.0);
    // The previous level's transport was published (the caller retained it if it wanted it).
    result_.transport.reset();
    std::shared_ptr<Transport> t;
    if (o_.compressKeep > 0 && level >= 3) {
      // DS runs per chunk inside IR: the mask and straddle lists stay until the level is shaded.
      t = shadeCompact(dev_, scene_, *vis, o_, channels_, rep, cb_, irBuffers_.get());
      std::vector<uint32_t>().swap(vis->occludedMask);
      std::vector<uint32_t>().swap(vis->straddleCells);
      std::vector<uint32_t>().swap(vis->straddleStart);
    } else {
      t = shadeDirect(dev_, scene_, *vis, channels_, rep);
      // Only DS reads the occlusion mask and the straddle lists (a next level reuses I's entries).
      std::vector<uint32_t>().swap(vis->occludedMask);
      std::vector<uint32_t>().swap(vis->straddleCells);
      std::vector<uint32_t>().swap(vis->straddleStart);
      if (level == o_.level) releaseFreedMemory();
      addInterreflections(dev_, scene_, vis->A, level, o_, channels_, *t, rep, cb_, irBuffers_.get());
      if (o_.compressKeep > 0) {  // a coarse level: small, compressed whole
        auto dense = t;
        t = compressTransport(*dense, {HaarBudget::Kind::Keep, std::min<double>(o_.compressKeep, dense->cells)});
      }
    }
    // A is this level's alone (the next level reuses I's entries, not A).
    vis->A = SparseRows();
    // The last level, where the peak comes, allocates its own (as a one-shot bake does).
    if (level + 1 >= o_.level) irBuffers_.reset();
    // A level before the last keeps A's pages for the next level's trace, which fills them at
    // once (cheaper than returning and faulting them back; the peak comes later, at the last
    // level, so keeping them does not raise it).
    if (level == o_.level) releaseFreedMemory();
    t->bounces = uint32_t(rep.bouncesRun);
    rep.transportBytes = int64_t(t->storedBytes());
    rep.peakRssBytes = peakRssBytes();
    rep.publishedMs = total_.ms();
    result_.levels.push_back(rep);
    result_.transport = t;
    if (cb_.onLevel && !cb_.onLevel(t, rep)) fail(PPRT_ERROR_CANCELLED, "bake cancelled after level " + std::to_string(level));
    // Published and not the last: the caller retained it if it wanted it.
    if (level < o_.level) result_.transport.reset();
    std::promise<void> done;
    done.set_value();
    return done.get_future();
  }

  // Written while the next level is traced (it only reads I, as the trace does).
  void checkpoint(int level, const std::shared_ptr<const Visibility>& vis) override {
    if (!checkpoints_) return;
    if (checkpointWrite_.valid()) checkpointWrite_.get();
    const std::string path = checkpointPath(o_.checkpoint, level);
    const uint64_t fingerprint = fingerprint_;
    checkpointWrite_ = std::async(std::launch::async, [vis, path, fingerprint] { writeCheckpoint(path, *vis, fingerprint); });
  }

  // The bake is complete: its checkpoints are no longer needed.
  void finish() {
    if (checkpointWrite_.valid()) checkpointWrite_.get();
    if (checkpoints_) removeCheckpoints(o_.checkpoint, o_.level);
  }

private:
  const std::shared_ptr<ClDevice>& dev_;
  const SceneData& scene_;
  const SceneBvh& bvh_;
  const BakeOptions& o_;
  const BakeCallbacks& cb_;
  const uint32_t channels_;
  const int threads_;
  const Timer& total_;
  BakeResult& result_;
  const bool checkpoints_;
  const uint64_t fingerprint_;
  std::shared_ptr<IrBuffers> irBuffers_;
  std::future<void> checkpointWrite_;
};

}  // namespace

BakeResult runBake(const std::shared_ptr<ClDevice>& dev, const std::shared_ptr<const SceneData>& scenePtr,
                   const BakeOptions& o, const BakeCallbacks& cb) {
  Timer total;
  const SceneData& scene = *scenePtr;
  if (o.level < 0 || o.level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel));
  if (o.bounces < 0) fail(PPRT_ERROR_INVALID_ARGUMENT, "bounces must be >= 0");
  if (!(o.threshold >= 0)) fail(PPRT_ERROR_INVALID_ARGUMENT, "threshold must be >= 0");
  double budget = o.maxMemory > 0 ? o.maxMemory : 0.8 * double(physicalMemoryBytes());
  const bool overlap = o.overlap < 0 ? !dev->isCpu() : o.overlap != 0;
  BakeOptions resolved = o;
  resolved.overlap = overlap ? 1 : 0;
  int64_t estimate = estimateBakeBytes(scene, resolved);
  if (double(estimate) > budget)
    fail(PPRT_ERROR_OUT_OF_MEMORY, "the bake needs about " + std::to_string(estimate >> 20) + " MiB, above the budget of " +
                                       std::to_string(int64_t(budget) >> 20) +
                                       " MiB (max_memory); use a lower level or RGB->grey albedo");
  const uint32_t channels = (o.skipGrey && scene.greyAlbedo()) ? 1u : 3u;
  const int threads = o.threads > 0 ? o.threads : dev->threads();

  Timer bvhTimer;
  SceneBvh bvh(dev->embree(), scene, o.progressive ? RTC_BUILD_QUALITY_MEDIUM : RTC_BUILD_QUALITY_HIGH);
  double bvhMs = bvhTimer.ms();
  std::string embreeError = dev->takeEmbreeError();
  if (!embreeError.empty()) fail(PPRT_ERROR_EMBREE, embreeError);

  BakeResult result;
  LocalLevels levels(dev, scene, bvh, o, cb, channels, threads, total, result);
  runLevels(levels, levels.plan(overlap));
  levels.finish();

  nlohmann::json j;
  j["vertices"] = scene.vertexCount();
  j["triangles"] = scene.triangleCount();
  j["input_triangles"] = scene.inputTriangles;
  j["unreferenced_vertices"] = scene.unreferencedVertices;
  j["degenerate_triangles"] = scene.degenerateTriangles;
  j["channels"] = channels;
  j["grey_albedo"] = scene.greyAlbedo();
  j["bvh_ms"] = bvhMs;
  j["threads"] = threads;
  j["device"] = dev->name();
  j["options"] = {{"level", o.level},           {"bounces", o.bounces},           {"threshold", o.threshold},
                  {"progressive", o.progressive}, {"overlap", overlap},           {"skip_horizon", o.skipHorizon},
                  {"skip_grey", o.skipGrey},     {"skip_unoccluded", o.skipUnoccluded}, {"adaptive", o.adaptive},
                  {"reuse_rays", o.reuseRays},   {"back_faces", backFaceRuleName(o.backFaces)}};
  j["overlap_option"] = o.overlap < 0 ? "auto" : (o.overlap ? "on" : "off");
  j["memory_estimate_bytes"] = estimate;
  j["resumed_from_level"] = result.resumedFromLevel;
  j["levels"] = nlohmann::json::array();
  for (auto& r : result.levels) j["levels"].push_back(levelReportJson(r));
  j["total_ms"] = total.ms();
  j["peak_rss_bytes"] = peakRssBytes();
  result.reportJson = j.dump(2);
  if (result.transport) result.transport->report = result.reportJson;
  return result;
}

}  // namespace pprt
