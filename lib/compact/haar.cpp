#include "compact/haar.h"

#include <cstring>

namespace pprt {

// Forward: haarStep level by level. Inverse: the same matrix (its own inverse) from the coarsest level.
void haarForwardFace(const float* values, int level, float* out, float* scratch) {
  const uint32_t n = 1u << (2 * level);
  std::memcpy(scratch, values, n * sizeof(float));
  for (int l = level - 1; l >= 0; --l) {
    const uint32_t nodes = 1u << (2 * l);
    for (uint32_t m = 0; m < nodes; ++m)  // m < 4m: values not yet read are never overwritten
      scratch[m] = haarStep(scratch[4 * m], scratch[4 * m + 1], scratch[4 * m + 2], scratch[4 * m + 3], out + nodes + 3 * m);
  }
  out[0] = scratch[0];
}

void haarInverseFace(const float* in, int level, float* values, float* scratch) {
  const uint32_t n = 1u << (2 * level);
  scratch[0] = in[0];
  for (int l = 0; l < level; ++l) {
    const uint32_t nodes = 1u << (2 * l);
    // Backwards: node m's children land at 4m..4m+3, past every node m' < m still to be read.
    for (uint32_t m = nodes; m-- > 0;) {
      const float s = scratch[m], du = in[nodes + 3 * m], dv = in[nodes + 3 * m + 1], dd = in[nodes + 3 * m + 2];
      scratch[4 * m] = 0.5f * ((s + du) + (dv + dd));
      scratch[4 * m + 1] = 0.5f * ((s - du) + (dv - dd));
      scratch[4 * m + 2] = 0.5f * ((s + du) - (dv + dd));
      scratch[4 * m + 3] = 0.5f * ((s - du) - (dv - dd));
    }
  }
  std::memcpy(values, scratch, n * sizeof(float));
}

void haarForwardRow(const float* cells, int level, float* coefficients, float* scratch) {
  const uint32_t n = 1u << (2 * level);
  for (uint32_t f = 0; f < 6; ++f) haarForwardFace(cells + f * n, level, coefficients + f * n, scratch);
}

void haarInverseRow(const float* coefficients, int level, float* cells, float* scratch) {
  const uint32_t n = 1u << (2 * level);
  for (uint32_t f = 0; f < 6; ++f) haarInverseFace(coefficients + f * n, level, cells + f * n, scratch);
}

}  // namespace pprt
