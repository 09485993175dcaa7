// What tracing one level produces (docs/design.md, "Visibility"): the sparse intersection matrix I
// (occluded entries only), the occlusion bit mask the DS kernel reads, the merged IR operator A and
// the cells straddling each vertex's horizon.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace pprt {

// One occluded (vertex, cell) of I. prim = the hit triangle, or kBackFace when the hit surface faces
// away (it occludes and reflects nothing: surfaces are one-sided, judged by VisibilityOptions::backFaces).
struct OccludedEntry {
  uint32_t cell;
  uint32_t prim;
  float u, v;  // Embree barycentrics: hit = (1-u-v) p0 + u p1 + v p2
};
constexpr uint32_t kBackFace = 0xffffffffu;

// CSR sparse matrix over the rows that have entries (a vertex with no front-facing occluded ray has
// no row): A(rowVertex[r], cols[e]) = vals[e] for e in rowPtr[r]..rowPtr[r+1].
struct SparseRows {
  std::vector<uint32_t> rowVertex;
  std::vector<uint32_t> rowPtr{0};
  std::vector<uint32_t> cols;
  std::vector<float> vals;
  int64_t nnzBeforeMerge = 0;
  size_t rows() const { return rowVertex.size(); }
  size_t nnz() const { return cols.size(); }
};

struct Visibility {
  int level = 0;
  int64_t cells = 0;
  std::vector<uint64_t> rowStart;        // vertices + 1, into entries (I is CSR over all vertices)
  std::vector<OccludedEntry> entries;    // sorted by cell within a vertex; empty if not kept
  uint32_t wordsPerRow = 0;
  std::vector<uint32_t> occludedMask;    // bit (v, j) set when the ray of (v, j) is blocked
  SparseRows A;                          // merged IR operator, weights F(N, j)/pi * barycentric
  // Cells straddling each vertex's horizon (CSR over vertices): the DS kernel's dot-product
  // F = N . W_j is exact everywhere else; these get the clipped polygon.
  std::vector<uint32_t> straddleStart;   // vertices + 1
  std::vector<uint32_t> straddleCells;
  int64_t raysTraced = 0, raysReused = 0, cellsBelowHorizon = 0, occludedRays = 0, backFaceHits = 0;
  int64_t rowsWithOcclusion = 0;
  int64_t hitPacketRays = 0;  // rays traced by a closest-hit packet query (closestHitParentMin/PacketMin)
  int64_t nearFieldRays = 0;  // rays started past their vertex's free near field (nearField)
  double traceMs = 0, mergeMs = 0;
  size_t bytes() const;
};

} // namespace pprt
