// pprt relight T.pprt --env ENV -o radiance.ply
#include "cli.h"

namespace cli {

void addRelightCommand(CLI::App& app, std::function<int()>& run) {
  static std::string input, output;
  static EnvOptions env;
  static bool quiet = false;
  CLI::App* cmd = app.add_subcommand("relight", "per-vertex radiance of a transport under an environment (PLY)");
  cmd->add_option("transport", input, "transport (.pprt)")->required();
  env.add(cmd, true);
  cmd->add_option("-o,--output", output, "radiance PLY")->required();
  cmd->add_flag("-q,--quiet", quiet, "print nothing");
  cmd->callback([&run] {
    run = [] {
      pprt::DeviceRef dev = openDevice();
      pprt::EnvironmentRef e = env.open(dev);
      pprt::TransportRef t = pprt::loadTransport(dev, input);
      relightToPly(dev, t, e, output, quiet);
      return 0;
    };
  });
}

}  // namespace cli
