// pprt env ENV -o env.png [--level R]: the map as a lat-long preview (top) and, below, the same
// directions showing the mean radiance of the level-R cell they fall in: the lighting a level-R
// transport actually sees.
#include <cstdio>

#include "cli.h"

namespace cli {

namespace {

struct EnvArgs {
  std::string output, exr;
  int level = 2, width = 512;
  double exposure = 0;
  bool quiet = false;
  EnvOptions env;
  CLI::Option* exposureOpt = nullptr;
};

int runEnv(EnvArgs& a) {
  pprt::DeviceRef dev = openDevice();
  pprt::EnvironmentRef env = a.env.open(dev);
  const int W = a.width, H = std::max(1, a.width / 2);
  std::vector<float> both(size_t(6) * W * H);  // top: the map, bottom: its level-R cells
  pprt::check(pprtRenderEnvironmentImage(env.get(), -1, W, H, both.data()), dev.get());
  pprt::check(pprtRenderEnvironmentImage(env.get(), a.level, W, H, both.data() + size_t(3) * W * H), dev.get());
  double ev = a.exposure;
  // Exposed for the map alone, so the two halves compare like for like.
  if (!a.exposureOpt->count()) pprt::check(pprtImageAutoExposure(both.data(), nullptr, W, H, &ev));
  std::vector<uint8_t> toned(both.size());
  pprt::check(pprtToneMapImage(both.data(), W, 2 * H, ev, toned.data()));

  const char* layout = nullptr;
  pprt::check(pprtGetEnvironmentString(env.get(), "layout_used", &layout), dev.get());
  const std::string name = a.env.spec.substr(a.env.spec.find_last_of('/') + 1);  // npos + 1 = 0
  const std::string captions[2] = {
      name + " (" + layout + ", lat-long preview)",
      "level " + std::to_string(a.level) + ": " + std::to_string(6LL << (2 * a.level)) + " cells (cell means)"};
  // One text size for both captions: the largest (up to W / 32 pixels) at which both fit the width.
  int size = std::max(8, std::min(24, W / 32)), tw = 0, th = 0;
  for (const auto& c : captions) {
    pprt::check(pprtDrawImageText(nullptr, 0, 0, 0, 0, size, c.c_str(), 0, 0, 0, &tw, &th));
    while (size > 8 && tw > W - 8) {
      --size;
      pprt::check(pprtDrawImageText(nullptr, 0, 0, 0, 0, size, c.c_str(), 0, 0, 0, &tw, &th));
    }
  }
  const int strip = th + size / 2 + 4, ch = 2 * (H + strip);
  std::vector<uint8_t> canvas(3 * size_t(W) * ch, 255);
  for (int half = 0; half < 2; ++half) {
    const int top = half * (H + strip);
    pprt::check(pprtDrawImageText(canvas.data(), W, ch, 4, top + (strip - th) / 2, size, captions[half].c_str(), 0, 0,
                                  0, nullptr, nullptr));
    std::copy_n(&toned[3 * size_t(half) * W * H], 3 * size_t(W) * H, &canvas[3 * size_t(top + strip) * W]);
  }
  if (!a.exr.empty()) pprt::check(pprtWriteImageEXR(a.exr.c_str(), both.data(), W, 2 * H));
  PPRTError e = pprtWriteImagePNG(a.output.c_str(), canvas.data(), W, ch);
  if (e != PPRT_ERROR_NONE) {
    const char* m = nullptr;
    pprtGetDeviceError(nullptr, &m);
    std::string message = m ? m : "";
    if (!a.exr.empty()) std::remove(a.exr.c_str());  // a failed command leaves no output
    throw pprt::Exception(e, std::string(pprtGetErrorString(e)) + ": " + message);
  }
  if (!a.quiet) std::printf("exposure %+.2f EV%s\nwrote %s (%d x %d)\n", ev, a.exposureOpt->count() ? "" : " (auto)",
                            a.output.c_str(), W, ch);
  return 0;
}

}  // namespace

void addEnvCommand(CLI::App& app, std::function<int()>& run) {
  static EnvArgs a;
  CLI::App* cmd = app.add_subcommand("env", "preview an environment and its projection onto level-R cells (PNG)");
  cmd->add_option("environment", a.env.spec, "an .exr/.hdr/.pfm file, constant:R,G,B or sky")->required();
  cmd->add_option("--env-layout", a.env.layout, "auto|latlong|cube|cross|probe")->capture_default_str();
  cmd->add_option("--env-rotate", a.env.rotate, "rotation about +Y in degrees")->capture_default_str();
  cmd->add_option("--env-scale", a.env.scale, "radiance scale")->capture_default_str();
  cmd->add_option("-o,--output", a.output, "PNG")->required();
  cmd->add_option("--exr", a.exr, "also write both halves, linear, as OpenEXR");
  cmd->add_option("--level", a.level, "cell level R (6*4^R cells)")->capture_default_str()->check(CLI::Range(0, 7));
  cmd->add_option("--width", a.width, "preview width (height = width / 2 per half)")->capture_default_str()->check(CLI::Range(2, 16384));
  a.exposureOpt = cmd->add_option("--exposure", a.exposure, "exposure in EV (default: auto)");
  cmd->add_flag("-q,--quiet", a.quiet, "print nothing");
  cmd->callback([&run] { run = [] { return runEnv(a); }; });
}

}  // namespace cli
