// IR passes: T_b = diag(rho) * A * T_{b-1}, applied to one chunk of PPRT_IR_WIDTH cells at a time so
// the chunk of T_{b-1} (vertices x 64 floats) stays in cache across every row of A.
#ifndef PPRT_EMBEDDED
#include "pprt_shared.h"
#endif

// Chunk widths: 64 cells (four float16 accumulators; lib/transport/bake.h's kIrWidth must match),
// and 16 for levels of at most 16 cells (level 0: six cells), where a 64-wide chunk would be mostly
// padding. The padding adds exact zeros, so both widths give the same bits.
#define PPRT_IR_WIDTH 64
#define PPRT_IR_VECS_64(X) X(0) X(1) X(2) X(3)
#define PPRT_IR_SUM_64 ((a0 + a1) + (a2 + a3))
#define PPRT_IR_VECS_16(X) X(0)
#define PPRT_IR_SUM_16 (a0)

#define PPRT_IR_ZERO(k) float16 a##k = (float16)(0.0f);
#define PPRT_IR_FMA(k) a##k += w * vload16(k, p);
#define PPRT_IR_SCALE(k) a##k *= rho;
#define PPRT_IR_STORE(k) vstore16(a##k, k, dst);
#define PPRT_IR_ADD(k) vstore16(vload16(k, t) + a##k, k, t);
#define PPRT_IR_COPY(k) a##k = vload16(k, src); vstore16(a##k, k, dst);
#define PPRT_IR_RELOAD(k) a##k = vload16(k, dst);

// One bounce of one channel. One work-item per row of A (a vertex with occluded, front-facing hits);
// independent float16 accumulators: PoCL does not vectorise a scalar loop over columns but does
// emit these as vectors. prev and cur are chunk buffers [channel][vertex][WIDTH]; a launch per
// channel streams one channel's prev plane (vertices x 64 floats, ~9 MiB for the bunny), which
// stays in cache. cur's rows outside A stay zero. The bounce is also added to the transport's
// columns chunkStart..chunkStart+width, and each row's energy (sum over the chunk) is written for
// the adaptive stop. Chunk buffers hold vertex rows by slot: cols[] are slots, rowVertex[r] is the
// row's vertex (albedo, transport) and rowSlot[r] its slot (cur). The second gathers a chunk of
// T0 from the transport into slot order (slot i = vertex order[i]), zero past width, in float16
// when the chunk is whole, and sums each row (the chunk's energy, for the adaptive stop).
#define PPRT_IR_KERNELS(CHANNEL, GATHER, WIDTH, VECS, SUM)                                                          \
  __kernel void CHANNEL(__global const uint* rowPtr, __global const uint* cols, __global const float* vals,       \
                        __global const uint* rowVertex, uint rows, uint vertices, uint channel,                   \
                        __global const float* albedo, __global const float* prev, __global float* cur,            \
                        __global float* transport, uint cells, uint chunkStart, uint width,                       \
                        __global float* energy, __global const uint* rowSlot) {                                   \
    uint r = get_global_id(0);                                                                                    \
    if (r >= rows) return;                                                                                        \
    uint v = rowVertex[r];                                                                                        \
    uint begin = rowPtr[r], end = rowPtr[r + 1];                                                                  \
    __global const float* src = prev + (ulong)channel * vertices * WIDTH;                                         \
    VECS(PPRT_IR_ZERO)                                                                                            \
    for (uint e = begin; e < end; ++e) {                                                                          \
      float w = vals[e];                                                                                          \
      __global const float* p = src + (ulong)cols[e] * WIDTH;                                                     \
      VECS(PPRT_IR_FMA)                                                                                           \
    }                                                                                                             \
    float rho = albedo[3 * v + channel];                                                                          \
    VECS(PPRT_IR_SCALE)                                                                                           \
    __global float* dst = cur + ((ulong)channel * vertices + rowSlot[r]) * WIDTH;                                 \
    VECS(PPRT_IR_STORE)                                                                                           \
    __global float* t = transport + ((ulong)channel * vertices + v) * cells + chunkStart;                         \
    if (width == WIDTH) {                                                                                         \
      VECS(PPRT_IR_ADD)                                                                                           \
    } else {                                                                                                      \
      for (uint k = 0; k < width; ++k) t[k] += dst[k];                                                            \
    }                                                                                                             \
    float16 s = SUM;                                                                                              \
    float8 s8 = s.lo + s.hi;                                                                                      \
    float4 s4 = s8.lo + s8.hi;                                                                                    \
    energy[(ulong)channel * rows + r] = (s4.x + s4.y) + (s4.z + s4.w);                                            \
  }                                                                                                               \
  __kernel void GATHER(__global const float* transport, uint cells, uint chunkStart, uint width,                  \
                       __global const uint* order, uint vertices, uint rows, __global float* chunk,               \
                       __global float* sums) {                                                                    \
    uint r = get_global_id(0);                                                                                    \
    if (r >= rows) return;                                                                                        \
    uint channel = r / vertices, slot = r - channel * vertices;                                                   \
    __global const float* src = transport + ((ulong)channel * vertices + order[slot]) * cells + chunkStart;       \
    __global float* dst = chunk + (ulong)r * WIDTH;                                                               \
    VECS(PPRT_IR_ZERO)                                                                                            \
    if (width == WIDTH) {                                                                                         \
      VECS(PPRT_IR_COPY)                                                                                          \
    } else {                                                                                                      \
      for (uint k = 0; k < WIDTH; ++k) dst[k] = k < width ? src[k] : 0.0f;                                        \
      VECS(PPRT_IR_RELOAD)                                                                                        \
    }                                                                                                             \
    float16 s = SUM;                                                                                              \
    float8 s8 = s.lo + s.hi;                                                                                      \
    float4 s4 = s8.lo + s8.hi;                                                                                    \
    sums[r] = (s4.x + s4.y) + (s4.z + s4.w);                                                                      \
  }

PPRT_IR_KERNELS(pprt_ir_channel, pprt_gather_chunk, 64, PPRT_IR_VECS_64, PPRT_IR_SUM_64)
PPRT_IR_KERNELS(pprt_ir_channel_16, pprt_gather_chunk_16, 16, PPRT_IR_VECS_16, PPRT_IR_SUM_16)
