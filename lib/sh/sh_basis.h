// Real spherical harmonics for SH exports (docs/design.md, "SH exports"): evaluation of the basis
// and its means over the direction cells.
//
// Basis: the real, orthonormal SH of Ramamoorthi & Hanrahan 2001 (no Condon-Shortley phase), in the
// band order of Sloan 2002: index i = l*l + l + m, l = 0..order-1, m = -l..l, order^2 functions.
// Frame: pprt's world frame as it is, (x, y, z) = (+X, +Y, +Z), so +Y (up) is R&H's y and the polar
// axis is +Z (OpenEXR's lat-long centre): Y00 = 0.282095, Y1-1 = 0.488603 y, Y10 = 0.488603 z,
// Y11 = 0.488603 x, Y2-2 = 1.092548 xy, Y2-1 = 1.092548 yz, Y20 = 0.315392 (3z^2 - 1),
// Y21 = 1.092548 xz, Y22 = 0.546274 (x^2 - y^2). This is the "world" frame of
// shared/data/reference/sh9_lighting.json; its "prefilter" frame (R&H's prefilter.c) is (X, Y, -Z).
#pragma once
#include <vector>

#include "core/common.h"

namespace pprt {

constexpr int kMinShOrder = 2;
constexpr int kMaxShOrder = 10;

inline int shCount(int order) { return order * order; }
inline int shIndex(int l, int m) { return l * l + l + m; }

// Throws INVALID_ARGUMENT naming the value unless kMinShOrder <= order <= kMaxShOrder.
void checkShOrder(int order);

// Y_i(d), i < order^2, for a unit direction d, in double: associated Legendre functions by the
// standard stable three-term recurrence in l (for P_l^m / sin^m), times the azimuthal parts
// Re/Im (x + i y)^m, so the poles need no special case. Any order >= 1 (no range check).
void evalSH(int order, const Vec3& d, double* out);

// Ybar[j * order^2 + i] = mean of Y_i over level-r cell j (the integral over the cell divided by
// its exact solid angle), by Gauss-Legendre quadrature in the cube face's coordinates with the exact
// Jacobian of the cube map, accurate to float rounding at every level and order. Computed once per
// (level, order) and cached (thread-safe, never freed: 4 bytes * cells * order^2, 39 MB at level 7
// order 10). Throws INVALID_ARGUMENT for a bad level or order.
const std::vector<float>& shCellMeans(int level, int order);

}  // namespace pprt
