// DS pass: T0(x, j) = rho(x)/pi * V(x, w_j) * F(N, j) with the exact clipped-cosine integral F.
#ifndef PPRT_EMBEDDED
#include "pprt_shared.h"
#endif

// One work-item per 16 cells of one vertex, in explicit float16 (PoCL vectorises it; it ran a
// per-cell version as scalar code). Dimension 0 runs over groups of 16 cells. vectorIrradiance
// is planar: x, y, z planes of cellsPadded (a multiple of 16) floats each. Transport layout:
// [channel][vertex][cell], or a chunk of it: cells [cellStart, cellStart + rowCells) into rows of
// rowCells (cellStart a multiple of 16; the whole transport: 0 and cells). F = max(0, N . W_j) is exact for cells wholly above the horizon and 0
// for cells wholly below (there N . W_j < 0); cells straddling it are rewritten by
// pprt_ds_horizon, enqueued after. A vertex with a zero normal (unreferenced) gets a zero row.
__kernel void pprt_ds(__global float* transport, uint cells, uint vertices, uint channels,
                      __global const float* normals, __global const float* albedo,
                      __global const float* vectorIrradiance, uint cellsPadded, __global const uint* occluded,
                      uint wordsPerRow, uint cellStart, uint rowCells) {
  uint group = get_global_id(0) + cellStart / 16, v = get_global_id(1);
  uint j0 = 16 * group;
  if (j0 >= cells || j0 >= cellStart + rowCells || v >= vertices) return;
  float nx = normals[3 * v], ny = normals[3 * v + 1], nz = normals[3 * v + 2];
  float16 wx = vload16(group, vectorIrradiance);
  float16 wy = vload16(group, vectorIrradiance + cellsPadded);
  float16 wz = vload16(group, vectorIrradiance + 2 * cellsPadded);
  float16 f = nx * wx + ny * wy + nz * wz;
  // The 16 cells' occlusion bits (j0 is a multiple of 16, so they lie in one word).
  uint word = occluded[(ulong)v * wordsPerRow + (j0 >> 5)] >> (j0 & 31);
  uint16 bits = ((uint16)(word) >> (uint16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)) & (uint16)(1u);
  float16 value = select(fmax(f, (float16)(0.0f)) * (float)M_1_PI, (float16)(0.0f), bits != (uint16)(0u));
  uint n = min(16u, min(cells, cellStart + rowCells) - j0);
  for (uint ch = 0; ch < channels; ++ch) {
    __global float* row = transport + ((ulong)ch * vertices + v) * rowCells + (j0 - cellStart);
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

// Lambert's term of the polygon edge a -> b for 16 lanes, as in pprt_clipped_cosine: theta/|c|
// times c . N with c = a x (b - a), theta = atan2(|c|, a . b).
static inline float16 pprt_edge_term16(float16 ax, float16 ay, float16 az, float16 bx, float16 by, float16 bz,
                                       float16 nx, float16 ny, float16 nz) {
  float16 ex = bx - ax, ey = by - ay, ez = bz - az;
  float16 cx = ay * ez - az * ey;
  float16 cy = az * ex - ax * ez;
  float16 cz = ax * ey - ay * ex;
  float16 s = sqrt(cx * cx + cy * cy + cz * cz);
  float16 f = select((float16)(1.0f), atan2(s, ax * bx + ay * by + az * bz) / s, s > (float16)(0.0f));
  return f * (cx * nx + cy * ny + cz * nz);
}

// The cells straddling the vertices' horizons (a CSR list per vertex, flattened): the exact clipped
// polygon. One work-item per 16 consecutive (vertex, cell) entries of the flat list, whatever
// their vertices (a vertex has ~4 straddling cells at level 0, ~70 at level 4: lanes stay full), in
// explicit float16: pprt_clipped_cosine's Sutherland-Hodgman clip and Lambert sum, branch-free.
// The clipped polygon's candidate vertices come in a fixed order (corner 0, the crossing on edge
// 0-1, corner 1, ...), so each lane keeps the last vertex it emitted and adds the edge to the next
// one: the same edges, summed in the same order, as the scalar loop (which PoCL left scalar, atan2
// calls and all). Each lane's arithmetic is its own, so a cell's value does not depend on which
// entries share its work-item.
__kernel void pprt_ds_horizon(__global float* transport, uint cells, uint vertices, uint channels,
                              __global const float* normals, __global const float* albedo,
                              __global const float* corners, __global const uint* occluded, uint wordsPerRow,
                              uint entries, __global const uint* straddleVertex, __global const uint* straddleCells,
                              uint cellStart, uint rowCells) {
  uint e0 = 16 * get_global_id(0);
  if (e0 >= entries) return;
  {
    uint n = min(16u, entries - e0);
    // Gather the lanes' corners and normals (lanes past n repeat the last entry; their results are dropped).
    float c[12][16], nl[3][16];
    uint cell[16], vert[16];
    int blockedLane[16];
    for (uint k = 0; k < 16; ++k) {
      uint e = e0 + min(k, n - 1);
      uint j = straddleCells[e], v = straddleVertex[e];
      cell[k] = j;
      vert[k] = v;
      blockedLane[k] = -(int)((occluded[(ulong)v * wordsPerRow + (j >> 5)] >> (j & 31)) & 1u);
      for (uint q = 0; q < 12; ++q) c[q][k] = corners[12 * j + q];
      for (uint q = 0; q < 3; ++q) nl[q][k] = normals[3 * v + q];
    }
    float16 nx = vload16(0, nl[0]), ny = vload16(0, nl[1]), nz = vload16(0, nl[2]);
    float16 px[4], py[4], pz[4], d[4];
    for (uint q = 0; q < 4; ++q) {
      px[q] = vload16(0, c[3 * q]);
      py[q] = vload16(0, c[3 * q + 1]);
      pz[q] = vload16(0, c[3 * q + 2]);
      d[q] = px[q] * nx + py[q] * ny + pz[q] * nz;
    }
    const float16 zero = (float16)(0.0f);
    int16 anyAbove = (d[0] > zero) | (d[1] > zero) | (d[2] > zero) | (d[3] > zero);
    float16 lastX = zero, lastY = zero, lastZ = zero, firstX = zero, firstY = zero, firstZ = zero, sum = zero;
    int16 haveLast = (int16)(0), count = (int16)(0);
#define PPRT_EMIT(QX, QY, QZ, EMIT)                                                                 \
  {                                                                                                 \
    int16 emit_ = (EMIT);                                                                           \
    float16 term_ = pprt_edge_term16(lastX, lastY, lastZ, (QX), (QY), (QZ), nx, ny, nz);           \
    sum += select(zero, term_, emit_ & haveLast);                                                   \
    int16 first_ = emit_ & ~haveLast;                                                               \
    firstX = select(firstX, (QX), first_);                                                          \
    firstY = select(firstY, (QY), first_);                                                          \
    firstZ = select(firstZ, (QZ), first_);                                                          \
    lastX = select(lastX, (QX), emit_);                                                             \
    lastY = select(lastY, (QY), emit_);                                                             \
    lastZ = select(lastZ, (QZ), emit_);                                                             \
    haveLast |= emit_;                                                                              \
    count -= emit_; /* emit_ is -1 where true */                                                   \
  }
    for (uint q = 0; q < 4; ++q) {
      uint r = (q + 1) & 3;
      float16 di = d[q], dj = d[r];
      PPRT_EMIT(px[q], py[q], pz[q], di >= zero)
      // Strict sign change only (see pprt_clipped_cosine).
      int16 crosses = ((di > zero) & (dj < zero)) | ((di < zero) & (dj > zero));
      float16 t = di / (di - dj);
      float16 qx = px[q] + t * (px[r] - px[q]);
      float16 qy = py[q] + t * (py[r] - py[q]);
      float16 qz = pz[q] + t * (pz[r] - pz[q]);
      float16 inv = (float16)(1.0f) / sqrt(qx * qx + qy * qy + qz * qz);
      PPRT_EMIT(qx * inv, qy * inv, qz * inv, crosses)
    }
#undef PPRT_EMIT
    // The closing edge, last -> first; fewer than 3 vertices or none above: nothing.
    sum += pprt_edge_term16(lastX, lastY, lastZ, firstX, firstY, firstZ, nx, ny, nz);
    int16 valid = anyAbove & (count >= (int16)(3)) & ~vload16(0, blockedLane);
    float16 value = select(zero, (float16)(0.5f) * fabs(sum) * (float)M_1_PI, valid);
    float out[16];
    vstore16(value, 0, out);
    for (uint ch = 0; ch < channels; ++ch)
      for (uint k = 0; k < n; ++k)
        transport[((ulong)ch * vertices + vert[k]) * rowCells + (cell[k] - cellStart)] = albedo[3 * vert[k] + ch] * out[k];
  }
}
