// Threads per rank from the CPUs the ranks of one node may use (their affinity masks), without MPI.
#pragma once
#include <cstddef>
#include <vector>

namespace pprt::cluster {

// Every CPU in rank `self`'s mask counts 1/k, where k is the number of the node's ranks whose masks
// hold it: unbound ranks share the node's cores (cores / ranks), ranks bound to cores of their own
// (mpiexec -bind-to core:N, taskset) get all of theirs, overlapping masks something in between.
// At least 1. (An affinity count is already per rank: dividing it by the ranks on the node, as
// before, undercounts every bound rank.)
int threadBudget(const std::vector<std::vector<int>>& cpusOfRank, size_t self);
// The CPUs any rank of the node may use (the union of the masks).
int nodeCpus(const std::vector<std::vector<int>>& cpusOfRank);

}  // namespace pprt::cluster
