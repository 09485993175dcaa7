// Internal to the tracer (trace.cpp): every cell of a level classified against a vertex's horizon,
// a face at a time.
#pragma once
#include <cstdint>
#include <vector>

#include "core/common.h"
#include "sphere/cells.h"

namespace pprt {
namespace detail {

// A level's cells by face coordinates, for classifyCells: the faces' directions c0 + a ca + b cb
// (faceDirection), and each cell's lower corner (a0, b0) by its index within its face (Morton).
struct FaceGrid {
  Vec3 c0[6], ca[6], cb[6];
  std::vector<float> a0, b0;
  float side = 2.0f;  // a cell's side in face coordinates
  explicit FaceGrid(int level);
};

// Classifies every cell of a level against the horizon of n: cls[j] = the Horizon of cell j. Over a
// face, n . w = alpha + beta a + gamma b for w = c0 + a ca + b cb, linear with the sign of the
// normalised direction's dot product, so over a cell (a rectangle of the face) its extremes lie at
// corners. A cell whose extremes clear the margin is above, below or across, decided in float,
// branch-free, for the whole face at once (the vertex-by-vertex walk down a cell quadtree it
// replaces was branch-bound). A cell with a corner within the margin gets horizonClass, which
// decides from the stored corners in double. So every cell gets the class horizonClass gives it
// (float rounding here is ~1e-6, far below the margin).
void classifyCells(const CellLevel& cl, const FaceGrid& g, const Vec3& n, uint8_t* cls);

} // namespace detail
} // namespace pprt
