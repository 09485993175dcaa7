// Direction cells of the sphere (docs/design.md, "Direction cells"): level r has 6*4^r cells, the 2^r x 2^r squares of each
// cube face (faces and orientation as OpenEXR's CubeMap: +X, -X, +Y, -Y, +Z, -Z) projected onto the
// sphere. Cell index j = face*4^r + morton(iu, iv), so the children of cell j are 4j..4j+3 and a
// level-r array is a prefix-free refinement of level r-1. Each cell has one sample direction; the
// samples nest (level-r samples are a subset of level-(r+1) samples): per face, the first 4^r points
// of a digitally shifted 2D Sobol (0,2)-sequence, which put one point in every square.
#pragma once
#include <cstdint>
#include <vector>

#include "core/common.h"

namespace pprt {

constexpr int kMaxLevel = 7;  // 98,304 cells

inline int64_t cellCount(int level) { return int64_t(6) << (2 * level); }

// Direction (not normalised) of face coordinates (a, b) in [-1, 1]^2, OpenEXR cube convention:
// a to the right, b downwards: +X (1,-b,a); -X (-1,-b,-a); +Y (a,1,-b); -Y (a,-1,b); +Z (-a,-b,1);
// -Z (a,-b,-1).
Vec3 faceDirection(int face, double a, double b);
// Inverse: the face a direction points to and its (a, b).
void directionToFace(const Vec3& d, int* face, double* a, double* b);
// The level-r cell containing direction d.
int64_t directionToCell(int level, const Vec3& d);

uint32_t mortonEncode(uint32_t iu, uint32_t iv);
void mortonDecode(uint32_t m, uint32_t* iu, uint32_t* iv);

// Everything about one level, computed once and cached (thread-safe, never freed).
struct CellLevel {
  int level = 0;
  int64_t count = 0;
  std::vector<Vec3> corners;         // 4 per cell, unit vectors, in order around the cell
  std::vector<Vec3> samples;         // unit sample direction per cell
  std::vector<uint32_t> sampleRank;  // index of the cell's sample in its face's sequence
  std::vector<double> solidAngle;    // exact; sums to 4*pi
  std::vector<float> cornersF;       // corners as float, 12 per cell, for the kernels
  // W_j = integral over the cell of w dw (Lambert's vector form), 3 per cell: for a cell wholly
  // above the horizon F(N, j) = N . W_j, a dot product instead of a clipped polygon.
  std::vector<double> vectorIrradiance;
  std::vector<float> vectorIrradianceF;
  // Per cell, its 4 edges (corner k to corner k+1): the unit normal of the edge's great circle
  // (corner k x corner k+1, normalised) and the edge's angle, its sine and cosine. Lambert's formula
  // for a clipped cell then needs no trigonometry on the edges the horizon leaves whole, and one
  // cheap atan2 on those it cuts (clippedCosine).
  struct Edge {
    Vec3 normal;
    double angle, sine, cosine;
  };
  std::vector<Edge> edges;
  // A sample is new at this level (not a sample of level-1) iff sampleRank >= 4^(level-1).
  bool isNewSample(int64_t cell) const { return level == 0 || sampleRank[cell] >= (1u << (2 * (level - 1))); }
};
const CellLevel& cellLevel(int level);

// F(N, j) = integral over cell j of max(0, w.N) dw, exact (Lambert's formula on the cell clipped at
// the horizon). Same formula as the kernels (kernels/pprt_shared.h), here in double.
double clippedCosine(const CellLevel& cells, int64_t cell, const Vec3& normal);
// Where the cell lies relative to the horizon of normal: wholly below (F = 0), straddling (F needs
// the clipped polygon), or wholly above (F = N . W_j).
enum class Horizon { Below, Straddles, Above };
Horizon horizonClass(const CellLevel& cells, int64_t cell, const Vec3& normal);
// True iff the cell lies wholly below the horizon of normal (F == 0): no ray is needed.
bool cellBelowHorizon(const CellLevel& cells, int64_t cell, const Vec3& normal);
// The direction traced for a cell: its sample, moved along the great circle toward the normal until
// it is kHorizonLift radians above the horizon when it lies lower (a cell straddling the horizon).
constexpr double kHorizonLift = 1e-3;
Vec3 traceDirection(const Vec3& sample, const Vec3& normal);

} // namespace pprt
