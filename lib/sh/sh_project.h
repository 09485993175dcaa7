// SH projections for real-time engines (docs/design.md, "SH exports"), in the basis of
// lib/sh/sh_basis.h. A shader relights vertex v as radiance[v][c] = sum_i t[v][i][c] * l[i][c].
#pragma once
#include <cstdint>
#include <vector>

#include "envmap/envmap.h"

namespace pprt {

// SH transfer of a dense level-r transport T ([channel][vertex][cell], channels 1 or 3):
// t[v][i][c] = sum_j T[c'][v][j] * Ybar_ij (c' = 0 for a grey transport, whose three channels come
// out equal), Ybar_ij the mean of Y_i over cell j (shCellMeans). Since relighting uses the cell
// means L_j of the lighting, for band-limited lighting L = sum_i l_i Y_i (L_j = sum_i l_i Ybar_ij)
// sum_i t[v][i] l_i equals the relit radiance sum_j T[v][j] L_j exactly. Returns
// vertices * order^2 * 3 floats, [vertex][i][rgb]; accumulated in double.
std::vector<float> projectTransportSH(const float* transport, uint32_t channels, uint32_t vertices, int level,
                                      int order);

// SH coefficients of an environment, l_i = integral of L(w) Y_i(w) dw over the sphere, of the map
// as it is (piecewise constant on its texels; rotation and scale applied): each texel, split into
// sub-texels of at most ~0.01 rad, adds its radiance times Y_i at each sub-texel's centre times the
// sub-texel's exact solid angle (probe texels cut by the disc's rim: 4 x 4 point samples, as the
// cell projection does). A constant map gives exactly l_0 = L sqrt(4 pi), the rest 0.
// Returns order^2 * 3 floats, [i][rgb].
std::vector<float> projectEnvironmentSH(const EnvironmentMap& env, int order);

}  // namespace pprt
