// Relighting: radiance(x) = sum_j T(x, j) * L_j, per channel; a grey transport serves all three.
#ifndef PPRT_EMBEDDED
#include "pprt_shared.h"
#endif

// [cell][rgb] light (as callers hold it) to planar [rgb][cellsPadded], zero padded, so the relight
// loop reads contiguous float16 vectors.
__kernel void pprt_light_planar(__global const float* light, uint lightOffset, uint cells,
                                __global float* planar, uint cellsPadded) {
  uint j = get_global_id(0);
  if (j >= cellsPadded) return;
  for (uint c = 0; c < 3; ++c)
    planar[c * cellsPadded + j] = j < cells ? light[lightOffset + 3 * j + c] : 0.0f;
}

// One work-item per vertex, explicit float16 over its row of the transport.
__kernel void pprt_relight(__global const float* transport, uint vertices, uint cells, uint channels,
                           __global const float* planar, uint cellsPadded, __global float* out, uint outOffset) {
  uint v = get_global_id(0);
  if (v >= vertices) return;
  float result[3];
  for (uint c = 0; c < 3; ++c) {
    __global const float* row = transport + ((ulong)(channels == 1 ? 0 : c) * vertices + v) * cells;
    __global const float* l = planar + c * cellsPadded;
    float16 acc0 = (float16)(0.0f), acc1 = (float16)(0.0f);
    uint j = 0;
    for (; j + 32 <= cells; j += 32) {
      acc0 += vload16(0, row + j) * vload16(0, l + j);
      acc1 += vload16(1, row + j) * vload16(1, l + j);
    }
    float16 s = acc0 + acc1;
    float8 s8 = s.lo + s.hi;
    float4 s4 = s8.lo + s8.hi;
    float sum = (s4.x + s4.y) + (s4.z + s4.w);
    for (; j < cells; ++j) sum += row[j] * l[j];
    result[c] = sum;
  }
  for (uint c = 0; c < 3; ++c) out[outOffset + 3 * v + c] = result[c];
}
