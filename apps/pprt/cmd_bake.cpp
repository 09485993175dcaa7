// pprt bake MESH -o T.pprt: one level, or every level 0..R with --progressive.
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>

#include "cli.h"

namespace cli {

namespace {

struct BakeArgs {
  std::string mesh, output, albedo, radianceOut = "radiance.ply", reportPath, device, backFaces = "shading";
  int level = 4, bounces = 8, threads = 0;
  double threshold = 1e-3, maxMemoryGiB = 0;
  bool progressive = false, overlap = false, noOverlap = false, quiet = false, resume = false;
  bool noSkipHorizon = false, noSkipGrey = false, noSkipUnoccluded = false, noAdaptive = false, noReuse = false;
  EnvOptions env;
  CompressOptions compress;  // write (and relight) every level compact
};

struct LevelWriter {
  BakeArgs* args;
  pprt::DeviceRef* dev;
  pprt::EnvironmentRef* env;
  Progress* progress;
  std::string error;  // what went wrong in onLevel (no exception may cross back into the library)
  pprt::TransportRef last;  // the last level's compact transport (with --compress-*)
};

int onLevelUnchecked(LevelWriter* w, PPRTTransport transport, const PPRTLevelInfo* info);

int onLevel(void* user, PPRTTransport transport, const PPRTLevelInfo* info) {
  auto* w = static_cast<LevelWriter*>(user);
  try {
    return onLevelUnchecked(w, transport, info);
  } catch (const std::exception& e) {
    w->error = e.what();
    return 0;  // cancels the bake; runBake reports the error
  }
}

int onLevelUnchecked(LevelWriter* w, PPRTTransport transport, const PPRTLevelInfo* info) {
  w->progress->finish();
  pprtRetainTransport(transport);
  pprt::TransportRef t(transport);
  std::string path = levelPath(w->args->output, info->level);
  // The last level is written once the bake returns, as T.pprt with the whole report, and T.L{R}.pprt
  // becomes a second name of that file (runBake below).
  if (w->args->compress.error > 0) t = w->args->compress.apply(t, true);
  if (info->level != w->args->level) pprt::check(pprtSaveTransport(t.get(), path.c_str()), w->dev->get());
  else w->last = t;  // compressed once: runBake saves it
  if (!w->args->quiet)
    std::printf("level %d (%d cells) published at %.1f ms: %lld rays traced, %lld reused, %d bounces -> %s\n",
                info->level, info->cells, info->publishedMs, (long long)info->raysTraced, (long long)info->raysReused,
                info->bounces, path.c_str());
  if (*w->env) relightToPly(*w->dev, t, *w->env, levelPath(w->args->radianceOut, info->level), w->args->quiet);
  std::fflush(stdout);
  return interrupted ? 0 : 1;
}

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

int runBake(BakeArgs& a) {
  using Clock = std::chrono::steady_clock;
  pprt::DeviceRef dev = openDevice(a.device);
  pprt::EnvironmentRef env;
  if (!a.env.spec.empty()) env = a.env.open(dev);  // fail early on a bad environment
  const Clock::time_point loadStart = Clock::now();
  pprt::SceneRef scene = pprt::loadScene(dev, a.mesh);
  const double loadMs = msSince(loadStart);
  if (!a.albedo.empty()) {
    std::vector<float> rgb = parseTriple(a.albedo, "--albedo");
    pprt::check(pprtSetSceneAlbedo(scene.get(), rgb[0], rgb[1], rgb[2]), dev.get());
  }
  PPRTBake raw = nullptr;
  pprt::check(pprtNewBake(scene.get(), &raw), dev.get());
  pprt::BakeRef bake(raw);
  auto setInt = [&](const char* n, int64_t v) { pprt::check(pprtSetBakeInt(bake.get(), n, v), dev.get()); };
  setInt("level", a.level);
  setInt("bounces", a.bounces);
  setInt("threads", a.threads);
  setInt("progressive", a.progressive);
  setInt("overlap", a.noOverlap ? 0 : (a.overlap ? 1 : -1));
  auto measure = [&](const char* n, bool off) {
    pprt::check(pprtToolsSetBakeMeasurement(bake.get(), n, off ? 0 : 1), dev.get());
  };
  measure("skip_horizon", a.noSkipHorizon);
  measure("skip_grey", a.noSkipGrey);
  measure("skip_unoccluded", a.noSkipUnoccluded);
  measure("adaptive", a.noAdaptive);
  measure("reuse_rays", a.noReuse);
  pprt::check(pprtSetBakeString(bake.get(), "back_faces", a.backFaces.c_str()), dev.get());
  if (a.progressive) {
    // Checkpoints next to the output, so a killed bake can be resumed with --resume.
    pprt::check(pprtSetBakeString(bake.get(), "checkpoint", a.output.c_str()), dev.get());
    setInt("resume", a.resume);
  }
  pprt::check(pprtSetBakeFloat(bake.get(), "threshold", a.threshold), dev.get());
  pprt::check(pprtSetBakeFloat(bake.get(), "max_memory", a.maxMemoryGiB * 1073741824.0), dev.get());
  // --compress-keep compresses in the bake (no dense transport whole); --compress-error afterwards.
  if (a.compress.keep > 0) pprt::check(pprtSetBakeFloat(bake.get(), "compress_keep", a.compress.keep), dev.get());
  Progress progress;
  progress.quiet = a.quiet;
  progress.tty = isatty(2);
  progress.bake = bake.get();
  pprt::check(pprtSetBakeProgressCallback(bake.get(), &Progress::callback, &progress), dev.get());
  LevelWriter writer{&a, &dev, &env, &progress, {}, {}};
  if (a.progressive) pprt::check(pprtSetBakeLevelCallback(bake.get(), &onLevel, &writer), dev.get());
  const Clock::time_point bakeStart = Clock::now();
  pprt::check(pprtCommitBake(bake.get()), dev.get());
  PPRTTransport out = nullptr;
  const PPRTError executed = pprtExecuteBake(bake.get(), &out);
  if (!writer.error.empty()) throw std::runtime_error(writer.error);
  pprt::check(executed, dev.get());
  pprt::TransportRef transport(out);
  const double bakeMs = msSince(bakeStart);
  progress.finish();
  if (a.compress.error > 0) transport = writer.last ? writer.last : a.compress.apply(transport, true);
  const Clock::time_point saveStart = Clock::now();
  pprt::check(pprtSaveTransport(transport.get(), a.output.c_str()), dev.get());
  if (a.progressive) {
    // T.L{R}.pprt is the same transport: a second name for the file (a hard link, renamed into
    // place atomically) rather than a second save; a copy where links are not possible.
    const std::string last = levelPath(a.output, a.level), tmp = last + ".link." + std::to_string(::getpid());
    bool linked = ::link(a.output.c_str(), tmp.c_str()) == 0;
    if (linked && std::rename(tmp.c_str(), last.c_str()) != 0) {
      ::unlink(tmp.c_str());
      linked = false;
    }
    if (!linked) pprt::check(pprtSaveTransport(transport.get(), last.c_str()), dev.get());
  }
  const double saveMs = msSince(saveStart);
  const char* report = nullptr;
  pprt::check(pprtGetBakeReport(bake.get(), &report), dev.get());
  if (!a.quiet) {
    printBakeReport(report);
    struct stat st {};
    const double fileMiB = ::stat(a.output.c_str(), &st) == 0 ? double(st.st_size) / 1048576.0 : 0.0;
    const double transportMiB = 4.0 * double(pprt::transportInt(transport, "channels", dev.get())) *
                                double(pprt::transportInt(transport, "vertices", dev.get())) *
                                double(pprt::transportInt(transport, "cells", dev.get())) / 1048576.0;
    struct rusage ru {};
    getrusage(RUSAGE_SELF, &ru);
    const double peakMiB = double(ru.ru_maxrss) / 1024.0;  // KiB on Linux
    std::printf("wrote %s: %.1f MiB (%.2fx smaller than the %.1f MiB transport)\n", a.output.c_str(), fileMiB,
                fileMiB > 0 ? transportMiB / fileMiB : 0.0, transportMiB);
    if (a.compress.enabled())
      std::printf("compact: %.2f Haar coefficients kept per vertex and channel, %.1f MiB in memory (%.2f%% of dense)\n",
                  double(transport.getInt("coefficients")) / double(transport.getInt("channels") * transport.getInt("vertices")),
                  double(transport.getInt("bytes")) / 1048576.0,
                  100.0 * double(transport.getInt("bytes")) / (transportMiB * 1048576.0));
    std::printf("mesh load %.1f ms | bake %.1f ms + save %.1f ms = loaded mesh to written transport %.1f ms | "
                "process peak RSS %.1f MiB = %.2fx the transport\n",
                loadMs, bakeMs, saveMs, bakeMs + saveMs, peakMiB, transportMiB > 0 ? peakMiB / transportMiB : 0.0);
  }
  if (!a.reportPath.empty()) {
    FILE* f = std::fopen(a.reportPath.c_str(), "w");
    if (!f) throw std::runtime_error("cannot write report " + a.reportPath);
    std::fputs(report, f);
    std::fclose(f);
  }
  if (env && !a.progressive) relightToPly(dev, transport, env, a.radianceOut, a.quiet);
  return 0;
}

}  // namespace

void addBakeCommand(CLI::App& app, std::function<int()>& run) {
  static BakeArgs a;
  CLI::App* cmd = app.add_subcommand("bake", "precompute the transport of a mesh (PLY, OBJ, OFF, STL)");
  cmd->add_option("mesh", a.mesh, "input mesh")->required();
  cmd->add_option("-o,--output", a.output, "output transport (.pprt)")->required();
  cmd->add_option("--level,--max-level", a.level, "direction level r: 6*4^r cells")->capture_default_str()->check(CLI::Range(0, 7));
  cmd->add_option("--bounces", a.bounces, "IR bounce cap")->capture_default_str()->check(CLI::Range(0, 1000));
  cmd->add_option("--threshold", a.threshold, "stop when a bounce adds less than this fraction of the energy")->capture_default_str();
  cmd->add_option("--albedo", a.albedo, "one albedo R,G,B (default: file colours, else 0.8)");
  cmd->add_option("--threads", a.threads, "ray-tracing threads (0 = all cores)")->capture_default_str();
  cmd->add_option("--max-memory", a.maxMemoryGiB, "memory budget in GiB (0 = 80% of RAM)")->capture_default_str();
  cmd->add_option("--back-faces", a.backFaces,
                  "which side of a hit surface reflects: shading (the shading normal's, as Mitsuba and pbrt) or "
                  "winding (the triangle's winding: energy-conserving on closed meshes)")
      ->capture_default_str()
      ->check(CLI::IsMember({"shading", "winding"}));
  cmd->add_option("--device", a.device, "OpenCL device (index or name substring; default $PPRT_DEVICE or PoCL CPU)");
  cmd->add_flag("--progressive", a.progressive, "compute and publish every level 0..R (T.L{r}.pprt)");
  cmd->add_flag("--overlap", a.overlap,
                "progressive: trace level r+1 while IR of level r runs (default: only when the OpenCL device is not the CPU)");
  cmd->add_flag("--no-overlap", a.noOverlap, "progressive: never trace level r+1 while IR of level r runs");
  cmd->add_flag("--resume", a.resume, "progressive: continue a killed bake after its last completed level");
  a.env.add(cmd, false);
  a.compress.add(cmd, false);
  cmd->add_option("--radiance-out", a.radianceOut, "with --env: radiance PLY (per level: radiance.L{r}.ply)")->capture_default_str();
  cmd->add_option("--report", a.reportPath, "write the JSON report here");
  cmd->add_flag("-q,--quiet", a.quiet, "no progress or report");
  cmd->add_flag("--no-skip-horizon", a.noSkipHorizon, "trace cells below the horizon too (measurement)")->group("Measurement (switch a skip off)");
  cmd->add_flag("--no-skip-grey", a.noSkipGrey, "compute 3 channels for a grey albedo (measurement)")->group("Measurement (switch a skip off)");
  cmd->add_flag("--no-skip-unoccluded", a.noSkipUnoccluded, "run IR even when nothing is occluded (measurement)")->group("Measurement (switch a skip off)");
  cmd->add_flag("--no-adaptive", a.noAdaptive, "run every bounce up to --bounces (measurement)")->group("Measurement (switch a skip off)");
  cmd->add_flag("--no-reuse-rays", a.noReuse, "progressive: retrace every level's rays (measurement)")->group("Measurement (switch a skip off)");
  cmd->callback([&run] { run = [] { return runBake(a); }; });
}

}  // namespace cli
