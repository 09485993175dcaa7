// Shared pieces of the pprt command-line tool. The CLI uses the C API only: pprt.h/pprt.hpp and the
// tools' header (lib/tools/pprt_tools.h: pictures, captions, the reference tracer, measurement switches).
#pragma once
#include <CLI/CLI.hpp>

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include "pprt/pprt.hpp"
#include "tools/pprt_tools.h"

namespace cli {

// Every subcommand registers itself here; main() runs the chosen one. The callback returns the exit code.
void addBakeCommand(CLI::App& app, std::function<int()>& run);
void addRelightCommand(CLI::App& app, std::function<int()>& run);
void addDemoCommand(CLI::App& app, std::function<int()>& run);
void addBenchCommand(CLI::App& app, std::function<int()>& run);
void addReferenceCommand(CLI::App& app, std::function<int()>& run);
void addRenderCommand(CLI::App& app, std::function<int()>& run);
void addEnvCommand(CLI::App& app, std::function<int()>& run);
void addViewCommand(CLI::App& app, std::function<int()>& run);
void addCompressCommand(CLI::App& app, std::function<int()>& run);
void addExportCommand(CLI::App& app, std::function<int()>& run);

// Set by SIGINT/SIGTERM; progress callbacks return 0 (cancel) once it is set.
extern std::atomic<bool> interrupted;
void installSignalHandlers();

struct Progress {
  bool quiet = false;
  bool tty = false;
  double lastPrint = -1, lastFraction = 0;
  std::string stage;
  int level = -1;
  std::chrono::steady_clock::time_point stageStart;
  PPRTBake bake = nullptr;  // for the live ray and bounce counts (pprtGetBakeProgress)
  static int callback(void* user, int level, const char* stage, double done, double total);
  void finish();
};

// Options shared by commands that read environments.
struct EnvOptions {
  std::string spec;
  std::string layout = "auto";
  double rotate = 0, scale = 1;
  void add(CLI::App* cmd, bool required);
  pprt::EnvironmentRef open(const pprt::DeviceRef& dev) const;
};

// A Haar budget (pprt compress's --keep/--error, pprt bake's --compress-keep/--compress-error).
struct CompressOptions {
  double keep = 0, error = 0;
  void add(CLI::App* cmd, bool required);
  bool enabled() const;
  // A compact copy of t; clampToCells: a keep past t's cells keeps them all (the coarse levels of a
  // progressive bake), else it is an error.
  pprt::TransportRef apply(const pprt::TransportRef& t, bool clampToCells) const;
};

// A committed device: deviceSelector empty for the default ($PPRT_DEVICE, else PoCL's CPU device).
pprt::DeviceRef openDevice(const std::string& deviceSelector = "");

// Parses "R,G,B" (or one value for grey).
std::vector<float> parseTriple(const std::string& text, const char* what);
// The calling thread's pending viewer error message (pprtGetViewError), taken.
std::string viewErrorMessage();
// Prints the human-readable report of a bake's JSON report.
void printBakeReport(const std::string& json);
// "T.pprt" + level 3 -> "T.L3.pprt"
std::string levelPath(const std::string& path, int level);
// Relights a transport under an environment and writes the radiance PLY.
void relightToPly(const pprt::DeviceRef& dev, const pprt::TransportRef& t, const pprt::EnvironmentRef& env,
                  const std::string& path, bool quiet);

}  // namespace cli
