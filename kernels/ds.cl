// DS pass: T0(x, j) = rho(x)/pi * V(x, w_j) * F(N, j) with the exact clipped-cosine integral F.
#ifndef PPRT_EMBEDDED
#include "pprt_shared.h"
#endif

// One work-item per (cell, vertex); dimension 0 runs over cells so PoCL vectorises across cells
// and the writes of a work-group are contiguous. Transport layout: [channel][vertex][cell].
// F = max(0, N . W_j) is exact for cells wholly above the horizon and 0 for cells wholly below
// (there N . W_j < 0); cells straddling it are rewritten by pprt_ds_horizon, enqueued after.
// A vertex with a zero normal (unreferenced) gets a zero row.
__kernel void pprt_ds(__global float* transport, uint cells, uint vertices, uint channels,
                      __global const float* normals, __global const float* albedo,
                      __global const float* vectorIrradiance, __global const uint* occluded, uint wordsPerRow) {
  uint j = get_global_id(0), v = get_global_id(1);
  if (j >= cells || v >= vertices) return;
  float nx = normals[3 * v], ny = normals[3 * v + 1], nz = normals[3 * v + 2];
  uint blocked = (occluded[(ulong)v * wordsPerRow + (j >> 5)] >> (j & 31)) & 1u;
  float f = nx * vectorIrradiance[3 * j] + ny * vectorIrradiance[3 * j + 1] + nz * vectorIrradiance[3 * j + 2];
  float value = blocked ? 0.0f : fmax(f, 0.0f) * (float)M_1_PI;
  for (uint ch = 0; ch < channels; ++ch)
    transport[((ulong)ch * vertices + v) * cells + j] = albedo[3 * v + ch] * value;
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
