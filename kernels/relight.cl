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

// The light's Haar coefficients (lib/compact/haar.h), one work-item per (channel, face): [cell][rgb]
// light to [cell] float4 (rgb, 0) coefficients, so relighting reads one vector per kept
// coefficient; scratch holds 3 * cells floats.
__kernel void pprt_light_haar(__global const float* light, uint lightOffset, uint level,
                              __global float4* coefficients, __global float* scratch) {
  uint id = get_global_id(0);
  if (id >= 18) return;
  uint c = id / 6, face = id % 6, n = 1u << (2 * level);
  __global float* s = scratch + (c * 6 + face) * n;
  __global float* out = (__global float*)(coefficients + face * n) + c;  // stride 4 floats
  for (uint j = 0; j < n; ++j) s[j] = light[lightOffset + 3 * (face * n + j) + c];
  for (int l = (int)level - 1; l >= 0; --l) {
    uint nodes = 1u << (2 * l);
    for (uint m = 0; m < nodes; ++m) {
      float a = s[4 * m], b = s[4 * m + 1], cc = s[4 * m + 2], d = s[4 * m + 3];
      out[4 * (nodes + 3 * m)] = 0.5f * ((a - b) + (cc - d));
      out[4 * (nodes + 3 * m + 1)] = 0.5f * ((a + b) - (cc + d));
      out[4 * (nodes + 3 * m + 2)] = 0.5f * ((a - b) - (cc - d));
      s[m] = 0.5f * ((a + b) + (cc + d));
    }
  }
  out[0] = s[0];
  if (c == 0)
    for (uint j = 0; j < n; ++j) coefficients[face * n + j].w = 0.0f;
}

// Relighting from Haar coefficients: one work-item per vertex, a sparse dot product of each row's
// kept coefficients (16-bit values times the row's scale) with the light's, at the indices the
// masks give (listed once per transport, compact/haar_transport.h's haarIndices): a loop of known
// length per row, which walking the mask bits (a branch per word) is not. Indices of 16 bits up to
// level 6, 32 above.
#define PPRT_RELIGHT_HAAR(NAME, INDEX)                                                                              \
  __kernel void NAME(__global const INDEX* index, __global const short* values, __global const ulong* offsets,     \
                     __global const float* scales, uint vertices, uint channels, __global const float4* light,     \
                     __global float* out, uint outOffset) {                                                        \
    uint v = get_global_id(0);                                                                                     \
    if (v >= vertices) return;                                                                                     \
    float4 result = (float4)(0.0f);                                                                                \
    for (uint c = 0; c < channels; ++c) {                                                                          \
      ulong row = (ulong)c * vertices + v;                                                                         \
      ulong k = offsets[row], end = offsets[row + 1];                                                              \
      /* Four accumulators: the additions of one do not wait on the others'. */                                    \
      float4 acc0 = (float4)(0.0f), acc1 = (float4)(0.0f), acc2 = (float4)(0.0f), acc3 = (float4)(0.0f);          \
      for (; k + 4 <= end; k += 4) {                                                                               \
        acc0 += (float)values[k] * light[index[k]];                                                                \
        acc1 += (float)values[k + 1] * light[index[k + 1]];                                                        \
        acc2 += (float)values[k + 2] * light[index[k + 2]];                                                        \
        acc3 += (float)values[k + 3] * light[index[k + 3]];                                                        \
      }                                                                                                            \
      for (; k < end; ++k) acc0 += (float)values[k] * light[index[k]];                                             \
      float4 acc = ((acc0 + acc1) + (acc2 + acc3)) * scales[row];                                                  \
      if (channels == 1) result = acc;                                                                             \
      else if (c == 0) result.x = acc.x;                                                                           \
      else if (c == 1) result.y = acc.y;                                                                           \
      else result.z = acc.z;                                                                                       \
    }                                                                                                              \
    out[outOffset + 3 * v] = result.x;                                                                             \
    out[outOffset + 3 * v + 1] = result.y;                                                                         \
    out[outOffset + 3 * v + 2] = result.z;                                                                         \
  }
PPRT_RELIGHT_HAAR(pprt_relight_haar, ushort)
PPRT_RELIGHT_HAAR(pprt_relight_haar_wide, uint)
