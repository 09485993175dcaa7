// pprt compress T.pprt --keep K | --error E -o Tc.pprt
#include "cli.h"

namespace cli {

void addCompressCommand(CLI::App& app, std::function<int()>& run) {
  static std::string input, output;
  static CompressOptions compress;
  static bool quiet = false;
  CLI::App* cmd = app.add_subcommand(
      "compress", "keep the transport as Haar wavelet coefficients (docs/design.md, \"Compact transport\")");
  cmd->add_option("transport", input, "transport (.pprt, dense or compact)")->required();
  compress.add(cmd, true);
  cmd->add_option("-o,--output", output, "compact transport (.pprt)")->required();
  cmd->add_flag("-q,--quiet", quiet, "print nothing");
  cmd->callback([&run] {
    run = [] {
      pprt::DeviceRef dev = openDevice();
      pprt::TransportRef dense = pprt::loadTransport(dev, input);
      pprt::TransportRef t = compress.apply(dense, false);
      t.save(output);
      if (!quiet) {
        const double denseBytes = 4.0 * double(dense.getInt("channels") * dense.getInt("vertices") * dense.getInt("cells"));
        std::printf("%s: %.2f coefficients kept per vertex and channel of %lld, %.1f MiB (%.2f%% of the dense %.1f MiB)\n",
                    output.c_str(),
                    double(t.getInt("coefficients")) / double(t.getInt("channels") * t.getInt("vertices")),
                    (long long)t.getInt("cells"), double(t.getInt("bytes")) / 1048576.0,
                    100.0 * double(t.getInt("bytes")) / denseBytes, denseBytes / 1048576.0);
      }
      return 0;
    };
  });
}

void CompressOptions::add(CLI::App* cmd, bool required) {
  auto* k = cmd->add_option(required ? "--keep" : "--compress-keep", keep,
                            "Haar coefficients kept per vertex and channel, on average (at most the level's cells)");
  auto* e = cmd->add_option(required ? "--error" : "--compress-error", error,
                            "largest relative L2 error of the transport's coefficients, in (0, 1)");
  k->excludes(e);
  k->check(CLI::PositiveNumber);
  e->check(CLI::Range(0.0, 1.0));
}

bool CompressOptions::enabled() const { return keep > 0 || error > 0; }

pprt::TransportRef CompressOptions::apply(const pprt::TransportRef& t, bool clampToCells) const {
  if (keep > 0) return t.compress("keep", clampToCells ? std::min<double>(keep, double(t.getInt("cells"))) : keep);
  if (error > 0) return t.compress("error", error);
  throw std::runtime_error("give --keep K or --error E");
}

}  // namespace cli
