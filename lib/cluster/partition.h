// Task partitioning for the cluster (docs/cluster.md): the master hands out ranges on demand, large first
// and shrinking over a pass (Freisleben et al. 1997, adaptive partitioning), so the last worker to
// finish does not straggle behind a big task.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace pprt::cluster {

struct Range {
  uint64_t begin = 0, end = 0;
  uint64_t size() const { return end - begin; }
};

// The rule: with R items left and W workers, the next task takes ceil(R / (factor * W)) items, at
// least minSize, rounded up to a multiple of align (64 vertices = one block of computeVisibility),
// never more than R. With factor 2 the first round of W tasks covers ~40% of a pass and sizes shrink
// geometrically by (1 - 1/(2W)) per task, down to minSize for the tail.
struct PartitionRule {
  double factor = 2.0;
  uint64_t minSize = 64;
  uint64_t align = 64;
  // Largest task (0: none; rounded down to align, at least align): bounds a result's size, which
  // the master holds next to the pass's output while it copies it in.
  uint64_t maxSize = 0;
};

// The pass's ranges in hand-out order; they tile [0, n) in ascending order.
std::vector<Range> planTasks(uint64_t n, int workers, const PartitionRule& rule);

// Hand-out order: identity, or a seeded permutation (tests: the result must not depend on it).
std::vector<size_t> taskOrder(size_t count, uint64_t shuffleSeed);

}  // namespace pprt::cluster
