// pprt export T.pprt --sh N -o PREFIX [--env ENV]: per-vertex SH transfer for real-time engines
// (docs/design.md, "SH exports"): PREFIX.bin (float32, little-endian, [vertex][i][rgb]) with its
// sidecar PREFIX.json; with --env also the environment's SH coefficients, PREFIX.env.bin/.json.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>

#include "cli.h"

namespace cli {

namespace {

constexpr int kExportFormatVersion = 1;

struct ExportArgs {
  std::string input, prefix;
  int order = 3;
  bool quiet = false;
  EnvOptions env;
};

// The floats as little-endian bytes, whatever the host's byte order.
std::string littleEndian(const std::vector<float>& v) {
  std::string out(v.size() * 4, '\0');
  for (size_t k = 0; k < v.size(); ++k) {
    uint32_t u;
    std::memcpy(&u, &v[k], 4);
    for (int b = 0; b < 4; ++b) out[4 * k + size_t(b)] = char((u >> (8 * b)) & 0xff);
  }
  return out;
}

std::string baseName(const std::string& path) { return path.substr(path.find_last_of('/') + 1); }  // npos + 1 = 0

// What every sidecar says about the basis: enough to evaluate it without reading pprt's sources.
nlohmann::json basisJson(int order) {
  return {{"type", "real spherical harmonics"},
          {"order", order},
          {"bands", "l = 0.." + std::to_string(order - 1)},
          {"index", "i = l*l + l + m, m = -l..l (Sloan 2002)"},
          {"normalisation", "orthonormal over the sphere, as Ramamoorthi & Hanrahan 2001; no Condon-Shortley phase "
                            "(Y_l^m = sqrt(2) K_l^m P_l^m(z) cos(m phi) for m > 0, sin(|m| phi) for m < 0)"},
          {"frame", "pprt world frame as it is: (x, y, z) = (+X, +Y, +Z), +Y up, polar axis +Z, azimuth phi from +X "
                    "towards +Y; environment maps as OpenEXR's (lat-long centre +Z, longitude +90 deg = +X)"},
          {"first_nine", {"Y0 = 0.282095", "Y1 = 0.488603 y", "Y2 = 0.488603 z", "Y3 = 0.488603 x", "Y4 = 1.092548 x y",
                          "Y5 = 1.092548 y z", "Y6 = 0.315392 (3 z^2 - 1)", "Y7 = 1.092548 x z",
                          "Y8 = 0.546274 (x^2 - y^2)"}},
          {"prefilter_frame", "R&H prefilter.c's frame is (x, y, z) = (X, Y, -Z): there the coefficients with l + m "
                              "odd (i = 2, 5, 7 in bands 1 and 2) change sign"}};
}

nlohmann::json dataJson(const std::string& binPath, size_t floats, const std::vector<size_t>& shape, const char* layout) {
  nlohmann::json s = nlohmann::json::array();
  for (size_t d : shape) s.push_back(d);
  return {{"file", baseName(binPath)}, {"offset", 0}, {"bytes", floats * 4}, {"dtype", "float32"},
          {"byte_order", "little"}, {"shape", s}, {"layout", layout}};
}

struct Output {
  std::string path, bytes;
};

// Writes every file atomically; if one fails, removes those this call wrote, so a failed export
// never leaves a data file without its sidecar (or a sidecar describing other data).
void writeAll(const std::vector<Output>& files) {
  for (size_t k = 0; k < files.size(); ++k) {
    const Output& f = files[k];
    const PPRTError e = pprtWriteFileAtomically(f.path.c_str(), f.bytes.data(), f.bytes.size());
    if (e == PPRT_ERROR_NONE) continue;
    const char* m = nullptr;
    pprtGetDeviceError(nullptr, &m);
    const std::string message = m ? m : "";
    for (size_t w = 0; w < k; ++w) std::remove(files[w].path.c_str());
    throw pprt::Exception(e, std::string(pprtGetErrorString(e)) + ": " + message);
  }
}

int runExport(ExportArgs& a) {
  pprt::DeviceRef dev = openDevice();
  pprt::TransportRef t = pprt::loadTransport(dev, a.input);
  const int64_t vertices = pprt::transportInt(t, "vertices", dev.get());
  const size_t n2 = size_t(a.order) * size_t(a.order);
  const std::vector<float> coeffs = t.projectSH(a.order);

  std::vector<Output> files;
  const std::string bin = a.prefix + ".bin", sidecar = a.prefix + ".json";
  nlohmann::json j = {
      {"format", "pprt-sh-transfer"},
      {"version", kExportFormatVersion},
      {"source", a.input},
      {"vertices", vertices},
      {"order", a.order},
      {"coefficients", n2},
      {"channels", 3},
      {"basis", basisJson(a.order)},
      {"data", dataJson(bin, coeffs.size(), {size_t(vertices), n2, 3}, "[vertex][coefficient][rgb]")},
      {"relight", "radiance[v][c] = sum_i data[v][i][c] * light[i][c], light = the environment's SH coefficients "
                  "in this basis (pprt export --env, pprtProjectEnvironmentSH)"},
      {"transport", {{"level", pprt::transportInt(t, "level", dev.get())},
                     {"cells", pprt::transportInt(t, "cells", dev.get())},
                     {"channels", pprt::transportInt(t, "channels", dev.get())},
                     {"bounces", pprt::transportInt(t, "bounces", dev.get())}}}};
  files.push_back({bin, littleEndian(coeffs)});
  files.push_back({sidecar, j.dump(1) + "\n"});

  if (!a.env.spec.empty()) {
    pprt::EnvironmentRef e = a.env.open(dev);
    const std::vector<float> l = e.projectSH(a.order);
    const std::string ebin = a.prefix + ".env.bin", ejson = a.prefix + ".env.json";
    nlohmann::json rgb = nlohmann::json::array();
    for (size_t i = 0; i < n2; ++i) rgb.push_back({l[3 * i], l[3 * i + 1], l[3 * i + 2]});
    nlohmann::json ej = {{"format", "pprt-sh-environment"},
                         {"version", kExportFormatVersion},
                         {"source", a.env.spec},
                         {"rotate_degrees", a.env.rotate},
                         {"scale", a.env.scale},
                         {"order", a.order},
                         {"coefficients", n2},
                         {"basis", basisJson(a.order)},
                         {"data", dataJson(ebin, l.size(), {n2, 3}, "[coefficient][rgb]")},
                         {"values", rgb}};
    files.push_back({ebin, littleEndian(l)});
    files.push_back({ejson, ej.dump(1) + "\n"});
  }
  writeAll(files);
  if (!a.quiet)
    for (const Output& f : files) std::printf("wrote %s (%zu bytes)\n", f.path.c_str(), f.bytes.size());
  return 0;
}

}  // namespace

void addExportCommand(CLI::App& app, std::function<int()>& run) {
  static ExportArgs a;
  CLI::App* cmd = app.add_subcommand("export", "SH transfer coefficients for real-time engines (PREFIX.bin + PREFIX.json)");
  cmd->add_option("transport", a.input, "transport (.pprt)")->required();
  cmd->add_option("--sh", a.order, "SH order N: N^2 coefficients, bands 0..N-1")->required()->check(CLI::Range(2, 10));
  cmd->add_option("-o,--output", a.prefix, "output prefix: writes PREFIX.bin and PREFIX.json")->required();
  a.env.add(cmd, false);
  cmd->add_flag("-q,--quiet", a.quiet, "print nothing");
  cmd->callback([&run] { run = [] { return runExport(a); }; });
}

}  // namespace cli
