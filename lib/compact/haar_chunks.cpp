#include "compact/haar_chunks.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "compact/haar.h"
#include "compact/row_ranges.h"
#include "core/common.h"

namespace pprt {

namespace {

// The 63 details of a 64-cell node, in global index order: level r-3 (3), r-2 (4 nodes x 3),
// r-1 (16 x 3); by haarStep, as haarForwardFace computes them (same operations, same bits).
// Returns the node's scaling coefficient.
float chunkForward(const float* v, float* details) {
  float s16[16], s4[4];
  for (int i = 0; i < 16; ++i) s16[i] = haarStep(v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3], details + 15 + 3 * i);
  for (int i = 0; i < 4; ++i)
    s4[i] = haarStep(s16[4 * i], s16[4 * i + 1], s16[4 * i + 2], s16[4 * i + 3], details + 3 + 3 * i);
  return haarStep(s4[0], s4[1], s4[2], s4[3], details);
}

// The global (row) index of detail k (0..62, chunkForward's order) of the chunk at node m0 of face f.
uint32_t detailIndex(uint32_t k, uint32_t face, uint32_t m0, int level) {
  const uint32_t n = 1u << (2 * level);
  int l;
  uint32_t node, t;
  if (k < 3) {
    l = level - 3, node = m0, t = k;
  } else if (k < 15) {
    l = level - 2, node = 4 * m0 + (k - 3) / 3, t = (k - 3) % 3;
  } else {
    l = level - 1, node = 16 * m0 + (k - 15) / 3, t = (k - 15) % 3;
  }
  return face * n + (1u << (2 * l)) + 3 * node + t;
}

}  // namespace

HaarChunkCompressor::HaarChunkCompressor(uint32_t vertices, uint32_t level, uint32_t channels, const HaarBudget& budget)
    : vertices_(vertices), level_(level), channels_(channels), cells_(6u << (2 * level)), faceCells_(1u << (2 * level)),
      rows_(size_t(channels) * vertices), budget_(budget) {
  if (level < 3) fail(PPRT_ERROR_INVALID_ARGUMENT, "chunk compression needs level 3 or more");
  checkHaarBudget(budget, level);
  details_.assign(rows_ * 63, 0.0f);
  chunkScale_.assign(rows_ * chunks(), 0.0f);
  rowMax_.assign(rows_, 0.0f);
  count_.assign(kHaarBins, 0);
  energy_.assign(kHaarBins, 0.0);
}

void HaarChunkCompressor::transformChunk(uint32_t start, const float* rows) {
  if (start % kChunkCells != 0 || start >= cells_) fail(PPRT_ERROR_INVALID_ARGUMENT, "bad chunk start " + std::to_string(start));
  const uint32_t chunk = start / kChunkCells;
  forRowRanges(rows_, 1024, [&](size_t begin, size_t end, size_t) {
    for (size_t r = begin; r < end; ++r) {
      const float s = chunkForward(rows + r * kChunkCells, details_.data() + r * 63);
      chunkScale_[r * chunks() + chunk] = s;
    }
  });
}

void HaarChunkCompressor::observe(uint32_t start, const float* rows) {
  if (thresholdSet_) fail(PPRT_ERROR_INVALID_OPERATION, "observe after collect");
  transformChunk(start, rows);
  const size_t threads = std::max<size_t>(1, std::thread::hardware_concurrency());
  std::vector<std::vector<uint64_t>> counts(threads, std::vector<uint64_t>(kHaarBins, 0));
  std::vector<std::vector<double>> energies(threads, std::vector<double>(kHaarBins, 0.0));
  forRowRanges(rows_, 1024, [&](size_t begin, size_t end, size_t k) {
    for (size_t r = begin; r < end; ++r) {
      float largest = rowMax_[r];
      for (int i = 0; i < 63; ++i) {
        const float c = details_[r * 63 + i];
        if (!std::isfinite(c)) fail(PPRT_ERROR_INVALID_ARGUMENT, "transport row " + std::to_string(r) + " is not finite");
        const uint32_t b = haarMagnitudeBin(c);
        counts[k][b] += 1;
        energies[k][b] += double(c) * c;
        largest = std::max(largest, std::fabs(c));
      }
      rowMax_[r] = largest;
    }
  });
  for (size_t k = 0; k < threads; ++k)
    for (uint32_t b = 0; b < kHaarBins; ++b) {
      count_[b] += counts[k][b];
      energy_[b] += energies[k][b];
    }
  ++observed_;
}

void HaarChunkCompressor::coarse(size_t row, float* out) const {
  // Levels < r-3 of each face are the transform of its chunks' scaling coefficients (a level-(r-3)
  // face), whose layout is the prefix of the level-r face's.
  const uint32_t perFace = chunks() / 6, coarseLevel = level_ - 3;
  std::vector<float> scratch(perFace);
  for (uint32_t f = 0; f < 6; ++f)
    haarForwardFace(chunkScale_.data() + row * chunks() + f * perFace, int(coarseLevel), out + f * perFace, scratch.data());
}

void HaarChunkCompressor::setThreshold() {
  if (observed_ != chunks())
    fail(PPRT_ERROR_INVALID_OPERATION, "collect before every chunk was observed (" + std::to_string(observed_) + " of " +
                                           std::to_string(chunks()) + ")");
  std::vector<float> c(chunks());
  for (size_t r = 0; r < rows_; ++r) {
    coarse(r, c.data());
    for (float x : c) {
      const uint32_t b = haarMagnitudeBin(x);
      count_[b] += 1;
      energy_[b] += double(x) * x;
      rowMax_[r] = std::max(rowMax_[r], std::fabs(x));
    }
  }
  threshold_ = haarThreshold(count_, energy_, rows_, budget_);
  masks_.assign(rows_ * ((cells_ + 31) / 32), 0);
  boundaryMasks_.assign(masks_.size(), 0);
  chunkValues_.assign(chunks(), {});
  thresholdSet_ = true;
}

void HaarChunkCompressor::collect(uint32_t start, const float* rows) {
  if (!thresholdSet_) setThreshold();
  transformChunk(start, rows);
  const uint32_t chunk = start / kChunkCells, face = start / faceCells_, m0 = (start % faceCells_) / kChunkCells;
  const uint32_t words = (cells_ + 31) / 32, lowest = threshold_.lowest;
  std::vector<uint32_t> kept(rows_ + 1, 0);
  uint32_t index[63];
  for (uint32_t k = 0; k < 63; ++k) index[k] = detailIndex(k, face, m0, int(level_));
  forRowRanges(rows_, 1024, [&](size_t begin, size_t end, size_t) {
    for (size_t r = begin; r < end; ++r) {
      uint32_t n = 0;
      for (uint32_t k = 0; k < 63; ++k) {
        const uint32_t b = haarMagnitudeBin(details_[r * 63 + k]);
        if (b >= lowest) {
          masks_[r * words + index[k] / 32] |= 1u << (index[k] % 32);  // rows in parallel, chunks in turn
          if (b == lowest) boundaryMasks_[r * words + index[k] / 32] |= 1u << (index[k] % 32);
          ++n;
        }
      }
      kept[r + 1] = n;
    }
  });
  for (size_t r = 0; r < rows_; ++r) kept[r + 1] += kept[r];
  std::vector<int16_t>& values = chunkValues_[chunk];
  values.assign(kept[rows_], 0);
  forRowRanges(rows_, 1024, [&](size_t begin, size_t end, size_t) {
    for (size_t r = begin; r < end; ++r) {
      int16_t* out = values.data() + kept[r];
      for (uint32_t k = 0; k < 63; ++k) {
        const float c = details_[r * 63 + k];
        if (haarMagnitudeBin(c) >= lowest) *out++ = haarQuantise(c, rowMax_[r]);
      }
    }
  });
  ++collected_;
}

HaarTransport HaarChunkCompressor::finish() {
  if (!thresholdSet_ || collected_ != chunks())
    fail(PPRT_ERROR_INVALID_OPERATION, "finish before every chunk was collected (" + std::to_string(collected_) + " of " +
                                           std::to_string(chunks()) + ")");
  std::vector<float>().swap(details_);
  HaarTransport t;
  t.vertices = vertices_;
  t.level = level_;
  t.cells = cells_;
  t.channels = channels_;
  const uint32_t words = t.wordsPerRow(), perFace = chunks() / 6, coarseCells = perFace;
  const uint32_t lowest = threshold_.lowest;
  // Coarse coefficients join the masks; then the boundary bin's surplus goes, the first kept in
  // row order as compressHaar keeps them.
  std::vector<float> c(chunks());
  std::vector<uint32_t> rowKept(rows_, 0);
  uint64_t boundaryLeft = threshold_.boundary;
  t.scales.resize(rows_);
  for (size_t r = 0; r < rows_; ++r) {
    coarse(r, c.data());
    uint32_t* mask = masks_.data() + r * words;
    uint32_t* edge = boundaryMasks_.data() + r * words;
    for (uint32_t f = 0; f < 6; ++f)
      for (uint32_t i = 0; i < coarseCells; ++i) {
        const uint32_t b = haarMagnitudeBin(c[f * perFace + i]), j = f * faceCells_ + i;
        if (b >= lowest) mask[j / 32] |= 1u << (j % 32);
        if (b == lowest) edge[j / 32] |= 1u << (j % 32);
      }
    t.scales[r] = haarRowScale(rowMax_[r]);
  }
  // Final masks and values, row by row in index order; each chunk's values are read in order.
  t.masks.assign(rows_ * words, 0);
  std::vector<size_t> cursor(chunks(), 0);
  std::vector<int16_t> values;
  size_t bound = rows_ * size_t(chunks());  // the coarse coefficients, at most
  for (const auto& v : chunkValues_) bound += v.size();
  values.reserve(bound);  // no regrowth: the peak stays the chunks' values plus the result's
  t.offsets.assign(rows_ + 1, 0);
  for (size_t r = 0; r < rows_; ++r) {
    coarse(r, c.data());
    const uint32_t* mask = masks_.data() + r * words;
    const uint32_t* edge = boundaryMasks_.data() + r * words;
    uint32_t* out = t.masks.data() + r * words;
    for (uint32_t j = 0; j < cells_; ++j) {
      if (!((mask[j / 32] >> (j % 32)) & 1u)) continue;
      const uint32_t f = j / faceCells_, k = j % faceCells_;
      const int l = haarCoefficientLevel(k);
      int16_t q;
      if (uint32_t(l) < level_ - 3 || k == 0) {
        q = haarQuantise(c[f * perFace + k], rowMax_[r]);
      } else {
        const uint32_t node = (k - (1u << (2 * l))) / 3;
        const uint32_t chunk = f * perFace + (node >> (2 * (uint32_t(l) - (level_ - 3))));
        q = chunkValues_[chunk][cursor[chunk]++];
      }
      if ((edge[j / 32] >> (j % 32)) & 1u) {
        if (boundaryLeft == 0) continue;
        --boundaryLeft;
      }
      out[j / 32] |= 1u << (j % 32);
      values.push_back(q);
    }
    t.offsets[r + 1] = values.size();
  }
  t.values = std::move(values);
  std::vector<std::vector<int16_t>>().swap(chunkValues_);
  return t;
}

}  // namespace pprt
