#include "progressive/scheduler.h"

namespace pprt {

std::shared_ptr<Visibility> runLevels(LevelBackend& backend, const LevelPlan& plan) {
  std::shared_ptr<Visibility> vis = plan.resumed;
  std::future<std::shared_ptr<Visibility>> ahead;
  std::future<void> shading;
  try {
    for (int level = plan.first; level <= plan.last; ++level) {
      std::shared_ptr<Visibility> parent = std::move(vis);
      vis = ahead.valid() ? ahead.get() : backend.trace(level, parent.get());
      parent.reset();
      // The previous level is published before this one is shaded.
      if (shading.valid()) backend.wait(shading);
      if (plan.traceAhead && level < plan.last) {
        std::shared_ptr<const Visibility> current = vis;
        ahead = std::async(std::launch::async, [&backend, level, current] {
          return backend.trace(level + 1, current.get());
        });
      }
      shading = backend.shade(level, vis);
      if (level < plan.last) backend.checkpoint(level, vis);
    }
    if (shading.valid()) backend.wait(shading);
  } catch (...) {
    // The helper thread's trace reads this level's visibility: it ends before that goes.
    if (ahead.valid()) ahead.wait();
    throw;
  }
  return vis;
}

}  // namespace pprt
