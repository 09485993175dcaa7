// DS pass: T0(x, j) = rho(x)/pi * V(x, w_j) * F(N, j) with the exact clipped-cosine integral F.
#ifndef PPRT_EMBEDDED
#include "pprt_shared.h"
#endif

// One work-item per (cell, vertex); dimension 0 runs over cells so PoCL vectorises across cells
// and the writes of a work-group are contiguous. Transport layout: [channel][vertex][cell].
// A vertex with a zero normal (unreferenced) gets a zero row.
__kernel void pprt_ds(__global float* transport, uint cells, uint vertices, uint channels,
                      __global const float* normals, __global const float* albedo,
                      __global const float* corners, __global const uint* occluded, uint wordsPerRow) {
  uint j = get_global_id(0), v = get_global_id(1);
  if (j >= cells || v >= vertices) return;
  float nx = normals[3 * v], ny = normals[3 * v + 1], nz = normals[3 * v + 2];
  float value = 0.0f;
  uint blocked = (occluded[(ulong)v * wordsPerRow + (j >> 5)] >> (j & 31)) & 1u;
  if (!blocked && (nx != 0.0f || ny != 0.0f || nz != 0.0f)) {
    float c[12];
    for (int k = 0; k < 12; ++k) c[k] = corners[12 * j + k];
    value = pprt_clipped_cosine(c, nx, ny, nz) * (float)M_1_PI;
  }
  for (uint ch = 0; ch < channels; ++ch)
    transport[((ulong)ch * vertices + v) * cells + j] = albedo[3 * v + ch] * value;
}
