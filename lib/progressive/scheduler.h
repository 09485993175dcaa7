// The level loop of a bake (docs/design.md, "Progressive bakes"): levels first..last, each traced
// (reusing the parent level's rays), shaded, published and checkpointed, in level order, with the
// next level's trace overlapping this level's shading where the backend allows it. Its two
// backends: the single-node bake (transport/bake.cpp) shades on the local device, the cluster
// master (cluster/master.cpp) in distributed passes (V1) or on its own device (V2).
#pragma once
#include <future>
#include <memory>

namespace pprt {

struct Visibility;

class LevelBackend {
public:
  virtual ~LevelBackend() = default;
  // The level's visibility; parent: the previous level's (its rays are reused), or null.
  virtual std::shared_ptr<Visibility> trace(int level, const Visibility* parent) = 0;
  // DS and IR of the level, then its publication. May return while the level is still being shaded
  // (a future not ready yet): the scheduler traces the next level meanwhile and waits for it
  // before the next level is shaded, so levels are published in order.
  virtual std::future<void> shade(int level, const std::shared_ptr<Visibility>& vis) = 0;
  // Waits for shade()'s future, and rethrows what it threw (a backend that must keep serving its
  // peers while it waits overrides this).
  virtual void wait(std::future<void>& shading) { shading.get(); }
  // Level `level` (not the last) is shaded: keep what a resumed bake needs to continue after it
  // (progressive/checkpoint.h), off the critical path. Called once shade() returned; a backend
  // whose publication completes later (the cluster master's writer thread) writes it once it has.
  virtual void checkpoint(int level, const std::shared_ptr<const Visibility>& vis) {
    (void)level;
    (void)vis;
  }
};

struct LevelPlan {
  int first = 0, last = 0;
  // The level before `first`, when resumed from its checkpoint: its rays are reused.
  std::shared_ptr<Visibility> resumed;
  // Trace level r+1 on a helper thread while this thread shades level r (the backend's trace must
  // then be callable from another thread).
  bool traceAhead = false;
};

// Runs the levels of the plan. Returns the last level's visibility (its entries may be released).
std::shared_ptr<Visibility> runLevels(LevelBackend& backend, const LevelPlan& plan);

}  // namespace pprt
