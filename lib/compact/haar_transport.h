// A transport kept as non-linearly approximated Haar coefficients (docs/design.md, "Compact
// transport"): per row ([channel][vertex], as the dense layout), a bit mask of the coefficients
// kept (compact/haar.h's order) and their values as 16-bit integers times a per-row scale.
// Relighting is then a sparse dot product with the light's Haar coefficients.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace pprt {

struct HaarTransport {
  uint32_t vertices = 0, level = 0, cells = 0, channels = 1;
  std::vector<float> scales;      // per row: coefficient = value * scale
  std::vector<uint32_t> masks;    // per row, wordsPerRow() words: bit k % 32 of word k / 32 keeps coefficient k
  std::vector<uint64_t> offsets;  // rows() + 1: index in values of each row's first kept coefficient
  std::vector<int16_t> values;    // kept coefficients, row after row, in index order

  uint32_t wordsPerRow() const { return (cells + 31) / 32; }
  size_t rows() const { return size_t(channels) * vertices; }
  uint64_t kept() const { return values.size(); }
  // What the representation needs: scales, masks and values (offsets follow from the masks).
  uint64_t storedBytes() const { return 4 * uint64_t(scales.size()) + 4 * uint64_t(masks.size()) + 2 * kept(); }
  uint64_t denseBytes() const { return 4 * uint64_t(rows()) * cells; }
};

// How many coefficients to keep, over all rows together (one threshold on |coefficient| for the
// whole transport: rows that need more detail, e.g. vertices in creases, get more).
struct HaarBudget {
  enum class Kind { Keep, Error } kind = Kind::Keep;
  // Keep: the mean number kept per row (per vertex and channel), 1..cells.
  // Error: the largest relative L2 error of the coefficients, ||T - T_kept|| / ||T||, in (0, 1).
  double value = 0;
};

// Quantisation: a row's values are int16 steps of scale = (the row's largest |coefficient|) / 32767.
constexpr float kHaarQuantMax = 32767.0f;
float haarRowScale(float largest);
int16_t haarQuantise(float coefficient, float largest);
// Selection bins magnitudes by their float bits' top 16 (sign dropped): 2^7 bins per octave,
// monotone in |c|; bin 0 holds zero (never kept).
constexpr uint32_t kHaarBins = 1u << 15;
uint32_t haarMagnitudeBin(float coefficient);

// The selection of a budget from the magnitude histogram (counts and energy per bin over every
// coefficient of rows rows): coefficients in bins above `lowest` are kept, and in bin `lowest` the
// first `boundary` in row order (each row in index order).
struct HaarThreshold {
  uint32_t lowest;
  uint64_t boundary;
};
void checkHaarBudget(const HaarBudget& budget, uint32_t level);  // INVALID_ARGUMENT naming the problem
HaarThreshold haarThreshold(const std::vector<uint64_t>& count, const std::vector<double>& binEnergy, uint64_t rows,
                            const HaarBudget& budget);

// Compresses a dense transport (channels * vertices * cells floats, [channel][vertex][cell]).
// Throws INVALID_ARGUMENT naming a bad budget.
HaarTransport compressHaar(const float* dense, uint32_t vertices, uint32_t level, uint32_t channels,
                           const HaarBudget& budget);
// Row r's cells, reconstructed; scratch holds 4^level floats.
void decompressHaarRow(const HaarTransport& t, size_t row, float* cells, float* scratch);
// Checks a transport read from elsewhere (a file): sizes, offsets against the masks' bit counts,
// finite scales. Returns an empty string when it is consistent, else what is wrong.
std::string haarTransportProblem(const HaarTransport& t);

// The light's Haar coefficients: [cell][rgb] cell radiance to planar [rgb][cellsPadded], zero padded.
std::vector<float> haarLight(const float* lightCells, uint32_t level, uint32_t cellsPadded);
// Every kept coefficient's index, in the order of values (what the masks say, listed for the
// relight kernel). Index is uint16_t where the cells fit (levels up to 6), else uint32_t.
template <typename Index>
std::vector<Index> haarIndices(const HaarTransport& t);

// radiance[3 v + c] on the host, in double (for checking the device kernel).
std::vector<float> relightHaarReference(const HaarTransport& t, const float* lightCells);

}  // namespace pprt
