// Direction cells, their nested samples and the clipped-cosine integral (docs/design.md, "Direction cells", cells.h).
#include "sphere/cells.h"

#include <array>
#include <cmath>
#include <memory>
#include <mutex>
#include <string>

#include "pprt_shared.h"

namespace pprt {

Vec3 faceDirection(int face, double a, double b) {
  switch (face) {
    case 0: return {1, -b, a};     // +X
    case 1: return {-1, -b, -a};   // -X
    case 2: return {a, 1, -b};     // +Y
    case 3: return {a, -1, b};     // -Y
    case 4: return {-a, -b, 1};    // +Z
    case 5: return {a, -b, -1};    // -Z
    default: fail(PPRT_ERROR_INVALID_ARGUMENT, "faceDirection: face " + std::to_string(face) + " is not in 0..5");
  }
}

void directionToFace(const Vec3& d, int* face, double* a, double* b) {
  const double ax = std::fabs(d.x), ay = std::fabs(d.y), az = std::fabs(d.z);
  // Ties (cube edges and corners) go to X before Y before Z, as OpenEXR's CubeMap does; either
  // choice gives a == +-1 or b == +-1 on that face, so the cells agree.
  if (ax >= ay && ax >= az && ax > 0) {
    // d = |x| (1, -b, a) on +X, |x| (-1, -b, -a) on -X.
    *face = d.x > 0 ? 0 : 1;
    *a = (d.x > 0 ? d.z : -d.z) / ax;
    *b = -d.y / ax;
  } else if (ay >= az && ay > 0) {
    // d = |y| (a, 1, -b) on +Y, |y| (a, -1, b) on -Y.
    *face = d.y > 0 ? 2 : 3;
    *a = d.x / ay;
    *b = (d.y > 0 ? -d.z : d.z) / ay;
  } else if (az > 0) {
    // d = |z| (-a, -b, 1) on +Z, |z| (a, -b, -1) on -Z.
    *face = d.z > 0 ? 4 : 5;
    *a = (d.z > 0 ? -d.x : d.x) / az;
    *b = -d.y / az;
  } else {
    fail(PPRT_ERROR_INVALID_ARGUMENT, "directionToFace: zero or NaN direction");
  }
}

namespace {

// Spreads the low 16 bits of x to the even bit positions.
uint32_t spreadBits(uint32_t x) {
  x &= 0x0000FFFFu;
  x = (x | (x << 8)) & 0x00FF00FFu;
  x = (x | (x << 4)) & 0x0F0F0F0Fu;
  x = (x | (x << 2)) & 0x33333333u;
  x = (x | (x << 1)) & 0x55555555u;
  return x;
}

uint32_t compactBits(uint32_t x) {
  x &= 0x55555555u;
  x = (x | (x >> 1)) & 0x33333333u;
  x = (x | (x >> 2)) & 0x0F0F0F0Fu;
  x = (x | (x >> 4)) & 0x00FF00FFu;
  x = (x | (x >> 8)) & 0x0000FFFFu;
  return x;
}

void checkLevel(int level, const char* who) {
  if (level < 0 || level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT, std::string(who) + ": level " + std::to_string(level) + " is not in 0.." +
                                          std::to_string(kMaxLevel));
}

// Cell coordinate of a face coordinate a in [-1, 1] at n cells per side; clamped so that a == 1 (and
// rounding just past it) stays on the face.
uint32_t faceCoordToCell(double a, uint32_t n) {
  double f = std::floor((a + 1.0) * 0.5 * double(n));
  if (!(f >= 0)) f = 0;  // also catches NaN
  if (f > double(n - 1)) f = double(n - 1);
  return uint32_t(f);
}

// Solid angle of the face-plane rectangle [0, a] x [0, b] seen from the cube centre (signed).
double rectangleSolidAngle(double a, double b) { return std::atan(a * b / std::sqrt(1.0 + a * a + b * b)); }

uint32_t reverseBits(uint32_t x) {
  x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
  x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
  x = ((x >> 4) & 0x0F0F0F0Fu) | ((x & 0x0F0F0F0Fu) << 4);
  x = ((x >> 8) & 0x00FF00FFu) | ((x & 0x00FF00FFu) << 8);
  return (x >> 16) | (x << 16);
}

// Sobol's second dimension: v_0 = 2^31, v_k = v_{k-1} ^ (v_{k-1} >> 1) (the Pascal matrix).
uint32_t sobolSecond(uint32_t i) {
  uint32_t v = 1u << 31, r = 0;
  for (; i; i >>= 1, v ^= v >> 1)
    if (i & 1) r ^= v;
  return r;
}

// A digital shift (XOR with a constant) maps every elementary interval onto another of the same
// shape, so the shifted sequence keeps the (0,2)-property. It moves the points off the dyadic grid
// lines: with the constants' low 18 bits nonzero, no sample of any level <= 7 sits on a cell edge.
constexpr uint32_t kShiftU = 0x6A09E667u;
constexpr uint32_t kShiftV = 0xBB67AE85u;

std::unique_ptr<CellLevel> buildLevel(int level) {
  auto cl = std::make_unique<CellLevel>();
  cl->level = level;
  cl->count = cellCount(level);
  const uint32_t n = 1u << level;
  const int64_t perFace = int64_t(n) * n;
  cl->corners.resize(size_t(cl->count) * 4);
  cl->cornersF.resize(size_t(cl->count) * 12);
  cl->vectorIrradiance.resize(size_t(cl->count) * 3);
  cl->vectorIrradianceF.resize(size_t(cl->count) * 3);
  cl->edges.resize(size_t(cl->count) * 4);
  cl->solidAngle.resize(size_t(cl->count));
  cl->samples.resize(size_t(cl->count));
  cl->sampleRank.assign(size_t(cl->count), UINT32_MAX);

  // Face coordinates of the grid lines; exact dyadic values, so corners shared by neighbouring cells
  // (and by two faces along a cube edge) come out bit-identical.
  std::vector<double> grid(n + 1);
  for (uint32_t k = 0; k <= n; ++k) grid[k] = -1.0 + 2.0 * double(k) / double(n);

  for (int face = 0; face < 6; ++face) {
    for (uint32_t iv = 0; iv < n; ++iv) {
      for (uint32_t iu = 0; iu < n; ++iu) {
        const int64_t j = face * perFace + mortonEncode(iu, iv);
        const double a0 = grid[iu], a1 = grid[iu + 1], b0 = grid[iv], b1 = grid[iv + 1];
        const double ca[4] = {a0, a1, a1, a0}, cb[4] = {b0, b0, b1, b1};  // around the cell
        for (int k = 0; k < 4; ++k) {
          Vec3 c = normalize(faceDirection(face, ca[k], cb[k]));
          cl->corners[size_t(4 * j + k)] = c;
          cl->cornersF[size_t(12 * j + 3 * k + 0)] = float(c.x);
          cl->cornersF[size_t(12 * j + 3 * k + 1)] = float(c.y);
          cl->cornersF[size_t(12 * j + 3 * k + 2)] = float(c.z);
        }
        {
          // Vector irradiance, the unclipped Lambert sum, oriented outward (toward the cell).
          Vec3 w, centroid;
          for (int k = 0; k < 4; ++k) {
            const Vec3& a = cl->corners[size_t(4 * j + k)];
            const Vec3& b = cl->corners[size_t(4 * j + (k + 1) % 4)];
            Vec3 c = cross(a, b - a);
            double sc = length(c);
            w += c * (sc > 0 ? std::atan2(sc, dot(a, b)) / sc : 1.0);
            centroid += a;
          }
          w = w * 0.5;
          if (dot(w, centroid) < 0) w = -w;
          for (int k = 0; k < 4; ++k) {
            const Vec3& a = cl->corners[size_t(4 * j + k)];
            const Vec3& b = cl->corners[size_t(4 * j + (k + 1) % 4)];
            const Vec3 c = cross(a, b - a);  // = a x b, accurate for short edges (see pprt_shared.h)
            const double sc = length(c), cosine = dot(a, b);
            cl->edges[size_t(4 * j + k)] = {sc > 0 ? c / sc : Vec3(), std::atan2(sc, cosine), sc, cosine};
          }
          for (int k = 0; k < 3; ++k) {
            cl->vectorIrradiance[size_t(3 * j + k)] = w[k];
            cl->vectorIrradianceF[size_t(3 * j + k)] = float(w[k]);
          }
        }
        // The cell is the central projection of its face-plane rectangle: the exact solid angle of
        // that rectangle, by inclusion-exclusion of corner-anchored ones.
        cl->solidAngle[size_t(j)] = rectangleSolidAngle(a1, b1) - rectangleSolidAngle(a0, b1) -
                                    rectangleSolidAngle(a1, b0) + rectangleSolidAngle(a0, b0);
      }
    }
    // The first 4^r points of the face's sequence: one per cell (a (0, 2r, 2)-net).
    for (uint32_t i = 0; i < uint32_t(perFace); ++i) {
      const uint32_t x = reverseBits(i) ^ kShiftU, y = sobolSecond(i) ^ kShiftV;
      // The cell from the integer bits, so the assignment never depends on rounding.
      const uint32_t iu = level ? x >> (32 - level) : 0, iv = level ? y >> (32 - level) : 0;
      const int64_t j = face * perFace + mortonEncode(iu, iv);
      if (cl->sampleRank[size_t(j)] != UINT32_MAX)
        fail(PPRT_ERROR_UNKNOWN, "cellLevel: two samples in one cell (the sequence is not a (0,2)-net)");
      const double a = 2.0 * (double(x) / 4294967296.0) - 1.0, b = 2.0 * (double(y) / 4294967296.0) - 1.0;
      cl->samples[size_t(j)] = normalize(faceDirection(face, a, b));
      cl->sampleRank[size_t(j)] = i;
    }
  }
  for (uint32_t r : cl->sampleRank)
    if (r == UINT32_MAX) fail(PPRT_ERROR_UNKNOWN, "cellLevel: a cell got no sample");
  return cl;
}

// atan(x) for x >= 0: Cephes' atan (the range cut at tan(3 pi/8) and 0.66, a degree 4/5 rational
// in x^2), within ~2.2e-16 relative of glibc's; ~2.5x its throughput here, and clippedCosine, run
// for every blocked ray across the horizon, spent more time in atan2 than in the rest of it.
double atanNonNegative(double x) {
  constexpr double kP[] = {-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
                           -1.228866684490136173410e2, -6.485021904942025371773e1};
  constexpr double kQ[] = {2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
                           4.853903996359136964868e2, 1.945506571482613964425e2};
  constexpr double kTan3PiOver8 = 2.41421356237309504880, kMoreBits = 6.123233995736765886130e-17;
  double base = 0.0, extra = 0.0;
  if (x > kTan3PiOver8) {
    base = 0.5 * kPi;
    extra = kMoreBits;
    x = -1.0 / x;
  } else if (x > 0.66) {
    base = 0.25 * kPi;
    extra = 0.5 * kMoreBits;
    x = (x - 1.0) / (x + 1.0);
  }
  const double z = x * x;
  const double p = (((kP[0] * z + kP[1]) * z + kP[2]) * z + kP[3]) * z + kP[4];
  const double q = ((((z + kQ[0]) * z + kQ[1]) * z + kQ[2]) * z + kQ[3]) * z + kQ[4];
  return base + (x * (z * p / q) + x + extra);
}

// atan2(y, x) for y >= 0 (an edge's angle, in [0, pi]).
double edgeAngle(double y, double x) {
  if (x > 0) return atanNonNegative(y / x);
  if (x < 0) return kPi - atanNonNegative(y / -x);
  return x == 0 ? (y > 0 ? 0.5 * kPi : 0.0) : x + y;  // x NaN: NaN
}

}  // namespace

uint32_t mortonEncode(uint32_t iu, uint32_t iv) { return spreadBits(iu) | (spreadBits(iv) << 1); }

void mortonDecode(uint32_t m, uint32_t* iu, uint32_t* iv) {
  *iu = compactBits(m);
  *iv = compactBits(m >> 1);
}

int64_t directionToCell(int level, const Vec3& d) {
  checkLevel(level, "directionToCell");
  int face;
  double a, b;
  directionToFace(d, &face, &a, &b);
  const uint32_t n = 1u << level;
  return int64_t(face) * n * n + mortonEncode(faceCoordToCell(a, n), faceCoordToCell(b, n));
}

const CellLevel& cellLevel(int level) {
  checkLevel(level, "cellLevel");
  // Built on first use, then shared and never freed: callers keep references for the whole run.
  // call_once retries if a build throws, and blocks concurrent first callers until it is done.
  static std::array<std::once_flag, kMaxLevel + 1> once;
  static std::array<CellLevel*, kMaxLevel + 1> levels{};
  std::call_once(once[size_t(level)], [level] { levels[size_t(level)] = buildLevel(level).release(); });
  return *levels[size_t(level)];
}

double clippedCosine(const CellLevel& cells, int64_t cell, const Vec3& normal) {
  // The polygon and Lambert's sum of pprt_clipped_cosine (same clip, same vertex order), with each
  // edge's angle and great-circle normal taken from the cell's edge table where the edge lies on a
  // cell edge: a whole edge needs no trigonometry; a cut one, corner a to crossing q on edge
  // a -> b with q ~ (1-t) a + t b, has angle atan2(t sin(ab), (1-t) + t cos(ab)) (and from q to b,
  // t and 1-t swapped); only the edge along the horizon takes the general formula. About twice as
  // fast as the shared formula in double, to ~1e-15 relative (test_sphere compares the two).
  const Vec3* c = &cells.corners[size_t(4 * cell)];
  const CellLevel::Edge* e = &cells.edges[size_t(4 * cell)];
  double d[4];
  bool anyAbove = false;
  unsigned above = 0, below = 0;
  for (int k = 0; k < 4; ++k) {
    d[k] = dot(c[k], normal);
    anyAbove = anyAbove || d[k] > 0;
    above |= unsigned(d[k] > 0) << k;
    below |= unsigned(d[k] < 0) << k;
  }
  if (!anyAbove) return 0.0;
  // The usual cell across the horizon: no corner on it, the corners above a run around the cell
  // (first f, last l). Its polygon is f .. l, the crossing on edge l, the crossing on the edge
  // into f: the same edges as the general loop below takes, without its per-vertex case analysis
  // (whose branches, unpredictable from cell to cell, were a third of this function's time).
  static constexpr signed char kFirstAbove[16] = {-1, 0, 1, 0, 2, -1, 1, 0, 3, 3, -1, 3, 2, 2, 1, -1};
  if ((above | below) == 15u && kFirstAbove[above] >= 0) {
    const int f = kFirstAbove[above], runLength = int((above & 1u) + ((above >> 1) & 1u) + ((above >> 2) & 1u) + (above >> 3));
    const int l = (f + runLength - 1) & 3, p = (f + 3) & 3;
    double sum = 0;
    for (int i = 0; i < runLength - 1; ++i) {
      const CellLevel::Edge& E = e[(f + i) & 3];
      sum += E.angle * dot(E.normal, normal);
    }
    const int next = (l + 1) & 3;
    const double tl = d[l] / (d[l] - d[next]), tp = d[p] / (d[p] - d[f]);
    const Vec3 ql = c[l] + (c[next] - c[l]) * tl, qp = c[p] + (c[f] - c[p]) * tp;
    const CellLevel::Edge& El = e[l];  // from corner l to its edge's crossing
    sum += edgeAngle(tl * El.sine, (1 - tl) + tl * El.cosine) * dot(El.normal, normal);
    const Vec3 w = cross(ql, qp - ql);  // along the horizon
    const double sw = length(w);
    if (sw > 0) sum += edgeAngle(sw, dot(ql, qp)) * dot(w, normal) / sw;
    const CellLevel::Edge& Ep = e[p];  // from the crossing on edge p to its end corner f
    sum += edgeAngle((1 - tp) * Ep.sine, tp + (1 - tp) * Ep.cosine) * dot(Ep.normal, normal);
    return 0.5 * std::fabs(sum);
  }
  struct Vertex {
    Vec3 p;          // a corner, or an (unnormalised) crossing
    int edge;        // the corner's index, or the cell edge the crossing lies on
    bool crossing;
    double t;        // the crossing's position along its edge
  };
  Vertex poly[PPRT_CLIP_MAX_VERTICES];
  int m = 0;
  for (int i = 0; i < 4; ++i) {
    const int j = (i + 1) & 3;
    if (d[i] >= 0) poly[m++] = {c[i], i, false, 0.0};
    if ((d[i] > 0 && d[j] < 0) || (d[i] < 0 && d[j] > 0)) {
      const double t = d[i] / (d[i] - d[j]);
      poly[m++] = {c[i] + (c[j] - c[i]) * t, i, true, t};
    }
  }
  if (m < 3) return 0.0;
  double sum = 0;
  for (int i = 0; i < m; ++i) {
    const Vertex& a = poly[i];
    const Vertex& b = poly[i + 1 == m ? 0 : i + 1];
    if (!a.crossing && !b.crossing && b.edge == ((a.edge + 1) & 3)) {
      const CellLevel::Edge& E = e[a.edge];  // a whole cell edge
      sum += E.angle * dot(E.normal, normal);
    } else if (!a.crossing && b.crossing && b.edge == a.edge) {
      const CellLevel::Edge& E = e[a.edge];  // from a corner to the crossing on its edge
      sum += edgeAngle(b.t * E.sine, (1 - b.t) + b.t * E.cosine) * dot(E.normal, normal);
    } else if (a.crossing && !b.crossing && b.edge == ((a.edge + 1) & 3)) {
      const CellLevel::Edge& E = e[a.edge];  // from a crossing to its edge's end corner
      sum += edgeAngle((1 - a.t) * E.sine, a.t + (1 - a.t) * E.cosine) * dot(E.normal, normal);
    } else {
      const Vec3 w = cross(a.p, b.p - a.p);  // = a x b along the horizon, accurate when short
      const double s = length(w);
      if (s > 0) sum += edgeAngle(s, dot(a.p, b.p)) * dot(w, normal) / s;
    }
  }
  return 0.5 * std::fabs(sum);
}

Horizon horizonClass(const CellLevel& cells, int64_t cell, const Vec3& normal) {
  int above = 0, below = 0;
  for (int k = 0; k < 4; ++k) {
    double d = dot(cells.corners[size_t(4 * cell + k)], normal);
    above += d > 0;
    below += d < 0;
  }
  if (above == 0) return Horizon::Below;
  return below == 0 ? Horizon::Above : Horizon::Straddles;
}

bool cellBelowHorizon(const CellLevel& cells, int64_t cell, const Vec3& normal) {
  // The cell is the convex cone over its corners, so it is below the plane iff all corners are.
  for (int k = 0; k < 4; ++k)
    if (dot(cells.corners[size_t(4 * cell + k)], normal) > 0) return false;
  return true;
}

Vec3 traceDirection(const Vec3& sample, const Vec3& normal) {
  static const double sinLift = std::sin(kHorizonLift), cosLift = std::cos(kHorizonLift);
  const double h = dot(sample, normal);
  if (h >= sinLift) return sample;
  // Along the great circle through the sample and N: the sample's tangential part, lifted (one
  // division: this runs for every ray of a cell across the horizon whose sample lies below).
  const Vec3 tangential = sample - normal * h;
  const double l = length(tangential);
  Vec3 t = tangential * (1.0 / l);
  if (!(l > 0)) {
    // sample == -N (or numerically so): every great circle through N qualifies; take any tangent.
    const Vec3 axis = std::fabs(normal.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    t = normalize(cross(normal, axis));
  }
  return t * cosLift + normal * sinLift;
}

}  // namespace pprt
