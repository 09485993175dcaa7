// pprt demo: the embedded default scene (a sphere and a box on a ground plane) baked progressively
// under the embedded default sky, each level relit and written as it is published.
#include <sys/stat.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <unistd.h>

#include "cli.h"

namespace cli {

namespace {

struct Geometry {
  std::vector<float> positions;
  std::vector<uint32_t> triangles;
  std::vector<float> albedo;
  void add(const Geometry& g) {
    uint32_t base = uint32_t(positions.size() / 3);
    positions.insert(positions.end(), g.positions.begin(), g.positions.end());
    albedo.insert(albedo.end(), g.albedo.begin(), g.albedo.end());
    for (uint32_t t : g.triangles) triangles.push_back(base + t);
  }
  void paint(float r, float g, float b) {
    albedo.clear();
    for (size_t i = 0; i < positions.size() / 3; ++i) albedo.insert(albedo.end(), {r, g, b});
  }
};

// n x n grid on y = 0, facing +Y.
Geometry ground(float half, int n) {
  Geometry g;
  for (int i = 0; i <= n; ++i)
    for (int k = 0; k <= n; ++k) g.positions.insert(g.positions.end(), {-half + 2 * half * k / n, 0.0f, -half + 2 * half * i / n});
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < n; ++k) {
      uint32_t a = uint32_t(i * (n + 1) + k), b = a + 1, c = a + uint32_t(n + 1), d = c + 1;
      g.triangles.insert(g.triangles.end(), {a, c, b, b, c, d});
    }
  return g;
}

// Latitude-longitude sphere (outward winding).
Geometry sphere(float cx, float cy, float cz, float r, int rings, int segments) {
  Geometry g;
  for (int i = 0; i <= rings; ++i) {
    double th = M_PI * i / rings;
    for (int k = 0; k < segments; ++k) {
      double ph = 2 * M_PI * k / segments;
      g.positions.insert(g.positions.end(), {float(cx + r * std::sin(th) * std::cos(ph)), float(cy + r * std::cos(th)),
                                             float(cz + r * std::sin(th) * std::sin(ph))});
    }
  }
  for (int i = 0; i < rings; ++i)
    for (int k = 0; k < segments; ++k) {
      uint32_t a = uint32_t(i * segments + k), b = uint32_t(i * segments + (k + 1) % segments);
      uint32_t c = a + uint32_t(segments), d = b + uint32_t(segments);
      if (i > 0) g.triangles.insert(g.triangles.end(), {a, b, c});
      if (i < rings - 1) g.triangles.insert(g.triangles.end(), {b, d, c});
    }
  return g;
}

// Axis-aligned box resting on the ground, each face an n x n grid with its own vertices.
Geometry box(float cx, float cz, float half, float height, int n) {
  Geometry g;
  auto face = [&](int axis, float sign) {
    uint32_t base = uint32_t(g.positions.size() / 3);
    int u = (axis + 1) % 3, w = (axis + 2) % 3;
    float lo[3] = {cx - half, 0.0f, cz - half}, hi[3] = {cx + half, height, cz + half};
    for (int i = 0; i <= n; ++i)
      for (int k = 0; k <= n; ++k) {
        float p[3];
        p[axis] = sign > 0 ? hi[axis] : lo[axis];
        p[u] = lo[u] + (hi[u] - lo[u]) * i / n;
        p[w] = lo[w] + (hi[w] - lo[w]) * k / n;
        g.positions.insert(g.positions.end(), {p[0], p[1], p[2]});
      }
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < n; ++k) {
        uint32_t a = base + uint32_t(i * (n + 1) + k), b = a + uint32_t(n + 1), c = b + 1, d = a + 1;
        if (sign > 0) g.triangles.insert(g.triangles.end(), {a, b, c, a, c, d});
        else g.triangles.insert(g.triangles.end(), {a, c, b, a, d, c});
      }
  };
  for (int axis = 0; axis < 3; ++axis) {
    face(axis, 1.0f);
    if (axis != 1) face(axis, -1.0f);  // no bottom face: it lies on the ground
  }
  return g;
}

}  // namespace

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
      Geometry scene = ground(2.0f, 48);
      scene.paint(0.75f, 0.75f, 0.72f);
      Geometry ball = sphere(-0.45f, 0.5f, 0.1f, 0.5f, 48, 96);
      ball.paint(0.85f, 0.25f, 0.2f);
      scene.add(ball);
      Geometry block = box(0.65f, -0.2f, 0.3f, 0.8f, 12);
      block.paint(0.3f, 0.5f, 0.85f);
      scene.add(block);

      pprt::DeviceRef dev = openDevice();
      EnvOptions eo;
      eo.spec = envSpec;
      pprt::EnvironmentRef env = eo.open(dev);
      PPRTScene rawScene = nullptr;
      pprt::check(pprtNewSceneFromArrays(dev.get(), scene.positions.data(), scene.positions.size() / 3,
                                         scene.triangles.data(), scene.triangles.size() / 3, nullptr, &rawScene),
                  dev.get());
      pprt::SceneRef s(rawScene);
      pprt::check(pprtSetSceneVertexAlbedo(s.get(), scene.albedo.data()), dev.get());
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
      std::printf("pprt demo: %zu vertices, %zu triangles, levels 0..%d, environment %s\n", scene.positions.size() / 3,
                  scene.triangles.size() / 3, level, envSpec.c_str());
      PPRTTransport out = nullptr;
      pprt::check(pprtExecuteBake(bake.get(), &out), dev.get());
      pprt::TransportRef t(out);
      const char* report = nullptr;
      pprt::check(pprtGetBakeReport(bake.get(), &report), dev.get());
      if (!quiet) printBakeReport(report);

      // A picture of the last level, relit under the sky it was baked for.
      const int w = 800, h = 500;
      int64_t nv = pprt::transportInt(t, "vertices", dev.get());
      std::vector<float> rgb(size_t(3 * nv)), image(size_t(3 * w * h)), coverage(size_t(w * h));
      pprt::check(pprtRelight(t.get(), env.get(), rgb.data(), rgb.size()), dev.get());
      PPRTCamera cam{};
      pprt::check(pprtRenderDefaultCamera(t.get(), 35.0, 25.0, 0.0, 40.0, double(w) / h, &cam), dev.get());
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
