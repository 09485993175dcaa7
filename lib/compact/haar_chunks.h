// Compression of a transport that arrives 64 cells at a time, as the bake's IR makes it (docs/design.md,
// "Compact transport"): each chunk is one level-(r-3) node of one cube face, every row. The chunks
// are given twice, in any order: observe() each (the magnitude histogram that sets the threshold),
// then collect() each (the kept values); finish() adds the coarse levels and assembles the rows.
// Memory: the kept values (twice, while assembling), the masks and one float per row and chunk;
// the dense transport never exists whole. The result equals compressHaar of the whole transport,
// bit for bit.
#pragma once
#include <cstdint>
#include <vector>

#include "compact/haar_transport.h"

namespace pprt {

class HaarChunkCompressor {
public:
  static constexpr uint32_t kChunkCells = 64;
  // level >= 3 (a level-(r-3) node has 64 cells). Throws INVALID_ARGUMENT naming a bad budget.
  HaarChunkCompressor(uint32_t vertices, uint32_t level, uint32_t channels, const HaarBudget& budget);
  uint32_t chunks() const { return cells_ / kChunkCells; }
  // rows: rows() x 64 floats, row r's cells start..start+63 at r * 64 ([channel][vertex] rows).
  void observe(uint32_t start, const float* rows);
  void collect(uint32_t start, const float* rows);
  HaarTransport finish();

private:
  void transformChunk(uint32_t start, const float* rows);  // into details_ and chunkScale_
  void coarse(size_t row, float* coefficients) const;      // the levels < r-3 of a row
  void setThreshold();

  uint32_t vertices_, level_, channels_, cells_, faceCells_;
  size_t rows_;
  HaarBudget budget_;
  std::vector<float> details_;     // rows x 63: one chunk's details in global index order
  std::vector<float> chunkScale_;  // rows x chunks: each chunk's scaling coefficient
  std::vector<float> rowMax_;
  std::vector<uint64_t> count_;
  std::vector<double> energy_;
  uint32_t observed_ = 0, collected_ = 0;
  bool thresholdSet_ = false;
  HaarThreshold threshold_{};
  std::vector<uint32_t> masks_, boundaryMasks_;
  std::vector<std::vector<int16_t>> chunkValues_;  // per chunk, row after row, index order
};

}  // namespace pprt
