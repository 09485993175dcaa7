// Launch shapes shared by the DS, IR and relight kernels' host code.
#pragma once
#include <cstddef>

namespace pprt {

inline size_t roundUp(size_t n, size_t m) { return (n + m - 1) / m * m; }

// Fixed work-group sizes: PoCL compiles a work-group function per size on first use.
constexpr size_t kDsGroup = 64;
constexpr size_t kRowGroup = 64;

}  // namespace pprt
