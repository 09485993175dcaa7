// pprt: bake, relight and inspect precomputed radiance transfer from the command line.
#include <cstdio>

#include "cli.h"

int main(int argc, char** argv) {
  CLI::App app{"pprt: parallel progressive precomputed radiance transfer (OpenCL + Embree)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string(PPRT_VERSION_STRING));
  std::function<int()> run;
  cli::addDemoCommand(app, run);
  cli::addBakeCommand(app, run);
  cli::addRelightCommand(app, run);
  cli::addCompressCommand(app, run);
  cli::addReferenceCommand(app, run);
  cli::addRenderCommand(app, run);
  cli::addEnvCommand(app, run);
  cli::addViewCommand(app, run);
  cli::addExportCommand(app, run);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  cli::installSignalHandlers();
  try {
    return run ? run() : 1;
  } catch (const pprt::Exception& e) {
    std::fprintf(stderr, "pprt: error: %s\n", e.what());
    return e.code() == PPRT_ERROR_CANCELLED ? 130 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt: error: %s\n", e.what());
    return 1;
  }
}
