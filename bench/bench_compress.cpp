// pprt-bench-compress: size against relight error for compact transports (issue 20). For each mesh
// and level it bakes the dense transport (grey 0.8), relights it under each map as the reference,
// then for each Haar budget compresses and reports the size (stored bytes against the dense floats),
// the relative RMSE of the relit radiance against the dense relight (||r - r_dense|| / ||r_dense||
// over every vertex and channel) and the relight time per frame on the OpenCL device (median of
// --frames runs, light and output on the device, clFinish included) for dense and compact forms,
// and the first run's (a compact transport's first relight lists the indices it keeps).
// Then SH transfer of orders 2..10 (pprt export --sh N; size = channels * vertices * N^2 floats, the
// grey transport's one channel) relit with each map's SH projection, sum_i t_i l_i: its error against
// the same dense relight (the band limit's error), and the time of that sum per frame on the host
// (one thread, float; what a vertex shader does).
// Reads meshes and maps from --data (default $PPRT_DATA_DIR, else ../shared/data) and says so.
// Writes CSV (bench/plot_compress.py draws it). Uses internals.
//
// pprt-bench-compress [--data DIR] [--meshes bun_zipper.ply,dragon_vrip_res3.ply] [--levels 4,5]
//                     [--bounces 2] [--frames 15] [--keep F,F,...] [--sh N,N,... | --sh 0] [--csv FILE]
// (--keep: budgets as fractions of the cells kept per vertex; --sh 0: no SH rows)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/sysinfo.h"
#include "device/opencl.h"
#include "envmap/envmap.h"
#include "scene/scene.h"
#include "sh/sh_basis.h"
#include "sh/sh_project.h"
#include "sphere/cells.h"
#include "transport/bake.h"
#include "transport/transport.h"

using namespace pprt;

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(item);
  return out;
}

double relativeRmse(const std::vector<float>& got, const std::vector<float>& ref) {
  double e = 0, n = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    e += std::pow(double(got[i]) - ref[i], 2);
    n += double(ref[i]) * ref[i];
  }
  return n > 0 ? std::sqrt(e / n) : 0.0;
}

// Relight times on the device, light and output resident there: the median per frame, and the
// first run's (a compact transport's first relight also lists its indices).
struct RelightTimes {
  double median, first;
};
RelightTimes relightMs(const Transport& t, const std::vector<float>& light, int frames) {
  cl_context ctx = t.device->context();
  ClBuffer l(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, light.size() * sizeof(float), const_cast<float*>(light.data()));
  ClBuffer out(ctx, CL_MEM_WRITE_ONLY, size_t(3) * t.vertices * sizeof(float));
  std::vector<double> ms;
  double first = 0;
  for (int f = 0; f < frames + 1; ++f) {
    Timer timer;
    relight(t, l.get(), 0, out.get(), 0);
    {
      std::lock_guard<std::mutex> g(t.device->lock());
      checkCL(clFinish(t.device->queue()), "clFinish");
    }
    if (f > 0) ms.push_back(timer.ms());
    else first = timer.ms();
  }
  std::sort(ms.begin(), ms.end());
  return {ms[ms.size() / 2], first};
}

}  // namespace

int main(int argc, char** argv) {
  const char* envData = std::getenv("PPRT_DATA_DIR");
  std::string data = envData && *envData ? envData : "../shared/data", csv = "bench_compress.csv";
  std::vector<std::string> meshes = {"bun_zipper.ply", "dragon_vrip_res3.ply"};
  std::vector<int> levels = {4, 5};
  int bounces = 2, frames = 15;
  // Budgets as fractions of the cells kept per vertex (K = fraction * cells); SH orders.
  std::vector<int> orders = {2, 3, 4, 6, 8, 10};
  std::vector<double> fractions = {1.0 / 128, 1.0 / 64, 1.0 / 32, 1.0 / 16, 1.0 / 8, 3.0 / 16, 1.0 / 4, 3.0 / 8};
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (a == "--data") data = next();
    else if (a == "--meshes") meshes = split(next());
    else if (a == "--levels") {
      levels.clear();
      for (const std::string& l : split(next())) levels.push_back(std::stoi(l));
    } else if (a == "--bounces") bounces = std::stoi(next());
    else if (a == "--frames") frames = std::max(1, std::stoi(next()));
    else if (a == "--csv") csv = next();
    else if (a == "--keep") {
      fractions.clear();
      for (const std::string& f : split(next())) fractions.push_back(std::stod(f));
    } else if (a == "--sh") {
      orders.clear();
      for (const std::string& o : split(next()))
        if (std::stoi(o) > 0) orders.push_back(std::stoi(o));
    } else {
      std::fprintf(stderr,
                   "usage: pprt-bench-compress [--data DIR] [--meshes a.ply,b.ply] [--levels 4,5] [--bounces 2] "
                   "[--frames 15] [--keep F,...] [--sh N,... | 0] [--csv FILE]\n");
      return 2;
    }
  }
  const std::vector<std::pair<std::string, std::string>> maps = {
      {"rnl", "rnl_cross.hdr"}, {"stpeters", "stpeters_cross.hdr"}, {"grace", "grace_cross.hdr"}};
  try {
    std::printf("pprt-bench-compress: data from %s (meshes/, envmaps/); %d bounces, grey 0.8; %d threads\n", data.c_str(),
                bounces, hardwareThreads());
    auto dev = std::make_shared<ClDevice>(std::map<std::string, std::string>{}, nullptr);
    dev->waitForProgram();
    std::printf("device: %s\n", dev->name().c_str());
    std::vector<EnvironmentMap> envs;
    for (const auto& m : maps) envs.push_back(loadEnvironment(data + "/envmaps/" + m.second));
    std::vector<std::vector<float>> envSH;  // per map, order 10: [i][rgb]; lower orders are prefixes
    for (const auto& e : envs) envSH.push_back(projectEnvironmentSH(e, 10));
    FILE* out = std::fopen(csv.c_str(), "w");
    if (!out) throw std::runtime_error("cannot write " + csv);
    std::fprintf(out, "mesh,vertices,level,cells,form,keep_fraction,kept_per_row,bytes,size_pct,map,rel_rmse_pct,relight_ms,"
                      "compress_ms,bake_ms,first_relight_ms\n");
    for (const std::string& meshName : meshes) {
      auto scene = std::make_shared<SceneData>(loadScene(data + "/meshes/" + meshName));
      for (float& a : scene->albedo) a = 0.8f;
      for (int level : levels) {
        BakeOptions o;
        o.level = level;
        o.bounces = bounces;
        Timer bakeTimer;
        BakeResult baked = runBake(dev, scene, o, {});
        const double bakeMs = bakeTimer.ms();
        const Transport& dense = *baked.transport;
        std::vector<std::vector<float>> lights, reference;
        for (const auto& e : envs) {
          lights.push_back(projectEnvironment(e, level));
          reference.push_back(relightHost(dense, lights.back()));
        }
        const RelightTimes denseTimes = relightMs(dense, lights[1], frames);
        const double denseMs = denseTimes.median;
        std::printf("\n%s level %d: %u vertices, %u cells, dense %.1f MiB, bake %.0f ms, dense relight %.2f ms\n",
                    meshName.c_str(), level, dense.vertices, dense.cells, dense.bytes() / 1048576.0, bakeMs, denseMs);
        std::printf("  %-8s %9s %8s %9s  %-28s %9s %10s %10s\n", "keep", "per row", "size %", "MiB",
                    "rel. RMSE % rnl/stp/grace", "relight", "compress", "1st relight");
        for (size_t m = 0; m < maps.size(); ++m)
          std::fprintf(out, "%s,%u,%d,%u,dense,1,%u,%zu,100,%s,0,%.3f,0,%.0f,%.3f\n", meshName.c_str(), dense.vertices,
                       level, dense.cells, dense.cells, dense.bytes(), maps[m].first.c_str(), denseMs, bakeMs,
                       denseTimes.first);
        for (double f : fractions) {
          Timer ct;
          auto compact = compressTransport(dense, {HaarBudget::Kind::Keep, std::max(1.0, f * dense.cells)});
          const double compressMs = ct.ms();
          const double perRow = double(compact->haar->kept()) / double(compact->haar->rows());
          const double sizePct = 100.0 * double(compact->storedBytes()) / double(dense.bytes());
          const RelightTimes times = relightMs(*compact, lights[1], frames);
          const double ms = times.median;
          std::string errs;
          for (size_t m = 0; m < maps.size(); ++m) {
            const double e = 100.0 * relativeRmse(relightHost(*compact, lights[m]), reference[m]);
            char buf[32];
            std::snprintf(buf, sizeof buf, "%s%.3f", m ? " / " : "", e);
            errs += buf;
            std::fprintf(out, "%s,%u,%d,%u,haar,%.6f,%.2f,%zu,%.3f,%s,%.4f,%.3f,%.0f,%.0f,%.3f\n", meshName.c_str(),
                         dense.vertices, level, dense.cells, f, perRow, compact->storedBytes(), sizePct,
                         maps[m].first.c_str(), e, ms, compressMs, bakeMs, times.first);
          }
          std::printf("  %-8.4f %9.1f %8.2f %9.1f  %-28s %7.2f ms %7.0f ms %8.1f ms\n", f, perRow, sizePct,
                      compact->storedBytes() / 1048576.0, errs.c_str(), ms, compressMs, times.first);
          std::fflush(stdout);
        }
        std::vector<float> denseFloats(dense.floatCount());
        dense.read(denseFloats.data());
        for (int order : orders) {
          Timer st;
          const std::vector<float> sh = projectTransportSH(denseFloats.data(), dense.channels, dense.vertices, level, order);
          const double projectMs = st.ms();
          const int n = shCount(order);
          const size_t bytes = size_t(dense.channels) * dense.vertices * size_t(n) * sizeof(float);
          const double sizePct = 100.0 * double(bytes) / double(dense.bytes());
          std::string errs;
          double ms = 0;
          for (size_t m = 0; m < maps.size(); ++m) {
            std::vector<float> rgb(size_t(3) * dense.vertices);
            std::vector<double> times;
            for (int f = 0; f < (m == 1 ? frames : 1); ++f) {
              Timer rt;
              for (uint32_t v = 0; v < dense.vertices; ++v) {
                const float* t = sh.data() + size_t(v) * n * 3;
                float r = 0, g = 0, b = 0;
                for (int i = 0; i < n; ++i) {
                  r += t[3 * i] * envSH[m][3 * i];
                  g += t[3 * i + 1] * envSH[m][3 * i + 1];
                  b += t[3 * i + 2] * envSH[m][3 * i + 2];
                }
                rgb[3 * v] = r;
                rgb[3 * v + 1] = g;
                rgb[3 * v + 2] = b;
              }
              times.push_back(rt.ms());
            }
            std::sort(times.begin(), times.end());
            const double mapMs = times[times.size() / 2];  // St. Peter's: median of --frames; the others one run
            if (m == 1) ms = mapMs;
            const double e = 100.0 * relativeRmse(rgb, reference[m]);
            char buf[32];
            std::snprintf(buf, sizeof buf, "%s%.3f", m ? " / " : "", e);
            errs += buf;
            std::fprintf(out, "%s,%u,%d,%u,sh%d,0,%d,%zu,%.3f,%s,%.4f,%.3f,%.0f,%.0f,\n", meshName.c_str(), dense.vertices,
                         level, dense.cells, order, n, bytes, sizePct, maps[m].first.c_str(), e, mapMs, projectMs, bakeMs);
          }
          std::printf("  SH %-5d %9d %8.2f %9.1f  %-28s %7.2f ms %7.0f ms (host sum; projection)\n", order, n, sizePct,
                      bytes / 1048576.0, errs.c_str(), ms, projectMs);
        }
      }
    }
    std::fclose(out);
    std::printf("\nwrote %s\n", csv.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-bench-compress: %s\n", e.what());
    return 1;
  }
  return 0;
}
