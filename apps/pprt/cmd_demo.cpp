// pprt demo: the embedded scene (pprtNewViewDefaultScene: the one `pprt view` shows) baked
// progressively under the embedded default sky, each level relit and written as it is published.
#include <sys/stat.h>

#include <cstdio>
#include <unistd.h>

#include "cli.h"
#include "pprt/pprt_view.h"

namespace cli {

void addDemoCommand(CLI::App& app, std::function<int()>& run) {
  static std::string outDir = "pprt-demo", envSpec = "sky";
  static int level = 4, bounces = 8;
  static bool quiet = false;
  CLI::App* cmd = app.add_subcommand("demo", "bake the embedded default scene progressively under the default sky");
  cmd->add_option("-o,--output-dir", outDir, "folder for T.L{r}.pprt and radiance.L{r}.ply")->capture_default_str();
  cmd->add_option("--level", level, "last level")->capture_default_str()->check(CLI::Range(0, 6));
  cmd->add_option("--bounces", bounces, "IR bounce cap")->capture_default_str();
  cmd->add_option("--env", envSpec, "environment (default: the embedded sky)")->capture_default_str();
  cmd->add_flag("-q,--quiet", quiet, "less output");
  cmd->callback([&run] {
    run = [] {
      mkdir(outDir.c_str(), 0755);
      pprt::DeviceRef dev = openDevice();
      EnvOptions eo;
      eo.spec = envSpec;
      pprt::EnvironmentRef env = eo.open(dev);
      PPRTScene rawScene = nullptr;
      const PPRTError made = pprtNewViewDefaultScene(dev.get(), &rawScene);
      if (made != PPRT_ERROR_NONE) throw pprt::Exception(made, viewErrorMessage());
      pprt::SceneRef s(rawScene);
      int64_t numVertices = 0, numTriangles = 0;
      pprt::check(pprtGetSceneInt(s.get(), "vertices", &numVertices), dev.get());
      pprt::check(pprtGetSceneInt(s.get(), "triangles", &numTriangles), dev.get());
      PPRTBake rawBake = nullptr;
      pprt::check(pprtNewBake(s.get(), &rawBake), dev.get());
      pprt::BakeRef bake(rawBake);
      pprt::check(pprtSetBakeInt(bake.get(), "level", level), dev.get());
      pprt::check(pprtSetBakeInt(bake.get(), "bounces", bounces), dev.get());
      pprt::check(pprtSetBakeInt(bake.get(), "progressive", 1), dev.get());
      struct Ctx {
        pprt::DeviceRef* dev;
        pprt::EnvironmentRef* env;
      } ctx{&dev, &env};
      auto onLevel = [](void* user, PPRTTransport t, const PPRTLevelInfo* info) -> int {
        auto* c = static_cast<Ctx*>(user);
        pprtRetainTransport(t);
        pprt::TransportRef ref(t);
        std::string base = outDir + "/T.L" + std::to_string(info->level) + ".pprt";
        pprt::check(pprtSaveTransport(t, base.c_str()), c->dev->get());
        std::string ply = outDir + "/radiance.L" + std::to_string(info->level) + ".ply";
        relightToPly(*c->dev, ref, *c->env, ply, true);
        std::printf("level %d: %4d directions, published at %8.1f ms (%lld new rays, %lld reused, %d bounces) -> %s, %s\n",
                    info->level, info->cells, info->publishedMs, (long long)info->raysTraced,
                    (long long)info->raysReused, info->bounces, base.c_str(), ply.c_str());
        std::fflush(stdout);
        return interrupted ? 0 : 1;
      };
      pprt::check(pprtSetBakeLevelCallback(bake.get(), onLevel, &ctx), dev.get());
      pprt::check(pprtCommitBake(bake.get()), dev.get());
      std::printf("pprt demo: %lld vertices, %lld triangles, levels 0..%d, environment %s\n", (long long)numVertices,
                  (long long)numTriangles, level, envSpec.c_str());
      PPRTTransport out = nullptr;
      pprt::check(pprtExecuteBake(bake.get(), &out), dev.get());
      pprt::TransportRef t(out);
      const char* report = nullptr;
      pprt::check(pprtGetBakeReport(bake.get(), &report), dev.get());
      if (!quiet) printBakeReport(report);

      // A picture of the last level, relit under the sky it was baked for, from across the shadows of
      // its sun (which shines from 34 degrees azimuth).
      const int w = 800, h = 500;
      int64_t nv = pprt::transportInt(t, "vertices", dev.get());
      std::vector<float> rgb(size_t(3 * nv)), image(size_t(3 * w * h)), coverage(size_t(w * h));
      pprt::check(pprtRelight(t.get(), env.get(), rgb.data(), rgb.size()), dev.get());
      PPRTCamera cam{};
      pprt::check(pprtRenderDefaultCamera(t.get(), -50.0, 30.0, 0.0, 40.0, double(w) / h, &cam), dev.get());
      pprt::check(pprtRenderImage(t.get(), rgb.data(), rgb.size(), env.get(), &cam, w, h, 2, image.data(), coverage.data()),
                  dev.get());
      double ev = 0;
      pprt::check(pprtImageAutoExposure(image.data(), coverage.data(), w, h, &ev), nullptr);
      std::vector<uint8_t> srgb(image.size());
      pprt::check(pprtToneMapImage(image.data(), w, h, ev, srgb.data()), nullptr);
      std::string png = outDir + "/demo.png";
      pprt::check(pprtWriteImagePNG(png.c_str(), srgb.data(), w, h), nullptr);
      std::printf("wrote %s\n", png.c_str());
      return 0;
    };
  });
}

}  // namespace cli
