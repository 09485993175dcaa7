// The orthonormal non-standard 2D Haar transform on each cube face's quadtree of direction cells
// (docs/design.md, "Compact transport"). A level-r row has 6 * 4^r cells, face-major, each face in
// Morton order, so the four children of a node are consecutive. Per face the coefficients are laid
// out coarse to fine: index 0 is the scaling coefficient (the face's sum / 2^r), and the three
// details of node m of quadtree level l (0 <= l < r, 0 <= m < 4^l) sit at 4^l + 3m + t, t = 0..2
// for the differences across u, across v and along the diagonal. Row index = face * 4^r + that.
// Being orthonormal, the transform keeps dot products: T . L == haar(T) . haar(L).
#pragma once
#include <cstdint>

namespace pprt {

// The quadtree level of face coefficient k (0 for the scaling coefficient and for level-0
// details): its support holds 4^(r - l) cells.
inline int haarCoefficientLevel(uint32_t k) {
  int l = 0;
  while (k >= (4u << (2 * l))) ++l;
  return l;
}

// One step of the forward transform: a node's four children (a, b, c, d) in Morton order (u bit
// low) to its details across u, across v and along the diagonal (details[0..2]); returns its
// scaling value. The orthonormal 4x4 matrix (a+b+c+d, a-b+c-d, a+b-c-d, a-b-c+d) / 2, its own inverse.
inline float haarStep(float a, float b, float c, float d, float* details) {
  details[0] = 0.5f * ((a - b) + (c - d));
  details[1] = 0.5f * ((a + b) - (c + d));
  details[2] = 0.5f * ((a - b) - (c - d));
  return 0.5f * ((a + b) + (c + d));
}

// One face: values (4^level, Morton order) to coefficients; scratch holds 4^level floats.
void haarForwardFace(const float* values, int level, float* coefficients, float* scratch);
void haarInverseFace(const float* coefficients, int level, float* values, float* scratch);
// A whole row (6 faces); scratch holds 4^level floats.
void haarForwardRow(const float* cells, int level, float* coefficients, float* scratch);
void haarInverseRow(const float* coefficients, int level, float* cells, float* scratch);

}  // namespace pprt
