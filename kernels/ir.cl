// IR passes: T_b = diag(rho) * A * T_{b-1}, applied to one chunk of PPRT_IR_WIDTH cells at a time so
// the chunk of T_{b-1} (vertices x 64 floats) stays in cache across every row of A.
#ifndef PPRT_EMBEDDED
#include "pprt_shared.h"
#endif

// Four float16 accumulators wide; lib/transport/bake.cpp's kIrWidth must match.
#define PPRT_IR_WIDTH 64

// One bounce of one channel. One work-item per row of A (a vertex with occluded, front-facing hits);
// four independent float16 accumulators: PoCL does not vectorise a scalar loop over columns but
// does emit these as vectors. prev and cur are chunk buffers [channel][vertex][64]; a launch per
// channel streams one channel's prev plane (vertices x 64 floats, ~9 MiB for the bunny), which
// stays in cache. cur's rows outside A stay zero. The bounce is also added to the transport's
// columns chunkStart..chunkStart+width, and each row's energy (sum over the chunk) is written for
// the adaptive stop.
__kernel void pprt_ir_channel(__global const uint* rowPtr, __global const uint* cols, __global const float* vals,
                              __global const uint* rowVertex, uint rows, uint vertices, uint channel,
                              __global const float* albedo, __global const float* prev, __global float* cur,
                              __global float* transport, uint cells, uint chunkStart, uint width,
                              __global float* energy) {
  uint r = get_global_id(0);
  if (r >= rows) return;
  uint v = rowVertex[r];
  uint begin = rowPtr[r], end = rowPtr[r + 1];
  __global const float* src = prev + (ulong)channel * vertices * PPRT_IR_WIDTH;
  float16 a0 = (float16)(0.0f), a1 = (float16)(0.0f), a2 = (float16)(0.0f), a3 = (float16)(0.0f);
  for (uint e = begin; e < end; ++e) {
    float w = vals[e];
    __global const float* p = src + (ulong)cols[e] * PPRT_IR_WIDTH;
    a0 += w * vload16(0, p);
    a1 += w * vload16(1, p);
    a2 += w * vload16(2, p);
    a3 += w * vload16(3, p);
  }
  float rho = albedo[3 * v + channel];
  a0 *= rho;
  a1 *= rho;
  a2 *= rho;
  a3 *= rho;
  __global float* dst = cur + ((ulong)channel * vertices + v) * PPRT_IR_WIDTH;
  vstore16(a0, 0, dst);
  vstore16(a1, 1, dst);
  vstore16(a2, 2, dst);
  vstore16(a3, 3, dst);
  __global float* t = transport + ((ulong)channel * vertices + v) * cells + chunkStart;
  if (width == PPRT_IR_WIDTH) {
    vstore16(vload16(0, t) + a0, 0, t);
    vstore16(vload16(1, t) + a1, 1, t);
    vstore16(vload16(2, t) + a2, 2, t);
    vstore16(vload16(3, t) + a3, 3, t);
  } else {
    for (uint k = 0; k < width; ++k) t[k] += dst[k];
  }
  float16 s = (a0 + a1) + (a2 + a3);
  float8 s8 = s.lo + s.hi;
  float4 s4 = s8.lo + s8.hi;
  energy[(ulong)channel * rows + r] = (s4.x + s4.y) + (s4.z + s4.w);
}

// Sum of each PPRT_IR_WIDTH-float row of a chunk buffer (the energy of the chunk of T0).
__kernel void pprt_row_sums(__global const float* buf, uint rows, __global float* out) {
  uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* p = buf + (ulong)r * PPRT_IR_WIDTH;
  float16 s = (vload16(0, p) + vload16(1, p)) + (vload16(2, p) + vload16(3, p));
  float8 s8 = s.lo + s.hi;
  float4 s4 = s8.lo + s8.hi;
  out[r] = (s4.x + s4.y) + (s4.z + s4.w);
}
