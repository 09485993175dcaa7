// pprt render T.pprt [MORE.pprt ...] --env ENV -o out.png [--exr out.exr] [--levels 1,2,4]: the relit
// mesh from a camera, the environment behind it. Several transports (or --levels, which picks the
// T.L{r}.pprt files a progressive bake wrote next to T.pprt) become one figure, side by side, with
// one camera and one exposure, each labelled with its cell count and bake time (the paper's Figure 1).
#include <unistd.h>

#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"

namespace cli {

namespace {

struct RenderArgs {
  std::vector<std::string> inputs;
  std::string output, exr, levels, device;
  int width = 512, height = 512, samples = 2;
  double azimuth = 0, elevation = 15, distance = 0, fov = 30, exposure = 0;
  bool quiet = false;
  EnvOptions env;
  CLI::Option* exposureOpt = nullptr;
};

struct Panel {
  std::string path;
  pprt::TransportRef transport;
  std::string label;
};

bool fileExists(const std::string& path) { return ::access(path.c_str(), F_OK) == 0; }

std::vector<int> parseLevels(const std::string& text) {
  std::vector<int> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    size_t used = 0;
    int v = -1;
    try {
      v = std::stoi(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || v < 0 || v > 7)
      throw std::runtime_error("--levels: '" + text + "' is not a list of levels 0..7 (e.g. 1,2,4)");
    out.push_back(v);
  }
  if (out.empty()) throw std::runtime_error("--levels: empty list");
  return out;
}

std::string transportReport(const pprt::TransportRef& t, PPRTDevice dev) {
  const char* json = nullptr;
  pprt::check(pprtGetTransportReport(t.get(), &json), dev);
  return json ? json : "";
}

// Seconds from the bake's start to the publication of this level, from a bake report; < 0 if absent.
// The per-level files of a progressive bake carry no report of their own: the final T.pprt has all.
double publishedSeconds(const std::string& report, int level) {
  if (report.empty()) return -1;
  try {
    nlohmann::json j = nlohmann::json::parse(report);
    for (auto& l : j.at("levels"))
      if (int(l.at("level")) == level) return double(l.at("published_ms")) / 1000.0;
  } catch (const std::exception&) {
  }
  return -1;
}

std::string panelLabel(const pprt::TransportRef& t, PPRTDevice dev, const std::string& fallbackReport) {
  const int64_t cells = pprt::transportInt(t, "cells", dev), level = pprt::transportInt(t, "level", dev);
  double s = publishedSeconds(transportReport(t, dev), int(level));
  if (s < 0) s = publishedSeconds(fallbackReport, int(level));
  char buf[96];
  if (s >= 0) std::snprintf(buf, sizeof buf, "%lld directions, %.2f s", (long long)cells, s);
  else std::snprintf(buf, sizeof buf, "%lld directions", (long long)cells);
  return buf;
}

int runRender(RenderArgs& a) {
  if (a.width < 1 || a.height < 1) throw std::runtime_error("--width and --height must be positive");
  pprt::DeviceRef dev = openDevice(a.device);
  PPRTDevice d = dev.get();
  pprt::EnvironmentRef env = a.env.open(dev);  // a bad environment fails before any work

  std::vector<Panel> panels;
  if (!a.levels.empty()) {
    if (a.inputs.size() != 1) throw std::runtime_error("--levels takes one transport, T.pprt (its levels are T.L{r}.pprt)");
    const std::string& base = a.inputs[0];
    pprt::TransportRef baseT;
    std::string baseReport;
    if (fileExists(base)) {
      baseT = pprt::loadTransport(dev, base);
      baseReport = transportReport(baseT, d);
    }
    for (int r : parseLevels(a.levels)) {
      Panel p;
      p.path = levelPath(base, r);
      if (fileExists(p.path)) p.transport = pprt::loadTransport(dev, p.path);
      else if (baseT && pprt::transportInt(baseT, "level", d) == r) p = Panel{base, baseT, ""};
      else
        throw std::runtime_error("no transport for level " + std::to_string(r) + ": " + p.path +
                                 " is missing (write it with pprt bake --progressive --level R -o " + base + ")");
      p.label = panelLabel(p.transport, d, baseReport);
      panels.push_back(std::move(p));
    }
  } else {
    for (const std::string& path : a.inputs) {
      Panel p{path, pprt::loadTransport(dev, path), ""};
      p.label = panelLabel(p.transport, d, "");
      panels.push_back(std::move(p));
    }
  }

  const int W = a.width, H = a.height, n = int(panels.size());
  PPRTCamera cam;
  pprt::check(pprtRenderDefaultCamera(panels[0].transport.get(), a.azimuth, a.elevation, a.distance, a.fov,
                                      double(W) / H, &cam), d);
  // All panels side by side in one linear image, for the shared exposure and the EXR.
  const size_t stride = size_t(n) * W;
  std::vector<float> all(3 * stride * H), allCoverage(stride * H);
  std::vector<float> rgb(size_t(3) * W * H), coverage(size_t(W) * H);
  for (int i = 0; i < n; ++i) {
    const pprt::TransportRef& t = panels[i].transport;
    std::vector<float> radiance(size_t(3 * pprt::transportInt(t, "vertices", d)));
    pprt::check(pprtRelight(t.get(), env.get(), radiance.data(), radiance.size()), d);
    pprt::check(pprtRenderImage(t.get(), radiance.data(), radiance.size(), env.get(), &cam, W, H, a.samples, rgb.data(),
                                coverage.data()),
                d);
    for (int y = 0; y < H; ++y) {
      std::copy_n(&rgb[3 * size_t(y) * W], 3 * size_t(W), &all[3 * (y * stride + size_t(i) * W)]);
      std::copy_n(&coverage[size_t(y) * W], size_t(W), &allCoverage[y * stride + size_t(i) * W]);
    }
    if (!a.quiet) std::printf("rendered %s (%s)\n", panels[i].path.c_str(), panels[i].label.c_str());
  }
  double ev = a.exposure;
  if (!a.exposureOpt->count()) pprt::check(pprtImageAutoExposure(all.data(), allCoverage.data(), int(stride), H, &ev));
  std::vector<uint8_t> toned(3 * stride * H);
  pprt::check(pprtToneMapImage(all.data(), int(stride), H, ev, toned.data()));

  // The PNG: one panel as is; several with a white gap between them and a caption strip below.
  int cw = int(stride), ch = H;
  std::vector<uint8_t> canvas;
  if (n == 1) {
    canvas = std::move(toned);
  } else {
    const int gap = 6;
    // One text size for every caption: the largest (up to W / 24 pixels) at which each fits its panel.
    int size = std::max(8, std::min(24, W / 24)), tw = 0, th = 0;
    for (auto& p : panels) {
      pprt::check(pprtDrawImageText(nullptr, 0, 0, 0, 0, size, p.label.c_str(), 0, 0, 0, &tw, &th));
      while (size > 8 && tw > W - 8) {
        --size;
        pprt::check(pprtDrawImageText(nullptr, 0, 0, 0, 0, size, p.label.c_str(), 0, 0, 0, &tw, &th));
      }
    }
    const int strip = th + size / 2 + 4;
    cw = n * W + (n - 1) * gap;
    ch = H + strip;
    canvas.assign(3 * size_t(cw) * ch, 255);
    for (int i = 0; i < n; ++i) {
      const int x0 = i * (W + gap);
      for (int y = 0; y < H; ++y)
        std::copy_n(&toned[3 * (y * stride + size_t(i) * W)], 3 * size_t(W), &canvas[3 * (size_t(y) * cw + x0)]);
      pprt::check(pprtDrawImageText(nullptr, 0, 0, 0, 0, size, panels[i].label.c_str(), 0, 0, 0, &tw, &th));
      pprt::check(pprtDrawImageText(canvas.data(), cw, ch, x0 + (W - tw) / 2, H + (strip - th) / 2, size,
                                    panels[i].label.c_str(), 0, 0, 0, nullptr, nullptr));
    }
  }
  // Everything that can fail has run; write the EXR first and remove it if the PNG then fails, so a
  // failed render leaves no output.
  if (!a.exr.empty()) pprt::check(pprtWriteImageEXR(a.exr.c_str(), all.data(), int(stride), H));
  PPRTError e = pprtWriteImagePNG(a.output.c_str(), canvas.data(), cw, ch);
  if (e != PPRT_ERROR_NONE) {
    const char* m = nullptr;
    pprtGetDeviceError(nullptr, &m);
    std::string message = m ? m : "";
    if (!a.exr.empty()) std::remove(a.exr.c_str());
    throw pprt::Exception(e, std::string(pprtGetErrorString(e)) + ": " + message);
  }
  if (!a.quiet) {
    std::printf("exposure %+.2f EV%s\nwrote %s (%d x %d)\n", ev, a.exposureOpt->count() ? "" : " (auto)",
                a.output.c_str(), cw, ch);
    if (!a.exr.empty()) std::printf("wrote %s (linear)\n", a.exr.c_str());
  }
  return 0;
}

}  // namespace

void addRenderCommand(CLI::App& app, std::function<int()>& run) {
  static RenderArgs a;
  CLI::App* cmd = app.add_subcommand("render", "draw relit transports under an environment (PNG, EXR)");
  cmd->add_option("transports", a.inputs, "transport(s) (.pprt); several are drawn side by side")->required();
  a.env.add(cmd, true);
  cmd->add_option("-o,--output", a.output, "PNG, 8-bit sRGB")->required();
  cmd->add_option("--exr", a.exr, "also write the linear image as OpenEXR");
  cmd->add_option("--levels", a.levels, "levels of a progressive bake, e.g. 1,2,4: T.L{r}.pprt side by side");
  cmd->add_option("--width", a.width, "width of one render")->capture_default_str()->check(CLI::Range(1, 16384));
  cmd->add_option("--height", a.height, "height of one render")->capture_default_str()->check(CLI::Range(1, 16384));
  cmd->add_option("--azimuth", a.azimuth, "camera azimuth about +Y in degrees (0 = from +Z)")->capture_default_str();
  cmd->add_option("--elevation", a.elevation, "camera elevation in degrees")->capture_default_str();
  cmd->add_option("--distance", a.distance, "camera distance (0 = frame the bounding box)")->capture_default_str();
  cmd->add_option("--fov", a.fov, "vertical field of view in degrees")->capture_default_str()->check(CLI::Range(1.0, 179.0));
  a.exposureOpt = cmd->add_option("--exposure", a.exposure, "exposure in EV (multiplies by 2^EV; default: auto)");
  cmd->add_option("--samples", a.samples, "rays per pixel per axis (antialiasing)")->capture_default_str()->check(CLI::Range(1, 8));
  cmd->add_option("--device", a.device, "OpenCL device (index or name substring)");
  cmd->add_flag("-q,--quiet", a.quiet, "print nothing");
  cmd->callback([&run] { run = [] { return runRender(a); }; });
}

}  // namespace cli
