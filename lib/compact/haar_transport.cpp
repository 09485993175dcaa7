#include "compact/haar_transport.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <string>
#include <thread>

#include "compact/haar.h"
#include "compact/row_ranges.h"
#include "core/common.h"

namespace pprt {

namespace {

// Magnitudes are binned by their float bits' top 16 (sign dropped): 2^7 bins per octave, monotone
// in |c|, so a threshold found on bins is a threshold on magnitudes.
constexpr uint32_t kBins = kHaarBins;
inline uint32_t binOf(float c) {
  uint32_t bits;
  std::memcpy(&bits, &c, 4);
  return (bits & 0x7fffffffu) >> 16;
}

}  // namespace

void checkHaarBudget(const HaarBudget& budget, uint32_t level) {
  const uint32_t cells = 6u << (2 * level);
  if (budget.kind == HaarBudget::Kind::Keep && !(budget.value >= 1 && budget.value <= cells))
    fail(PPRT_ERROR_INVALID_ARGUMENT, "keep must be in 1.." + std::to_string(cells) +
                                          " (coefficients per vertex and channel at level " + std::to_string(level) +
                                          "), got " + std::to_string(budget.value));
  if (budget.kind == HaarBudget::Kind::Error && !(budget.value > 0 && budget.value < 1))
    fail(PPRT_ERROR_INVALID_ARGUMENT, "error must be in (0, 1) (relative L2 error of the transport), got " +
                                          std::to_string(budget.value));
}

HaarThreshold haarThreshold(const std::vector<uint64_t>& count, const std::vector<double>& binEnergy, uint64_t rows,
                            const HaarBudget& budget) {
  // Keep: the bins above `lowest` are kept whole and `boundary` more of its own, the first in row
  // order (ties, e.g. the identical rows of unoccluded vertices, then cannot overshoot the budget).
  // Error: whole bins. Zero coefficients (bin 0) are never kept.
  HaarThreshold t{kBins, std::numeric_limits<uint64_t>::max()};
  if (budget.kind == HaarBudget::Kind::Keep) {
    const uint64_t want = uint64_t(std::llround(budget.value * double(rows)));
    uint64_t taken = 0;
    while (t.lowest > 1 && taken < want) taken += count[--t.lowest];
    if (taken > want) t.boundary = count[t.lowest] - (taken - want);
  } else {
    double total = 0;
    for (double e : binEnergy) total += e;
    const double allowed = budget.value * budget.value * total;
    double dropped = 0;
    t.lowest = 1;
    while (t.lowest < kBins && dropped + binEnergy[t.lowest] <= allowed) dropped += binEnergy[t.lowest++];
  }
  return t;
}

float haarRowScale(float largest) { return largest / kHaarQuantMax; }

int16_t haarQuantise(float c, float largest) {
  const float inverse = largest > 0 ? kHaarQuantMax / largest : 0.0f;
  return int16_t(std::lrint(std::max(-kHaarQuantMax, std::min(kHaarQuantMax, c * inverse))));
}

uint32_t haarMagnitudeBin(float c) { return binOf(c); }

HaarTransport compressHaar(const float* dense, uint32_t vertices, uint32_t level, uint32_t channels,
                           const HaarBudget& budget) {
  HaarTransport t;
  t.vertices = vertices;
  t.level = level;
  t.cells = uint32_t(6u << (2 * level));
  t.channels = channels;
  const uint32_t cells = t.cells, words = t.wordsPerRow(), faceCells = 1u << (2 * level);
  const size_t rows = t.rows();
  checkHaarBudget(budget, level);

  // Pass 1: histograms of the magnitudes (counts and energy per bin).
  const size_t threads = std::max<size_t>(1, std::thread::hardware_concurrency());
  std::vector<std::vector<uint64_t>> counts(threads, std::vector<uint64_t>(kBins, 0));
  std::vector<std::vector<double>> energy(threads, std::vector<double>(kBins, 0.0));
  forRowRanges(rows, 256, [&](size_t begin, size_t end, size_t k) {
    std::vector<float> coeff(cells), scratch(faceCells);
    for (size_t r = begin; r < end; ++r) {
      haarForwardRow(dense + r * cells, int(level), coeff.data(), scratch.data());
      for (float c : coeff) {
        if (!std::isfinite(c)) fail(PPRT_ERROR_INVALID_ARGUMENT, "transport row " + std::to_string(r) + " is not finite");
        const uint32_t b = binOf(c);
        counts[k][b] += 1;
        energy[k][b] += double(c) * c;
      }
    }
  });
  std::vector<uint64_t> count(kBins, 0);
  std::vector<double> binEnergy(kBins, 0.0);
  for (size_t k = 0; k < threads; ++k)
    for (uint32_t b = 0; b < kBins; ++b) {
      count[b] += counts[k][b];
      binEnergy[b] += energy[k][b];
    }
  const HaarThreshold threshold = haarThreshold(count, binEnergy, rows, budget);
  const uint32_t lowest = threshold.lowest;
  const uint64_t boundary = threshold.boundary;

  // Pass 2: per row, how many lie above the boundary bin and in it; then who keeps what.
  std::vector<uint32_t> above(rows, 0), inBoundary(rows, 0);
  forRowRanges(rows, 256, [&](size_t begin, size_t end, size_t) {
    std::vector<float> coeff(cells), scratch(faceCells);
    for (size_t r = begin; r < end; ++r) {
      haarForwardRow(dense + r * cells, int(level), coeff.data(), scratch.data());
      for (float c : coeff) {
        const uint32_t b = binOf(c);
        above[r] += b > lowest;
        inBoundary[r] += b == lowest;
      }
    }
  });
  std::vector<uint32_t> boundaryKept(rows, 0);
  t.offsets.assign(rows + 1, 0);
  uint64_t boundaryLeft = boundary;
  for (size_t r = 0; r < rows; ++r) {
    boundaryKept[r] = uint32_t(std::min<uint64_t>(inBoundary[r], boundaryLeft));
    boundaryLeft -= boundaryKept[r];
    t.offsets[r + 1] = t.offsets[r] + above[r] + boundaryKept[r];
  }
  // Pass 3: masks, scales and values.
  t.masks.assign(rows * words, 0);
  t.scales.assign(rows, 0.0f);
  t.values.assign(t.offsets[rows], 0);
  forRowRanges(rows, 256, [&](size_t begin, size_t end, size_t) {
    std::vector<float> coeff(cells), scratch(faceCells);
    for (size_t r = begin; r < end; ++r) {
      haarForwardRow(dense + r * cells, int(level), coeff.data(), scratch.data());
      uint32_t* mask = t.masks.data() + r * words;
      uint32_t fromBoundary = boundaryKept[r];
      float largest = 0;
      for (uint32_t j = 0; j < cells; ++j) {
        const uint32_t b = binOf(coeff[j]);
        largest = std::max(largest, std::fabs(coeff[j]));
        if (b > lowest || (b == lowest && fromBoundary > 0)) {
          if (b == lowest) --fromBoundary;
          mask[j >> 5] |= 1u << (j & 31);
        }
      }
      t.scales[r] = haarRowScale(largest);
      int16_t* out = t.values.data() + t.offsets[r];
      for (uint32_t j = 0; j < cells; ++j)
        if ((mask[j >> 5] >> (j & 31)) & 1u) *out++ = haarQuantise(coeff[j], largest);
    }
  });
  return t;
}

void decompressHaarRow(const HaarTransport& t, size_t row, float* cells, float* scratch) {
  std::vector<float> coeff(t.cells, 0.0f);
  const uint32_t* mask = t.masks.data() + row * t.wordsPerRow();
  const int16_t* q = t.values.data() + t.offsets[row];
  for (uint32_t j = 0; j < t.cells; ++j)
    if ((mask[j >> 5] >> (j & 31)) & 1u) coeff[j] = float(*q++) * t.scales[row];
  haarInverseRow(coeff.data(), int(t.level), cells, scratch);
}

std::string haarTransportProblem(const HaarTransport& t) {
  if (t.channels != 1 && t.channels != 3) return "channels " + std::to_string(t.channels);
  if (t.level > 13 || t.cells != (6u << (2 * t.level))) return "level and cell count disagree";
  const size_t rows = t.rows(), words = t.wordsPerRow();
  if (t.scales.size() != rows) return "scales: " + std::to_string(t.scales.size()) + " for " + std::to_string(rows) + " rows";
  if (t.masks.size() != rows * words) return "masks: " + std::to_string(t.masks.size()) + " words for " + std::to_string(rows) + " rows";
  if (t.offsets.size() != rows + 1 || t.offsets[0] != 0) return "offsets do not match the rows";
  const uint32_t tail = t.cells % 32;
  for (size_t r = 0; r < rows; ++r) {
    uint64_t n = 0;
    const uint32_t* mask = t.masks.data() + r * words;
    for (size_t w = 0; w < words; ++w) n += uint64_t(__builtin_popcount(mask[w]));
    if (tail && (mask[words - 1] >> tail) != 0) return "row " + std::to_string(r) + " keeps coefficients past the last cell";
    if (t.offsets[r + 1] != t.offsets[r] + n) return "row " + std::to_string(r) + "'s offset does not match its mask";
    if (!std::isfinite(t.scales[r]) || t.scales[r] < 0) return "row " + std::to_string(r) + " has a bad scale";
  }
  if (t.offsets[rows] != t.values.size()) return "the masks keep " + std::to_string(t.offsets[rows]) + " values, the file holds " + std::to_string(t.values.size());
  return {};
}

std::vector<float> haarLight(const float* lightCells, uint32_t level, uint32_t cellsPadded) {
  const uint32_t cells = 6u << (2 * level);
  std::vector<float> planar(size_t(3) * cellsPadded, 0.0f), channel(cells), scratch(size_t(1) << (2 * level));
  for (uint32_t c = 0; c < 3; ++c) {
    for (uint32_t j = 0; j < cells; ++j) channel[j] = lightCells[3 * size_t(j) + c];
    haarForwardRow(channel.data(), int(level), planar.data() + size_t(c) * cellsPadded, scratch.data());
  }
  return planar;
}

template <typename Index>
std::vector<Index> haarIndices(const HaarTransport& t) {
  if (t.cells - 1 > std::numeric_limits<Index>::max())
    fail(PPRT_ERROR_INVALID_ARGUMENT, std::to_string(t.cells) + " cells do not fit this index type");
  std::vector<Index> index(t.kept());
  const uint32_t words = t.wordsPerRow();
  size_t k = 0;
  for (size_t w = 0; w < t.masks.size(); ++w)
    for (uint32_t bits = t.masks[w]; bits; bits &= bits - 1) {
      if (k == index.size()) fail(PPRT_ERROR_INVALID_ARGUMENT, "the masks keep more coefficients than there are values");
      index[k++] = Index(32 * (w % words) + uint32_t(__builtin_ctz(bits)));
    }
  if (k != index.size()) fail(PPRT_ERROR_INVALID_ARGUMENT, "the masks keep fewer coefficients than there are values");
  return index;
}
template std::vector<uint16_t> haarIndices<uint16_t>(const HaarTransport&);
template std::vector<uint32_t> haarIndices<uint32_t>(const HaarTransport&);

std::vector<float> relightHaarReference(const HaarTransport& t, const float* lightCells) {
  const std::vector<float> light = haarLight(lightCells, t.level, t.cells);
  std::vector<float> rgb(size_t(3) * t.vertices, 0.0f);
  const uint32_t words = t.wordsPerRow();
  for (uint32_t v = 0; v < t.vertices; ++v)
    for (uint32_t c = 0; c < 3; ++c) {
      const size_t row = size_t(t.channels == 1 ? 0 : c) * t.vertices + v;
      const uint32_t* mask = t.masks.data() + row * words;
      const int16_t* q = t.values.data() + t.offsets[row];
      double sum = 0;
      for (uint32_t j = 0; j < t.cells; ++j)
        if ((mask[j >> 5] >> (j & 31)) & 1u) sum += double(*q++) * light[size_t(c) * t.cells + j];
      rgb[3 * size_t(v) + c] = float(sum * t.scales[row]);
    }
  return rgb;
}

}  // namespace pprt
