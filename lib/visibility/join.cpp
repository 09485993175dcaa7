// joinBlocks (join.h): a level's blocks of rows concatenated, or scattered back to vertex order,
// by two threads; and the size of the result.
#include "visibility/join.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>

#include "core/common.h"
#include "core/sysinfo.h"

namespace pprt {

size_t Visibility::bytes() const {
  return rowStart.size() * sizeof(uint64_t) + entries.size() * sizeof(OccludedEntry) +
         occludedMask.size() * sizeof(uint32_t) + straddleCells.size() * 4 + straddleStart.size() * 4 +
         A.rowVertex.size() * 4 + A.rowPtr.size() * 4 +
         A.cols.size() * 4 + A.vals.size() * 4;
}

void joinBlocks(Visibility& vis, size_t nv, size_t count, const std::function<VisibilityBlock&(size_t)>& block,
                bool releaseMemory, const uint32_t* order) {
  size_t totalEntries = 0, totalRows = 0, totalNnz = 0, totalStraddle = 0, totalMask = 0;
  bool masks = count > 0;
  for (size_t i = 0; i < count; ++i) {
    const VisibilityBlock& b = block(i);
    totalEntries += b.entries.size();
    totalRows += b.A.rows();
    totalNnz += b.A.nnz();
    totalStraddle += b.straddleCells.size();
    totalMask += b.mask.size();
    masks = masks && b.mask.size() == b.entryCount.size() * vis.wordsPerRow;
  }
  if (totalNnz >= 0xffffffffull) fail(PPRT_ERROR_OUT_OF_MEMORY, "IR operator exceeds 2^32 non-zeros; use a lower level");
  if (order && masks) fail(PPRT_ERROR_INVALID_OPERATION, "visibility blocks in an order carry no masks");
  // The vertex at position p of the blocks' concatenation.
  auto vertexAt = [order](size_t p) { return order ? size_t(order[p]) : p; };
  vis.rowStart.assign(nv + 1, 0);
  vis.straddleStart.assign(nv + 1, 0);
  size_t positions = 0;
  std::vector<size_t> blockStart(count);  // each block's first position
  for (size_t k = 0; k < count; ++k) {
    VisibilityBlock& b = block(k);
    blockStart[k] = positions;
    if (positions + b.entryCount.size() > nv) fail(PPRT_ERROR_INVALID_OPERATION, "visibility blocks cover more than the vertices");
    for (size_t i = 0; i < b.entryCount.size(); ++i, ++positions) {
      const size_t v = vertexAt(positions);
      vis.rowStart[v + 1] = b.entryCount[i];
      vis.straddleStart[v + 1] = b.straddleCount[i];
    }
    vis.A.nnzBeforeMerge += b.A.nnzBeforeMerge;
    vis.raysTraced += b.raysTraced;
    vis.raysReused += b.raysReused;
    vis.cellsBelowHorizon += b.cellsBelowHorizon;
    vis.occludedRays += b.occludedRays;
    vis.backFaceHits += b.backFaceHits;
    vis.hitPacketRays += b.hitPacketRays;
    vis.nearFieldRays += b.nearFieldRays;
  }
  for (size_t v = 0; v < nv; ++v) {
    vis.rowStart[v + 1] += vis.rowStart[v];
    vis.straddleStart[v + 1] += vis.straddleStart[v];
  }
  // In an order, A's rows go back to vertex order: each vertex's row and where it starts.
  std::vector<uint32_t> rowOfVertex;
  if (order) {
    std::vector<uint32_t> rowLength(nv, UINT32_MAX);
    for (size_t k = 0; k < count; ++k) {
      const SparseRows& a = block(k).A;
      for (size_t r = 0; r < a.rows(); ++r) rowLength[a.rowVertex[r]] = a.rowPtr[r + 1] - a.rowPtr[r];
    }
    rowOfVertex.assign(nv, UINT32_MAX);
    vis.A.rowVertex.reserve(totalRows);
    vis.A.rowPtr.assign(1, 0);
    vis.A.rowPtr.reserve(totalRows + 1);
    for (size_t v = 0; v < nv; ++v) {
      if (rowLength[v] == UINT32_MAX) continue;
      rowOfVertex[v] = uint32_t(vis.A.rowVertex.size());
      vis.A.rowVertex.push_back(uint32_t(v));
      vis.A.rowPtr.push_back(vis.A.rowPtr.back() + rowLength[v]);
    }
  }
  // The copies, four arrays taken by two threads, largest first (one thread alone left the other
  // idle; two fixed halves left one waiting): I's entries (and the masks), A's columns (with its
  // row starts), A's values, the straddle lists. Each hands back
  // what it copied as it goes (malloc keeps small freed blocks for reuse; every 16 MiB is returned).
  // In an order, each vertex's piece is copied to where its row starts.
  auto released = [releaseMemory](size_t& freed, size_t bytes) {
    freed += bytes;
    if (releaseMemory && freed > (size_t(16) << 20)) {
      releaseFreedMemory();
      freed = 0;
    }
  };
  // Copies block k's per-vertex pieces of src (sizes[i] for its i-th vertex) to dst at start[vertex].
  auto scatter = [&](size_t k, const auto* src, auto* dst, const std::vector<uint32_t>& sizes,
                     const auto& start) {
    size_t offset = 0;
    for (size_t i = 0; i < sizes.size(); ++i) {
      const size_t v = vertexAt(blockStart[k] + i);
      std::copy(src + offset, src + offset + sizes[i], dst + start[v]);
      offset += sizes[i];
    }
  };
  auto copyEntries = [&] {
    size_t freed = 0;
    if (order) {
      vis.entries.resize(totalEntries);
    } else {
      vis.entries.reserve(totalEntries);
      if (masks) vis.occludedMask.reserve(totalMask);
    }
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order) {
        // A level whose I nothing reuses counts its entries without storing them (keepEntries).
        if (!b.entries.empty()) scatter(k, b.entries.data(), vis.entries.data(), b.entryCount, vis.rowStart);
      } else {
        vis.entries.insert(vis.entries.end(), b.entries.begin(), b.entries.end());
        if (masks) vis.occludedMask.insert(vis.occludedMask.end(), b.mask.begin(), b.mask.end());
      }
      const size_t bytes = b.entries.size() * sizeof(OccludedEntry) + b.mask.size() * 4;
      std::vector<OccludedEntry>().swap(b.entries);
      std::vector<uint32_t>().swap(b.mask);
      released(freed, bytes);
    }
  };
  auto copyStraddles = [&] {
    size_t freed = 0;
    if (order)
      vis.straddleCells.resize(totalStraddle);
    else
      vis.straddleCells.reserve(totalStraddle);
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order)
        scatter(k, b.straddleCells.data(), vis.straddleCells.data(), b.straddleCount, vis.straddleStart);
      else
        vis.straddleCells.insert(vis.straddleCells.end(), b.straddleCells.begin(), b.straddleCells.end());
      const size_t bytes = b.straddleCells.size() * 4;
      std::vector<uint32_t>().swap(b.straddleCells);
      released(freed, bytes);
    }
  };
  // A's rows of block k (columns or values) to their vertices' rows.
  auto scatterRows = [&](const SparseRows& a, const auto* src, auto* dst) {
    for (size_t r = 0; r < a.rows(); ++r)
      std::copy(src + a.rowPtr[r], src + a.rowPtr[r + 1], dst + vis.A.rowPtr[rowOfVertex[a.rowVertex[r]]]);
  };
  auto copyColumns = [&] {
    size_t freed = 0;
    if (order) {
      vis.A.cols.resize(totalNnz);
    } else {
      vis.A.rowVertex.reserve(totalRows);
      vis.A.rowPtr.reserve(totalRows + 1);
      vis.A.cols.reserve(totalNnz);
      if (vis.A.rowPtr.empty()) vis.A.rowPtr.push_back(0);
    }
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order) {
        scatterRows(b.A, b.A.cols.data(), vis.A.cols.data());
      } else {
        const uint32_t base = uint32_t(vis.A.cols.size());
        vis.A.rowVertex.insert(vis.A.rowVertex.end(), b.A.rowVertex.begin(), b.A.rowVertex.end());
        for (size_t r = 1; r < b.A.rowPtr.size(); ++r) vis.A.rowPtr.push_back(base + b.A.rowPtr[r]);
        vis.A.cols.insert(vis.A.cols.end(), b.A.cols.begin(), b.A.cols.end());
      }
      const size_t bytes = b.A.cols.size() * 4;
      std::vector<uint32_t>().swap(b.A.cols);
      released(freed, bytes);
    }
  };
  auto copyValues = [&] {
    size_t freed = 0;
    if (order)
      vis.A.vals.resize(totalNnz);
    else
      vis.A.vals.reserve(totalNnz);
    for (size_t k = 0; k < count; ++k) {
      VisibilityBlock& b = block(k);
      if (order)
        scatterRows(b.A, b.A.vals.data(), vis.A.vals.data());
      else
        vis.A.vals.insert(vis.A.vals.end(), b.A.vals.begin(), b.A.vals.end());
      const size_t bytes = b.A.vals.size() * 4;
      std::vector<float>().swap(b.A.vals);
      released(freed, bytes);
    }
  };
  const std::function<void()> tasks[] = {copyEntries, copyColumns, copyValues, copyStraddles};
  std::atomic<size_t> nextTask{0};
  std::mutex errorLock;
  std::exception_ptr error;
  auto worker = [&] {
    for (size_t t; (t = nextTask.fetch_add(1)) < 4;) {
      try {
        tasks[t]();
      } catch (...) {
        std::lock_guard<std::mutex> g(errorLock);
        if (!error) error = std::current_exception();
      }
    }
  };
  std::thread helper(worker);
  worker();
  helper.join();
  if (error) std::rethrow_exception(error);
  // Every block's rows (their vertices and starts) are read by both A copies: released at the end.
  for (size_t k = 0; k < count; ++k) block(k) = VisibilityBlock();
  if (releaseMemory) releaseFreedMemory();
  vis.rowsWithOcclusion = 0;
  for (size_t i = 0; i < nv; ++i)
    if (vis.rowStart[i + 1] > vis.rowStart[i]) ++vis.rowsWithOcclusion;
}

} // namespace pprt
