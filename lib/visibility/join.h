// The join: a level's rows arrive in blocks of contiguous vertices (one per 64 vertices from the
// tracer's threads, one per vertex range from a cluster's workers) and are concatenated into one
// Visibility, in vertex order, so the result depends on neither the thread count nor the schedule.
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "visibility/result.h"

namespace pprt {

// The rows of a contiguous range of vertices, as one ray thread (a block of 64 vertices) or one
// cluster task (a vertex range) produces them; joinBlocks concatenates them in order.
struct VisibilityBlock {
  std::vector<uint32_t> entryCount;     // per vertex of the range
  std::vector<OccludedEntry> entries;
  std::vector<uint32_t> straddleCount;  // per vertex of the range
  std::vector<uint32_t> straddleCells;
  std::vector<uint32_t> mask;           // per vertex of the range, wordsPerRow words (may be left empty)
  SparseRows A;                         // rows of the range, rowPtr from 0
  int64_t raysTraced = 0, raysReused = 0, cellsBelowHorizon = 0, occludedRays = 0, backFaceHits = 0;
  int64_t hitPacketRays = 0, nearFieldRays = 0;
};

// Fills vis's rows (vis.level, cells and wordsPerRow set) from `count` blocks that tile the
// vertices [0, V) in order; block(i) gives the i-th. With an order, the blocks tile positions
// 0..V-1 and position p is vertex order[p] (rows still come out in vertex order; blocks carry no
// masks then). Each block is emptied once copied and the
// freed memory handed back to the system as the join goes, so the blocks and the whole never
// coexist in full. Masks are copied only if the blocks carry them (a caller that fills
// vis.occludedMask itself leaves them empty). Throws OUT_OF_MEMORY past 2^32 non-zeros.
// releaseMemory false: the freed memory stays with the allocator (VisibilityOptions::releaseMemory).
void joinBlocks(Visibility& vis, size_t vertices, size_t count, const std::function<VisibilityBlock&(size_t)>& block,
                bool releaseMemory = true, const uint32_t* order = nullptr);

} // namespace pprt
