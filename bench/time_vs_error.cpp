// pprt-time-vs-error: run time against error (issue 7). For each mesh and environment it computes
// a path-traced reference (lib/tools/reference.cpp: double precision, continuous sphere, 8 bounces), bakes
// levels 0..5 with bounce caps 0, 1, 2, 4 and the adaptive threshold (cap 8, 1e-3), relights, and
// reports bake time, relight time, peak memory and the error against the reference: relative RMSE
// (RMSE of the per-vertex luminance / mean reference luminance, with the reference's own noise
// removed: sqrt(max(0, MSE - mean squared standard error))), 99th-percentile and max absolute
// error, the fraction of vertices outside 3 standard errors. The error is split into its sources
// on the same reference paths:
//   lighting    reference with the level's cell-mean lighting - reference with point lighting
//   truncation  reference at the bake's bounce cap - reference at 8 bounces
//   interp      reference whose first hit takes the barycentric blend of the vertex values with
//               one bounce fewer (the bake's IR) - the traced reference (independent of level)
//   visibility  bake at cap 0 - reference at cap 0 with the level's cell means (one ray per cell
//               against the continuous hemisphere; the only error left in direct lighting)
//   residual    bake - reference with the level's cell means, same cap (visibility sampling and
//               interpolation together, with whatever they do to each other)
// Writes CSV (bench/plot_time_vs_error.py plots it: bake time on x, relative RMSE on y, one curve per
// bounce setting, one panel per mesh and environment) and a markdown summary with the command line.
// Uses internals.
//
// pprt-time-vs-error [--data DIR] [--out DIR] [--threads N] [--spp N] [--headline-spp N] [--quick]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/sysinfo.h"
#include "envmap/envmap.h"
#include "scene/scene.h"
#include "sphere/cells.h"
#include "tools/reference.h"
#include "transport/bake.h"
#include "visibility/visibility.h"

using namespace pprt;

namespace {

struct BounceConfig {
  std::string name;
  int cap;
  bool adaptive;
};
const std::vector<BounceConfig> kConfigs = {
    {"b0", 0, false}, {"b1", 1, false}, {"b2", 2, false}, {"b4", 4, false}, {"adaptive", 8, true}};
constexpr int kRefBounces = 8;  // the "converged" reference: 0.8^9 of an already small indirect part

struct EnvCase {
  std::string name, spec;
};

struct MeshCase {
  std::string name, file;
  int maxLevel;
  int64_t spp;
};

// Resets the peak-RSS mark (Linux: "5" to clear_refs), so a bake's peak can be measured alone.
bool resetPeak() {
  FILE* f = std::fopen("/proc/self/clear_refs", "w");
  if (!f) return false;
  bool ok = std::fputs("5", f) >= 0;
  return std::fclose(f) == 0 && ok;
}

struct Row {
  std::string mesh, env, config;
  int level = 0, cap = 0, bouncesRun = 0;
  size_t vertices = 0;
  double bakeMs = 0, relightMs = 0, peakMiB = 0, bakePeakMiB = 0, transportMiB = 0, referenceMs = 0;
  ErrorStats total, sameBounces, lighting, truncation, interp, visibility, residual;
};

// The references of one mesh under one environment.
struct RefSet {
  ReferenceResult main;    // slots: point, cell levels 0..maxLevel
  ReferenceResult interp;  // slots: point, interpolation probe
  double ms = 0;
};

RefSet computeRefs(const SceneData& scene, const SceneBvh& bvh, const EnvironmentMap& env, int maxLevel, int64_t spp,
                   int threads, bool withInterp) {
  RefSet r;
  Timer t;
  ReferenceOptions o;
  o.bounces = kRefBounces;
  o.samples = spp;
  o.threads = threads;
  o.seed = 7;
  for (int l = 0; l <= maxLevel; ++l) o.cellLevels.push_back(l);
  r.main = computeReference(scene, bvh, &env, RadianceFunction(), o);
  if (withInterp) {
    // The probe pass: the same paths (same seed), the first hit blended from pass 1's vertex values.
    std::vector<double> from = r.main.point();
    ReferenceOptions p = o;
    p.cellLevels.clear();
    p.interpolateFrom = &from;
    r.interp = computeReference(scene, bvh, &env, RadianceFunction(), p);
  }
  r.ms = t.ms();
  return r;
}

// Bake-vs-reference luminance statistics with the noise of one reference slot.
ErrorStats bakeStats(const std::vector<float>& rgb, const ReferenceResult& ref, int lighting, int cap) {
  return compareToReference(rgb, ref, lighting, cap);
}


// Expresses a statistic relative to another mean (the 8-bounce reference's), so that every column of a
// row is a fraction of the same scene brightness.
void renormalise(ErrorStats& s, double mean) {
  if (!(mean > 0) || !(s.meanReference > 0)) return;
  const double k = s.meanReference / mean;
  s.relRmse *= k;
  s.relRmseRaw *= k;
  s.bias *= k;
  s.meanReference = mean;
}

double loadAverage() {
  double l = -1;
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &l) != 1) l = -1;
    std::fclose(f);
  }
  return l;
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

std::string pct(double v) { return fmt("%.3g", 100 * v); }

void writeCsv(const std::string& path, const std::vector<Row>& rows) {
  FILE* f = std::fopen(path.c_str(), "w");
  if (!f) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    return;
  }
  std::fprintf(f,
               "mesh,vertices,env,level,config,cap,bounces_run,bake_ms,relight_ms,peak_rss_mib,bake_peak_mib,transport_mib,"
               "mean_ref_luminance,rel_rmse,rel_rmse_raw,ref_noise_rel,p99_abs,max_abs,p99_rel,max_rel,outside_3se,bias,"
               "rel_rmse_same_bounces,outside_3se_same_bounces,split_lighting,split_truncation,split_interp,"
               "split_visibility,split_residual,reference_s\n");
  for (const Row& r : rows) {
    const ErrorStats& t = r.total;
    std::fprintf(f,
                 "%s,%zu,%s,%d,%s,%d,%d,%.2f,%.3f,%.1f,%.1f,%.2f,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,"
                 "%.6g,%.6g,%.6g,%.6g,%.6g,%.1f\n",
                 r.mesh.c_str(), r.vertices, r.env.c_str(), r.level, r.config.c_str(), r.cap, r.bouncesRun, r.bakeMs,
                 r.relightMs, r.peakMiB, r.bakePeakMiB, r.transportMiB, t.meanReference, t.relRmse, t.relRmseRaw,
                 t.meanReference > 0 ? std::sqrt(t.noiseVariance) / t.meanReference : 0.0, t.p99, t.max,
                 t.meanReference > 0 ? t.p99 / t.meanReference : 0.0, t.meanReference > 0 ? t.max / t.meanReference : 0.0,
                 t.outside3Sigma, t.bias, r.sameBounces.relRmse, r.sameBounces.outside3Sigma, r.lighting.relRmse,
                 r.truncation.relRmse, r.interp.relRmse, r.visibility.relRmse, r.residual.relRmse, r.referenceMs / 1e3);
  }
  std::fclose(f);
}

std::string hostName() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown CPU";
}

}  // namespace

int main(int argc, char** argv) {
  std::string data = "../shared/data", out = "docs";
  int threads = hardwareThreads();
  int64_t spp = 1024, headlineSpp = 2048;
  bool quick = false, headline = true, interp = true;
  std::string command;
  for (int i = 0; i < argc; ++i) command += (i ? " " : "") + std::string(argv[i]);
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (a == "--data") data = next();
    else if (a == "--out") out = next();
    else if (a == "--threads") threads = std::stoi(next());
    else if (a == "--spp") spp = std::stoll(next());
    else if (a == "--headline-spp") headlineSpp = std::stoll(next());
    else if (a == "--quick") quick = true;
    else if (a == "--no-headline") headline = false;
    else if (a == "--no-interp") interp = false;
    else {
      std::fprintf(stderr,
                   "usage: pprt-time-vs-error [--data DIR] [--out DIR] [--threads N] [--spp N] [--headline-spp N] "
                   "[--no-headline] [--no-interp] [--quick]\n");
      return 2;
    }
  }
  std::vector<MeshCase> meshes = {{"bunny (res2)", "meshes/bun_zipper_res2.ply", 5, spp},
                                  {"dragon (res3)", "meshes/dragon_vrip_res3.ply", 5, std::max<int64_t>(spp / 2, 2)}};
  std::vector<EnvCase> envs = {{"Eucalyptus Grove", "envmaps/rnl_probe.hdr"},
                               {"St. Peter's", "envmaps/stpeters_cross.hdr"},
                               {"constant sky", "constant:1,1,1"}};
  if (quick) {
    meshes = {{"bunny (res4)", "meshes/bun_zipper_res4.ply", 3, 64}};
    envs = {{"Eucalyptus Grove", "envmaps/rnl_probe.hdr"}, {"constant sky", "constant:1,1,1"}};
    headlineSpp = 64;
  }
  auto path = [&](const std::string& rel) { return rel.rfind("constant:", 0) == 0 ? rel : data + "/" + rel; };
  try {
    auto dev = std::make_shared<ClDevice>(std::map<std::string, std::string>{{"threads", std::to_string(threads)}}, nullptr);
    dev->waitForProgram();
    const double loadStart = loadAverage();
    std::printf("pprt-time-vs-error: %d threads, %s, OpenCL device %s, load average %.2f\n", threads, hostName().c_str(),
                dev->name().c_str(), loadStart);
    {
      // Warm-up: PoCL compiles each kernel's work-group function on first use; keep that out of the timings.
      SceneData w = loadScene(path(meshes[0].file));
      BakeOptions o;
      o.level = 1;
      o.bounces = 1;
      o.threads = threads;
      BakeResult b = runBake(dev, std::make_shared<SceneData>(w), o, {});
      relightHost(*b.transport, std::vector<float>(size_t(3 * cellCount(1)), 1.0f));
    }
    std::vector<EnvironmentMap> maps;
    for (auto& e : envs) maps.push_back(loadEnvironment(path(e.spec)));
    std::vector<Row> rows;
    std::string headlineText;
    for (const MeshCase& mc : meshes) {
      auto scene = std::make_shared<SceneData>(loadScene(path(mc.file)));
      for (float& a : scene->albedo) a = 0.8f;
      SceneBvh bvh(dev->embree(), *scene);
      std::printf("\n== %s: %zu vertices (%lld unreferenced), %zu triangles; reference: %d bounces, %lld paths/vertex, MIS\n",
                  mc.name.c_str(), scene->vertexCount(), (long long)scene->unreferencedVertices, scene->triangleCount(),
                  kRefBounces, (long long)mc.spp);
      std::vector<RefSet> refs;
      for (size_t e = 0; e < envs.size(); ++e) {
        refs.push_back(computeRefs(*scene, bvh, maps[e], mc.maxLevel, mc.spp, threads, interp));
        const ReferenceResult& r = refs.back().main;
        ErrorStats self = compareToReference(r.rgb(0, kRefBounces), r, 0, kRefBounces);  // zero error; gives the noise
        std::printf("reference %-18s %8.1f s (%lld rays), mean luminance %.4g, noise (RMS standard error) %.3g%%\n",
                    envs[e].name.c_str(), refs.back().ms / 1e3, (long long)(r.raysTraced + refs.back().interp.raysTraced),
                    self.meanReference, 100 * std::sqrt(self.noiseVariance) / self.meanReference);
      }
      std::printf("%-17s %5s %-8s %4s %9s %8s %8s | %7s %7s %7s %6s %6s | %6s | %6s %6s %6s %6s %6s\n", "env", "level",
                  "config", "b", "bake ms", "relit ms", "peak MiB", "relRMSE", "p99%", "max%", ">3se", "bias%", "same-b",
                  "light", "trunc", "interp", "visib", "resid");
      std::vector<std::vector<float>> lights;
      for (int level = 0; level <= mc.maxLevel; ++level) {
        for (const BounceConfig& bc : kConfigs) {
          BakeOptions o;
          o.level = level;
          o.bounces = bc.cap;
          o.adaptive = bc.adaptive;
          o.threshold = 1e-3;
          o.threads = threads;
          int64_t before = currentRssBytes();
          bool reset = resetPeak();
          Timer bt;
          BakeResult b = runBake(dev, scene, o, {});
          double bakeMs = bt.ms();
          int64_t peak = peakRssBytes();
          // Short bakes: the best of three (the machine is shared; results are bit-identical).
          for (int rep = 0; rep < 2 && bakeMs < 2000; ++rep) {
            Timer again;
            BakeResult b2 = runBake(dev, scene, o, {});
            bakeMs = std::min(bakeMs, again.ms());
          }
          const LevelReport& rep = b.levels.back();
          for (size_t e = 0; e < envs.size(); ++e) {
            std::vector<float> light = projectEnvironment(maps[e], level);
            Timer rt;
            std::vector<float> rgb = relightHost(*b.transport, light);
            double relightMs = rt.ms();
            const RefSet& rs = refs[e];
            const ReferenceResult& R = rs.main;
            Row row;
            row.mesh = mc.name;
            row.env = envs[e].name;
            row.config = bc.name;
            row.level = level;
            row.cap = bc.cap;
            row.bouncesRun = rep.bouncesRun;
            row.vertices = scene->vertexCount();
            row.bakeMs = bakeMs;
            row.relightMs = relightMs;
            row.peakMiB = double(peak) / 1048576.0;
            row.bakePeakMiB = reset ? double(peak - before) / 1048576.0 : -1;
            row.transportMiB = double(rep.transportBytes) / 1048576.0;
            row.referenceMs = rs.ms;
            const int cellSlot = 1 + level;
            // The bounce cap the comparisons use: the cap, or for the adaptive bake the bounces it ran.
            const int cap = std::min(bc.adaptive ? rep.bouncesRun : bc.cap, kRefBounces);
            row.total = bakeStats(rgb, R, 0, kRefBounces);
            const double mean8 = row.total.meanReference;
            row.sameBounces = bakeStats(rgb, R, 0, cap);  // relative to its own reference's mean
            row.lighting = referenceDifference(R, cellSlot, cap);
            row.truncation = referenceDifference(R, 0, cap);
            if (interp && cap > 0) row.interp = referenceDifference(rs.interp, 1, cap);
            row.residual = bakeStats(rgb, R, cellSlot, cap);
            for (ErrorStats* st : {&row.lighting, &row.truncation, &row.interp, &row.residual}) renormalise(*st, mean8);
            if (bc.cap == 0) row.visibility = row.residual;
            else {
              // Visibility sampling alone: the cap-0 row of the same level (its direct part).
              for (const Row& q : rows)
                if (q.mesh == row.mesh && q.env == row.env && q.level == level && q.cap == 0) row.visibility = q.visibility;
            }
            rows.push_back(row);
            std::printf("%-17s %5d %-8s %4d %9.1f %8.2f %8.1f | %7s %7s %7s %6s %6s | %6s | %6s %6s %6s %6s %6s\n",
                        envs[e].name.c_str(), level, bc.name.c_str(), rep.bouncesRun, bakeMs, relightMs, row.peakMiB,
                        pct(row.total.relRmse).c_str(), pct(row.total.p99 / row.total.meanReference).c_str(),
                        pct(row.total.max / row.total.meanReference).c_str(), pct(row.total.outside3Sigma).c_str(),
                        pct(row.total.bias).c_str(), pct(row.sameBounces.relRmse).c_str(), pct(row.lighting.relRmse).c_str(),
                        pct(row.truncation.relRmse).c_str(), pct(row.interp.relRmse).c_str(),
                        pct(row.visibility.relRmse).c_str(), pct(row.residual.relRmse).c_str());
            std::fflush(stdout);
          }
        }
      }
    }

    // The headline: the full bunny at level 4 under a real probe.
    std::vector<Row> headRows;
    double headRefMs = 0, headNoise = 0;
    if (headline) {
      const std::string file = quick ? "meshes/bun_zipper_res3.ply" : "meshes/bun_zipper.ply";
      auto scene = std::make_shared<SceneData>(loadScene(path(file)));
      for (float& a : scene->albedo) a = 0.8f;
      SceneBvh bvh(dev->embree(), *scene);
      const int level = quick ? 2 : 4;
      std::printf("\n== headline: %s (%zu vertices), level %d, Eucalyptus Grove (rnl_probe.hdr), albedo 0.8\n", file.c_str(),
                  scene->vertexCount(), level);
      ReferenceOptions o;
      o.bounces = kRefBounces;
      o.samples = headlineSpp;
      o.threads = threads;
      o.seed = 11;
      o.cellLevels = {level};
      Timer rt;
      ReferenceResult R = computeReference(*scene, bvh, &maps[0], RadianceFunction(), o);
      ReferenceResult P;
      if (interp) {
        std::vector<double> from = R.point();
        ReferenceOptions p = o;
        p.cellLevels.clear();
        p.interpolateFrom = &from;
        P = computeReference(*scene, bvh, &maps[0], RadianceFunction(), p);
      }
      headRefMs = rt.ms();
      ErrorStats self = compareToReference(R.rgb(0, kRefBounces), R, 0, kRefBounces);
      headNoise = std::sqrt(self.noiseVariance) / self.meanReference;
      std::printf("reference: %.1f s, %lld paths/vertex, noise %.3g%% of the mean luminance %.4g\n", headRefMs / 1e3,
                  (long long)headlineSpp, 100 * headNoise, self.meanReference);
      for (const BounceConfig& bc : {kConfigs[2], kConfigs[4]}) {
        BakeOptions bo;
        bo.level = level;
        bo.bounces = bc.cap;
        bo.adaptive = bc.adaptive;
        bo.threads = threads;
        int64_t before = currentRssBytes();
        bool reset = resetPeak();
        Timer bt;
        BakeResult b = runBake(dev, scene, bo, {});
        double bakeMs = bt.ms();
        int64_t peak = peakRssBytes();
        std::vector<float> light = projectEnvironment(maps[0], level);
        Timer rl;
        std::vector<float> rgb = relightHost(*b.transport, light);
        Row row;
        row.relightMs = rl.ms();
        row.mesh = "bunny (full)";
        row.env = envs[0].name;
        row.config = bc.name;
        row.level = level;
        row.cap = bc.cap;
        row.bouncesRun = b.levels.back().bouncesRun;
        row.vertices = scene->vertexCount();
        row.bakeMs = bakeMs;
        row.peakMiB = double(peak) / 1048576.0;
        row.bakePeakMiB = reset ? double(peak - before) / 1048576.0 : -1;
        row.transportMiB = double(b.levels.back().transportBytes) / 1048576.0;
        row.referenceMs = headRefMs;
        const int cap = std::min(bc.adaptive ? row.bouncesRun : bc.cap, kRefBounces);
        row.total = compareToReference(rgb, R, 0, kRefBounces);
        row.sameBounces = compareToReference(rgb, R, 0, cap);
        row.lighting = referenceDifference(R, 1, cap);
        row.truncation = referenceDifference(R, 0, cap);
        if (interp && cap > 0) row.interp = referenceDifference(P, 1, cap);
        row.residual = compareToReference(rgb, R, 1, cap);
        for (ErrorStats* st : {&row.lighting, &row.truncation, &row.interp, &row.residual})
          renormalise(*st, row.total.meanReference);
        headRows.push_back(row);
        std::printf("%-8s bounces run %d: bake %.0f ms, relight %.1f ms, peak %.0f MiB | rel RMSE vs 8-bounce reference %.3g%% "
                    "(raw %.3g%%), vs same-bounce reference %.3g%% | p99 %.3g%%, max %.3g%% of the mean, outside 3 se %.3g%%, "
                    "bias %.3g%% | lighting %.3g%%, truncation %.3g%%, interpolation %.3g%%, residual %.3g%%\n",
                    bc.name.c_str(), row.bouncesRun, bakeMs, row.relightMs, row.peakMiB, 100 * row.total.relRmse,
                    100 * row.total.relRmseRaw, 100 * row.sameBounces.relRmse, 100 * row.total.p99 / row.total.meanReference,
                    100 * row.total.max / row.total.meanReference, 100 * row.total.outside3Sigma, 100 * row.total.bias,
                    100 * row.lighting.relRmse, 100 * row.truncation.relRmse, 100 * row.interp.relRmse,
                    100 * row.residual.relRmse);
      }
      rows.insert(rows.end(), headRows.begin(), headRows.end());
    }

    const double loadEnd = loadAverage();
    // Outputs.
    std::string csv = out + "/time_vs_error.csv", md = out + "/time_vs_error.md";
    writeCsv(csv, rows);
    std::vector<Row> sweep;  // the sweep's rows, without the headline's
    for (const Row& r : rows)
      if (r.mesh != "bunny (full)") sweep.push_back(r);
    std::printf("\nwrote %s (plot it with bench/plot_time_vs_error.py)\n", csv.c_str());

    // Markdown summary.
    std::ofstream m(md);
    std::time_t now = std::time(nullptr);
    char date[64];
    std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
    m << "# Run time against error\n\n"
      << "Made by `" << command << "` on " << date << ", run from the repository root (with the usual build folder: "
      << "`cmake --build build --target pprt-time-vs-error && build/bench/pprt-time-vs-error`; `--quick` for a "
      << "one-minute smoke run) on " << threads << " threads, " << hostName() << ", OpenCL device " << dev->name()
      << ". Load average " << fmt("%.1f", loadStart) << " at the start, " << fmt("%.1f", loadEnd) << " at the end (on "
      << hardwareThreads() << " cores; the sweep itself keeps " << threads
      << " threads busy, and a load well above that means the machine was shared and the times are upper bounds). "
      << "Full data: [time_vs_error.csv](time_vs_error.csv).\n\n"
      << "![bake time vs relative RMSE](time_vs_error.png)\n\n(The plot: `bench/plot_time_vs_error.py`, "
         "matplotlib over the CSV.)\n\n"
      << "Error = per-vertex luminance against a path-traced reference (`lib/tools/reference.cpp`: double precision, "
         "continuous sphere, true hit points, 8 bounces, next-event estimation + cosine sampling with MIS), "
         "relative RMSE = RMSE / mean reference luminance with the reference's noise removed "
         "(sqrt(max(0, MSE - mean squared standard error))). Albedo 0.8 grey. Bake time: `runBake` wall time "
         "(BVH, trace, DS, IR); relight: `relightHost` (device relight and read-back); peak: process peak RSS "
         "(and the bake's own rise above the RSS before it). Error columns: fractions of the mean luminance of "
         "the 8-bounce reference, except *same-bounce*, relative to the reference with the bake's bounce cap "
         "(the adaptive bake: the bounces it ran).\n\n";
    if (!headRows.empty()) {
      m << "## Headline: the Stanford bunny (35,947 vertices), level " << headRows[0].level
        << ", Eucalyptus Grove\n\nReference: " << headlineSpp << " paths per vertex, " << fmt("%.1f", headRefMs / 1e3)
        << " s, noise " << pct(headNoise) << "% of the mean luminance.\n\n"
        << "| bounces | bake s | relight ms | peak MiB | rel. RMSE vs 8-bounce ref. | vs same-bounce ref. | p99 / mean | max / mean | outside 3 se | lighting | truncation | interpolation | visibility + interp. |\n"
        << "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
      for (const Row& r : headRows)
        m << "| " << r.config << " (" << r.bouncesRun << " run) | " << fmt("%.2f", r.bakeMs / 1e3) << " | "
          << fmt("%.1f", r.relightMs) << " | " << fmt("%.0f", r.peakMiB) << " | **" << pct(r.total.relRmse) << "%** | "
          << pct(r.sameBounces.relRmse) << "% | " << pct(r.total.p99 / r.total.meanReference) << "% | "
          << pct(r.total.max / r.total.meanReference) << "% | " << pct(r.total.outside3Sigma) << "% | "
          << pct(r.lighting.relRmse) << "% | " << pct(r.truncation.relRmse) << "% | " << pct(r.interp.relRmse) << "% | "
          << pct(r.residual.relRmse) << "% |\n";
      m << "\n";
    }
    m << "## Sweep: relative RMSE (%) against the 8-bounce reference, and bake time (s)\n\n";
    for (const MeshCase& mc : meshes)
      for (const EnvCase& e : envs) {
        m << "**" << mc.name << ", " << e.name << "**\n\n| level |";
        for (auto& bc : kConfigs) m << " " << bc.name << " |";
        m << " bake s (b2) | peak MiB (b2) |\n|---|";
        for (size_t k = 0; k < kConfigs.size(); ++k) m << "---|";
        m << "---|---|\n";
        for (int level = 0; level <= mc.maxLevel; ++level) {
          m << "| " << level << " |";
          const Row* b2 = nullptr;
          for (auto& bc : kConfigs)
            for (const Row& r : sweep)
              if (r.mesh == mc.name && r.env == e.name && r.level == level && r.config == bc.name) {
                m << " " << pct(r.total.relRmse) << " |";
                if (bc.name == "b2") b2 = &r;
              }
          if (b2) m << " " << fmt("%.2f", b2->bakeMs / 1e3) << " | " << fmt("%.0f", b2->peakMiB) << " |";
          m << "\n";
        }
        m << "\n";
      }
    m << "## Error split (bounce cap 2; % of the mean luminance, noise-corrected RMS)\n\n"
      << "lighting = cell-mean vs point lighting on the reference's paths; truncation = 2 vs 8 bounces; "
         "interpolation = first hit blended from vertex values vs traced; visibility = bake at cap 0 vs the "
         "reference with cell-mean lighting (one ray per cell); residual = bake vs the reference with cell-mean "
         "lighting and the same cap (visibility and interpolation together). Not additive (RMS of signed parts).\n\n"
      << "| mesh | env | level | total | same-bounce | lighting | truncation | interpolation | visibility | residual |\n"
      << "|---|---|---|---|---|---|---|---|---|---|\n";
    for (const Row& r : sweep)
      if (r.config == "b2")
        m << "| " << r.mesh << " | " << r.env << " | " << r.level << " | " << pct(r.total.relRmse) << " | "
          << pct(r.sameBounces.relRmse) << " | " << pct(r.lighting.relRmse) << " | " << pct(r.truncation.relRmse) << " | "
          << pct(r.interp.relRmse) << " | " << pct(r.visibility.relRmse) << " | " << pct(r.residual.relRmse) << " |\n";
    m.close();
    std::printf("wrote %s\n", md.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-time-vs-error: %s\n", e.what());
    return 1;
  }
  return 0;
}
