#include "cli.h"
#include "pprt/pprt_view.h"

#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>

namespace cli {

std::atomic<bool> interrupted{false};

static void onSignal(int) { interrupted = true; }

void installSignalHandlers() {
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
}

int Progress::callback(void* user, int level, const char* stage, double done, double total) {
  auto* p = static_cast<Progress*>(user);
  if (interrupted) return 0;
  if (p->quiet) return 1;
  double fraction = total > 0 ? done / total : 1.0;
  // ETA of the current stage from its own elapsed time (stages differ too much to share a rate).
  auto now = std::chrono::steady_clock::now();
  if (p->stage != stage || p->level != level || fraction < p->lastFraction) {
    p->stage = stage;
    p->level = level;
    p->stageStart = now;
    p->lastPrint = -1;
  }
  p->lastFraction = fraction;
  double elapsed = std::chrono::duration<double>(now - p->stageStart).count();
  double eta = fraction > 0.02 ? elapsed * (1.0 - fraction) / fraction : -1.0;
  char etaText[32] = "--";
  if (eta >= 0) std::snprintf(etaText, sizeof etaText, "%.1f s", eta);
  // What the stage has done: rays while tracing, the deepest bounce while shading.
  char detail[48] = "";
  PPRTBakeProgress live{};
  if (p->bake && pprtGetBakeProgress(p->bake, &live) == PPRT_ERROR_NONE) {
    if (std::strcmp(stage, "trace") == 0)
      std::snprintf(detail, sizeof detail, "%.2f M rays", double(live.raysTraced) / 1e6);
    else if (std::strcmp(stage, "ir") == 0)
      std::snprintf(detail, sizeof detail, "bounce %d/%d", live.bounce, live.bounceCap);
  }
  if (p->tty) {
    int width = 30, filled = int(fraction * width + 0.5);
    std::string bar(size_t(filled), '#');
    bar.resize(size_t(width), '.');
    std::fprintf(stderr, "\r  level %d  %-5s [%s] %5.1f%%  %-14s ETA %-8s", level, stage, bar.c_str(), 100.0 * fraction,
                 detail, etaText);
    std::fflush(stderr);
  } else if (fraction >= p->lastPrint + 0.25 || (fraction >= 1.0 && p->lastPrint < 1.0)) {
    // Plain lines for logs: at most every quarter of a stage.
    std::fprintf(stderr, "  level %d %s %.0f%%%s%s (ETA %s)\n", level, stage, 100.0 * fraction, *detail ? ", " : "",
                 detail, etaText);
    p->lastPrint = fraction;
  }
  return 1;
}

void Progress::finish() {
  if (tty && !quiet) std::fprintf(stderr, "\r%90s\r", "");
}

void EnvOptions::add(CLI::App* cmd, bool required) {
  auto* o = cmd->add_option("--env", spec, "environment: an .exr/.hdr/.pfm file or constant:R,G,B");
  if (required) o->required();
  cmd->add_option("--env-layout", layout, "auto|latlong|cube|cross|probe")->capture_default_str();
  cmd->add_option("--env-rotate", rotate, "rotation about +Y in degrees")->capture_default_str();
  cmd->add_option("--env-scale", scale, "radiance scale")->capture_default_str();
}

pprt::EnvironmentRef EnvOptions::open(const pprt::DeviceRef& dev) const {
  pprt::EnvironmentRef env = pprt::newEnvironment(dev, spec);
  pprt::check(pprtSetEnvironmentString(env.get(), "layout", layout.c_str()), dev.get());
  pprt::check(pprtSetEnvironmentFloat(env.get(), "rotate", rotate), dev.get());
  pprt::check(pprtSetEnvironmentFloat(env.get(), "scale", scale), dev.get());
  pprt::check(pprtCommitEnvironment(env.get()), dev.get());
  const char* used = nullptr;
  pprt::check(pprtGetEnvironmentString(env.get(), "layout_used", &used), dev.get());
  std::fprintf(stderr, "environment %s: %s layout\n", spec.c_str(), used);
  return env;
}

pprt::DeviceRef openDevice(const std::string& deviceSelector) {
  pprt::DeviceRef dev = pprt::newDevice();
  if (!deviceSelector.empty()) dev.set("device", deviceSelector);
  dev.commit();
  return dev;
}

std::string viewErrorMessage() {
  const char* m = nullptr;
  pprtGetViewError(&m);
  return m ? m : "(no message)";
}

std::vector<float> parseTriple(const std::string& text, const char* what) {
  std::vector<float> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      v.push_back(std::stof(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw std::runtime_error(std::string(what) + ": '" + text + "' is not R,G,B");
    }
  }
  if (v.size() == 1) v = {v[0], v[0], v[0]};
  if (v.size() != 3) throw std::runtime_error(std::string(what) + ": '" + text + "' is not R,G,B");
  return v;
}

std::string levelPath(const std::string& path, int level) {
  size_t slash = path.find_last_of('/');
  size_t dot = path.find_last_of('.');
  std::string tag = ".L" + std::to_string(level);
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return path + tag;
  return path.substr(0, dot) + tag + path.substr(dot);
}

static std::string mib(double bytes) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f MiB", bytes / (1024.0 * 1024.0));
  return b;
}

void printBakeReport(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text);
  std::printf("scene: %lld vertices (%lld unreferenced), %lld triangles (%lld degenerate dropped), %s albedo -> %d channel%s\n",
              (long long)j["vertices"], (long long)j["unreferenced_vertices"], (long long)j["triangles"],
              (long long)j["degenerate_triangles"], j["grey_albedo"].get<bool>() ? "grey" : "RGB", int(j["channels"]),
              int(j["channels"]) == 1 ? "" : "s");
  std::printf("BVH build: %.1f ms, %d ray threads, device %s\n", double(j["bvh_ms"]), int(j["threads"]),
              j["device"].get<std::string>().c_str());
  for (auto& l : j["levels"]) {
    std::printf("level %d: %lld cells | rays traced %lld, reused %lld, below horizon skipped %lld | occluded %.2f%% (%lld back faces)\n",
                int(l["level"]), (long long)l["cells"], (long long)l["rays_traced"], (long long)l["rays_reused"],
                (long long)l["cells_below_horizon_skipped"], 100.0 * double(l["occluded_fraction"]),
                (long long)l["back_face_hits"]);
    std::printf("  IR: %s%lld rows (of %lld with occlusion), nnz %lld merged from %lld | bounces %d, energy per bounce:",
                l["ir_skipped"].get<bool>() ? "skipped, " : "", (long long)l["ir_rows"],
                (long long)l["rows_with_occlusion"], (long long)l["ir_nnz"], (long long)l["ir_nnz_before_merge"],
                int(l["bounces_run"]));
    for (auto& e : l["bounce_energy_fraction"]) std::printf(" %.3g", double(e));
    // Chunks of cells stop bouncing one by one: say so when a late bounce summed fewer of them.
    if (l.contains("bounce_chunks") && l.contains("ir_chunks")) {
      const int chunks = l["ir_chunks"].get<int>();
      bool partial = false;
      for (auto& c : l["bounce_chunks"]) partial = partial || c.get<int>() < chunks;
      if (partial) {
        std::printf(" (chunks of %d cells that ran each bounce, of %d:", int(l["cells"]) < 16 ? 16 : 64, chunks);
        for (auto& c : l["bounce_chunks"]) std::printf(" %d", c.get<int>());
        std::printf(")");
      }
    }
    if (l.value("stopped_at_bounce_cap", false)) {
      double left = l.value("energy_left_fraction_estimate", 0.0);
      if (left < 0)
        std::printf("\n  warning: stopped at the bounce cap and the bounces are not shrinking (albedo near 1?)");
      else
        std::printf("\n  warning: stopped at the bounce cap with about %.3g of the energy left (raise --bounces)", left);
    }
    std::printf("\n  time: trace %.1f ms, merge %.1f ms, DS %.1f ms, IR %.1f ms, published at %.1f ms | transport %s, I+A %s, peak RSS %s\n",
                double(l["trace_ms"]), double(l["merge_ms"]), double(l["ds_ms"]), double(l["ir_ms"]),
                double(l["published_ms"]), mib(double(l["transport_bytes"])).c_str(),
                mib(double(l["visibility_bytes"])).c_str(), mib(double(l["peak_rss_bytes"])).c_str());
  }
  std::printf("total %.1f ms, peak RSS %s\n", double(j["total_ms"]), mib(double(j["peak_rss_bytes"])).c_str());
}

void relightToPly(const pprt::DeviceRef& dev, const pprt::TransportRef& t, const pprt::EnvironmentRef& env,
                  const std::string& path, bool quiet) {
  int64_t nv = pprt::transportInt(t, "vertices", dev.get());
  std::vector<float> rgb(size_t(3 * nv));
  pprt::check(pprtRelight(t.get(), env.get(), rgb.data(), rgb.size()), dev.get());
  pprt::check(pprtSaveRadiancePLY(t.get(), rgb.data(), rgb.size(), path.c_str()), dev.get());
  if (!quiet) std::printf("wrote %s\n", path.c_str());
}

}  // namespace cli
