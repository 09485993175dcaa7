// pprt view [MESH]: bakes progressively and shows the model relighting as it refines, in a browser
// (libpprt_view, include/pprt/pprt_view.h). Without a mesh: the embedded scene.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "cli.h"
#include "pprt/pprt_view.h"

namespace cli {

namespace {

struct ViewArgs {
  std::string mesh, output, device, albedo;
  std::vector<std::string> envs;
  int level = 4, bounces = 8, port = 8000;
  bool noOpen = false;
};

void onUrl(void* user, const char* url) {
  const auto* a = static_cast<const ViewArgs*>(user);
  std::printf("pprt view: serving %s (Ctrl-C to stop)\n", url);
  std::fflush(stdout);
  if (!a->noOpen) {
    // In the background: the opener may block until the browser exits. The URL is ours (digits).
    if (std::system("command -v xdg-open >/dev/null 2>&1") != 0)
      std::fprintf(stderr, "pprt view: no xdg-open to start a browser; open %s\n", url);
    else if (std::system(("xdg-open '" + std::string(url) + "' >/dev/null 2>&1 &").c_str()) != 0)
      std::fprintf(stderr, "pprt view: could not start a browser; open %s\n", url);
  }
}

int shouldStop(void*) { return interrupted ? 1 : 0; }

int runView(ViewArgs& a) {
  pprt::DeviceRef dev = openDevice(a.device);
  std::vector<pprt::EnvironmentRef> envs;
  for (const std::string& spec : a.envs) {
    EnvOptions eo;
    eo.spec = spec;
    envs.push_back(eo.open(dev));  // a bad map fails here, before the server starts
  }
  pprt::SceneRef scene;
  if (a.mesh.empty()) {
    PPRTScene s = nullptr;
    const PPRTError e = pprtNewViewDefaultScene(dev.get(), &s);
    if (e != PPRT_ERROR_NONE) throw pprt::Exception(e, viewErrorMessage());
    scene = pprt::SceneRef(s);
  } else {
    scene = pprt::loadScene(dev, a.mesh);
  }
  if (!a.albedo.empty()) {
    std::vector<float> rgb = parseTriple(a.albedo, "--albedo");
    pprt::check(pprtSetSceneAlbedo(scene.get(), rgb[0], rgb[1], rgb[2]), dev.get());
  }
  std::vector<PPRTEnvironment> raw;
  for (auto& e : envs) raw.push_back(e.get());
  PPRTViewOptions o;
  pprtViewOptionsDefaults(&o);
  o.envs = raw.data();
  o.numEnvs = raw.size();
  o.level = a.level;
  o.bounces = a.bounces;
  o.port = a.port;
  o.output = a.output.empty() ? nullptr : a.output.c_str();
  o.onUrl = &onUrl;
  o.shouldStop = &shouldStop;
  o.user = &a;
  const PPRTError e = pprtServeView(dev.get(), scene.get(), &o);
  if (e != PPRT_ERROR_NONE) throw pprt::Exception(e, std::string(pprtGetErrorString(e)) + ": " + viewErrorMessage());
  std::printf("pprt view: stopped\n");
  return 0;
}

}  // namespace

void addViewCommand(CLI::App& app, std::function<int()>& run) {
  static ViewArgs a;
  CLI::App* cmd = app.add_subcommand("view", "bake progressively and watch the model relight as it refines, in a browser");
  cmd->add_option("mesh", a.mesh, "input mesh (default: the embedded scene)");
  cmd->add_option("--env", a.envs, "lights to choose from (the embedded sky is always offered too): .exr/.hdr/.pfm files or constant:R,G,B");
  cmd->add_option("--level", a.level, "last level: 6*4^r directions")->capture_default_str()->check(CLI::Range(0, 7));
  cmd->add_option("--bounces", a.bounces, "IR bounce cap")->capture_default_str()->check(CLI::Range(0, 1000));
  cmd->add_option("--port", a.port, "port on 127.0.0.1 (0: any free port)")->capture_default_str()->check(CLI::Range(0, 65535));
  cmd->add_option("-o,--output", a.output, "also write the level files as `pprt bake --progressive -o` does");
  cmd->add_option("--albedo", a.albedo, "one albedo R,G,B (default: file colours, else 0.8)");
  cmd->add_option("--device", a.device, "OpenCL device (index or name substring; default $PPRT_DEVICE or PoCL CPU)");
  cmd->add_flag("--no-open", a.noOpen, "only print the URL, do not open a browser");
  cmd->callback([&run] { run = [] { return runView(a); }; });
}

}  // namespace cli
