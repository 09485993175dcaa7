#include "cluster/partition.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

namespace pprt::cluster {

std::vector<Range> planTasks(uint64_t n, int workers, const PartitionRule& rule) {
  std::vector<Range> out;
  const double w = std::max(1, workers) * std::max(1.0, rule.factor);
  const uint64_t align = std::max<uint64_t>(1, rule.align);
  uint64_t at = 0;
  while (at < n) {
    uint64_t left = n - at;
    uint64_t size = uint64_t(std::ceil(double(left) / w));
    size = std::max(size, std::max<uint64_t>(1, rule.minSize));
    size = (size + align - 1) / align * align;
    if (rule.maxSize > 0) size = std::min(size, std::max(align, rule.maxSize / align * align));
    size = std::min(size, left);
    out.push_back({at, at + size});
    at += size;
  }
  return out;
}

std::vector<size_t> taskOrder(size_t count, uint64_t seed) {
  std::vector<size_t> order(count);
  std::iota(order.begin(), order.end(), size_t(0));
  if (seed != 0) {
    std::mt19937_64 rng(seed);
    std::shuffle(order.begin(), order.end(), rng);
  }
  return order;
}

}  // namespace pprt::cluster
