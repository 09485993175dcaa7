// pprt reference MESH --env ENV --bounces N --spp S -o ref.ply: the path-traced ground truth
// (pprtReferenceRadiance): per-vertex radiance and, optionally, its standard error.
#include <chrono>
#include <cmath>
#include <cstdio>

#include "cli.h"

namespace cli {

void addReferenceCommand(CLI::App& app, std::function<int()>& run) {
  static std::string mesh, output, stderrOutput, albedo, device, sampling = "auto";
  static EnvOptions env;
  static int bounces = 2, threads = 0;
  static int64_t spp = 256;
  static uint64_t seed = 1;
  static bool quiet = false;
  CLI::App* cmd = app.add_subcommand(
      "reference", "ground-truth per-vertex radiance by double-precision Monte Carlo path tracing (PLY)");
  cmd->add_option("mesh", mesh, "mesh (.ply, .obj, .off, .stl)")->required();
  env.add(cmd, true);
  cmd->add_option("--bounces", bounces, "reflections after the first (0 = direct light only)")->capture_default_str();
  cmd->add_option("--spp", spp, "paths per vertex (>= 2)")->capture_default_str();
  cmd->add_option("--seed", seed, "random seed")->capture_default_str();
  cmd->add_option("--sampling", sampling,
                  "cosine: cosine-weighted directions only; mis: also importance-sample the environment "
                  "(next-event estimation, MIS); auto: mis for image maps")
      ->check(CLI::IsMember({"auto", "cosine", "mis"}))
      ->capture_default_str();
  cmd->add_option("--albedo", albedo, "R,G,B (or one grey value) for every vertex; default: the file's colours, else 0.8");
  cmd->add_option("--threads", threads, "threads (0 = all cores)")->capture_default_str();
  cmd->add_option("--device", device, "OpenCL device (index or name substring)");
  cmd->add_option("-o,--output", output, "radiance PLY")->required();
  cmd->add_option("--stderr-output", stderrOutput, "PLY whose red green blue are the standard errors");
  cmd->add_flag("-q,--quiet", quiet, "print nothing");
  cmd->callback([&run] {
    run = [] {
      pprt::DeviceRef dev = openDevice(device);
      pprt::EnvironmentRef e = env.open(dev);
      pprt::SceneRef scene = pprt::loadScene(dev, mesh);
      if (!albedo.empty()) {
        std::vector<float> rgb = parseTriple(albedo, "--albedo");
        pprt::check(pprtSetSceneAlbedo(scene.get(), rgb[0], rgb[1], rgb[2]), dev.get());
      }
      int64_t nv = 0;
      pprt::check(pprtGetSceneInt(scene.get(), "vertices", &nv), dev.get());
      std::vector<float> rgb(size_t(3 * nv)), se(size_t(3 * nv));
      auto t0 = std::chrono::steady_clock::now();
      PPRTReferenceSampling mode = sampling == "cosine" ? PPRT_REFERENCE_SAMPLING_COSINE
                                   : sampling == "mis"  ? PPRT_REFERENCE_SAMPLING_MIS
                                                        : PPRT_REFERENCE_SAMPLING_AUTO;
      pprt::check(pprtReferenceRadiance(scene.get(), e.get(), bounces, spp, seed, mode, threads, rgb.data(), se.data(),
                                        rgb.size()),
                  dev.get());
      double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      pprt::check(pprtSaveSceneRadiancePLY(scene.get(), rgb.data(), rgb.size(), output.c_str()), dev.get());
      if (!stderrOutput.empty())
        pprt::check(pprtSaveSceneRadiancePLY(scene.get(), se.data(), se.size(), stderrOutput.c_str()), dev.get());
      if (!quiet) {
        // Luminance summary over the vertices that got light.
        double sumY = 0, sumVar = 0;
        int64_t lit = 0;
        for (int64_t v = 0; v < nv; ++v) {
          const float* c = &rgb[size_t(3 * v)];
          const float* d = &se[size_t(3 * v)];
          double y = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
          if (y <= 0) continue;
          double sy = 0.2126 * d[0] + 0.7152 * d[1] + 0.0722 * d[2];  // an upper bound (channels correlated)
          sumY += y;
          sumVar += sy * sy;
          ++lit;
        }
        double meanY = lit ? sumY / double(lit) : 0;
        std::printf("reference: %lld vertices, %d bounces, %lld paths each, %.2f s; mean luminance %.6g, "
                    "RMS standard error %.3g%% of it\n",
                    (long long)nv, bounces, (long long)spp, s, meanY,
                    meanY > 0 ? 100.0 * std::sqrt(sumVar / double(lit)) / meanY : 0.0);
        std::printf("wrote %s\n", output.c_str());
        if (!stderrOutput.empty()) std::printf("wrote %s\n", stderrOutput.c_str());
      }
      return 0;
    };
  });
}

}  // namespace cli
