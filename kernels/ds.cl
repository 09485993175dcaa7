// DS pass: T0(x, j) = rho(x)/pi * V(x, w_j) * F(N, j) with the exact clipped-cosine integral F.
#ifndef PPRT_EMBEDDED
#include "pprt_shared.h"
#endif

// One work-item per 16 cells of one vertex, in explicit float16 (PoCL vectorises it; it ran a
// per-cell version as scalar code). Dimension 0 runs over groups of 16 cells. vectorIrradiance
// is planar: x, y, z planes of cellsPadded (a multiple of 16) floats each. Transport layout:
// [channel][vertex][cell]. F = max(0, N . W_j) is exact for cells wholly above the horizon and 0
// for cells wholly below (there N . W_j < 0); cells straddling it are rewritten by
// pprt_ds_horizon, enqueued after. A vertex with a zero normal (unreferenced) gets a zero row.
__kernel void pprt_ds(__global float* transport, uint cells, uint vertices, uint channels,
                      __global const float* normals, __global const float* albedo,
                      __global const float* vectorIrradiance, uint cellsPadded, __global const uint* occluded,
                      uint wordsPerRow) {
  uint group = get_global_id(0), v = get_global_id(1);
  uint j0 = 16 * group;
  if (j0 >= cells || v >= vertices) return;
  float nx = normals[3 * v], ny = normals[3 * v + 1], nz = normals[3 * v + 2];
  float16 wx = vload16(group, vectorIrradiance);
  float16 wy = vload16(group, vectorIrradiance + cellsPadded);
  float16 wz = vload16(group, vectorIrradiance + 2 * cellsPadded);
  float16 f = nx * wx + ny * wy + nz * wz;
  // The 16 cells' occlusion bits (j0 is a multiple of 16, so they lie in one word).
  uint word = occluded[(ulong)v * wordsPerRow + (j0 >> 5)] >> (j0 & 31);
  uint16 bits = ((uint16)(word) >> (uint16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)) & (uint16)(1u);
  float16 value = select(fmax(f, (float16)(0.0f)) * (float)M_1_PI, (float16)(0.0f), bits != (uint16)(0u));
  uint n = min(16u, cells - j0);
  for (uint ch = 0; ch < channels; ++ch) {
    __global float* row = transport + ((ulong)ch * vertices + v) * cells + j0;
    float16 out = albedo[3 * v + ch] * value;
    if (n == 16) {
      vstore16(out, 0, row);
    } else {
      float lanes[16];
      vstore16(out, 0, lanes);
      for (uint k = 0; k < n; ++k) row[k] = lanes[k];
    }
  }
}

// The cells straddling a vertex's horizon (a CSR list per vertex): the exact clipped polygon.
// One work-item per vertex.
__kernel void pprt_ds_horizon(__global float* transport, uint cells, uint vertices, uint channels,
                              __global const float* normals, __global const float* albedo,
                              __global const float* corners, __global const uint* occluded, uint wordsPerRow,
                              __global const uint* straddleStart, __global const uint* straddleCells) {
  uint v = get_global_id(0);
  if (v >= vertices) return;
  float nx = normals[3 * v], ny = normals[3 * v + 1], nz = normals[3 * v + 2];
  for (uint e = straddleStart[v]; e < straddleStart[v + 1]; ++e) {
    uint j = straddleCells[e];
    uint blocked = (occluded[(ulong)v * wordsPerRow + (j >> 5)] >> (j & 31)) & 1u;
    float value = 0.0f;
    if (!blocked) {
      float c[12];
      for (int k = 0; k < 12; ++k) c[k] = corners[12 * j + k];
      value = pprt_clipped_cosine(c, nx, ny, nz) * (float)M_1_PI;
    }
    for (uint ch = 0; ch < channels; ++ch)
      transport[((ulong)ch * vertices + v) * cells + j] = albedo[3 * v + ch] * value;
  }
}
