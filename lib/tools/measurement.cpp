// The bake's measurement switches (pprtToolsSetBakeMeasurement): each turns off one of the skips that
// save work at no or bounded cost in accuracy, so the benchmarks and tests can measure what it saves.
// They are not product options, hence not pprtSetBakeInt's.
#include <string>

#include "api/entry.h"
#include "tools/pprt_tools.h"

using pprt::api::guard;
using pprt::api::requireNonNull;

extern "C" {

PPRTError pprtToolsSetBakeMeasurement(PPRTBake bake, const char* name, int enabled) {
  return guard(bake && bake->scene ? bake->scene->device : nullptr, [&] {
    requireNonNull(bake, "bake");
    requireNonNull(name, "name");
    const std::string n = name;
    if (enabled != 0 && enabled != 1)
      pprt::fail(PPRT_ERROR_INVALID_ARGUMENT, "measurement switch '" + n + "' takes 0 or 1");
    pprt::BakeOptions& o = bake->options;
    bool* sw = n == "skip_horizon"      ? &o.skipHorizon
               : n == "skip_grey"       ? &o.skipGrey
               : n == "skip_unoccluded" ? &o.skipUnoccluded
               : n == "adaptive"        ? &o.adaptive
               : n == "reuse_rays"      ? &o.reuseRays
                                        : nullptr;
    if (!sw)
      pprt::fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown measurement switch '" + n +
                                                  "' (known: skip_horizon, skip_grey, skip_unoccluded, adaptive, "
                                                  "reuse_rays)");
    *sw = enabled != 0;
    bake->committed = false;
  });
}

}  // extern "C"
