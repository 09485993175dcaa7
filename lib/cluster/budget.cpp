#include "cluster/budget.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>

namespace pprt::cluster {

int threadBudget(const std::vector<std::vector<int>>& cpusOfRank, size_t self) {
  if (self >= cpusOfRank.size()) throw std::out_of_range("threadBudget: no such rank");
  std::map<int, int> users;  // CPU -> ranks that may run on it
  for (const auto& cpus : cpusOfRank)
    for (int cpu : std::set<int>(cpus.begin(), cpus.end())) ++users[cpu];
  double share = 0;
  for (int cpu : std::set<int>(cpusOfRank[self].begin(), cpusOfRank[self].end())) share += 1.0 / users[cpu];
  return std::max(1, int(std::floor(share + 1e-9)));
}

int nodeCpus(const std::vector<std::vector<int>>& cpusOfRank) {
  std::set<int> all;
  for (const auto& cpus : cpusOfRank) all.insert(cpus.begin(), cpus.end());
  return std::max(1, int(all.size()));
}

}  // namespace pprt::cluster
