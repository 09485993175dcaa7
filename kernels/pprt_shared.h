/* Host/device shared math (docs/design.md). Valid as OpenCL C 1.2 and as C++17, so the kernels and the
 * host tests evaluate the very same formula: on the host the functions are templates (double for
 * the reference, float to reproduce the kernels' rounding), in OpenCL they are plain float.
 * Keep function bodies to the C99 subset both languages accept (no references, no auto, no
 * std::, literals with an f suffix so OpenCL devices without fp64 never see a double). */
#ifndef PPRT_SHARED_H
#define PPRT_SHARED_H

#ifdef __OPENCL_VERSION__
#define PPRT_TEMPLATE
#define PPRT_REAL float
/* static: under C99 inline rules a plain `inline` has no external definition, so a compiler that
 * does not inline a call (e.g. -cl-opt-disable) may fail to link it. PoCL copes either way. */
#define PPRT_INLINE static inline
#else
#include <cmath>
#define PPRT_TEMPLATE template <typename PPRT_REAL>
#define PPRT_INLINE inline
/* Unqualified calls must pick the float overloads when PPRT_REAL = float. */
using std::sqrt;
using std::atan2;
using std::fabs;
#endif

/* Vertex slots for the clipped cell. A convex quad cut by a plane through the origin keeps at most 5
 * vertices; 6 is the bound of the loop itself (2 kept + 4 crossings), so rounding in a degenerate
 * case can never write past the array. */
#define PPRT_CLIP_MAX_VERTICES 6

/* F(N, cell) = integral over the cell of max(0, w.N) dw, exact.
 * c: the cell's 4 unit corners (x, y, z each) in order around the cell; (nx, ny, nz): unit normal.
 * The cell is a spherical quad with great-circle edges, i.e. the cone over the corners, so clipping
 * the corner polygon against N.x >= 0 (Sutherland-Hodgman on 3D points; the plane passes through the
 * apex, so the clipped cone is the cone over the clipped polygon) gives the part above the horizon.
 * Lambert's formula on that polygon: E = 1/2 sum_i theta_i (u_i . N), with theta_i u_i computed as
 * atan2(|c|, v_i.v_{i+1}) / |c| * c, c = v_i x v_{i+1}: acos(v_i.v_{i+1}) would lose most digits for
 * small cells in float. The sign follows the winding, so the magnitude is returned. */
PPRT_TEMPLATE PPRT_INLINE PPRT_REAL pprt_clipped_cosine(const PPRT_REAL c[12], PPRT_REAL nx, PPRT_REAL ny,
                                                         PPRT_REAL nz) {
  const PPRT_REAL zero = (PPRT_REAL)0.0f;
  PPRT_REAL p[3 * PPRT_CLIP_MAX_VERTICES];
  PPRT_REAL d[4];
  int m = 0;
  int anyAbove = 0;
  int i;
  PPRT_REAL sum = zero;
  for (i = 0; i < 4; ++i) {
    d[i] = c[3 * i] * nx + c[3 * i + 1] * ny + c[3 * i + 2] * nz;
    anyAbove |= d[i] > zero;
  }
  for (i = 0; i < 4; ++i) {
    int j = (i + 1) & 3;
    PPRT_REAL di = d[i];
    PPRT_REAL dj = d[j];
    if (di >= zero) {
      p[3 * m] = c[3 * i];
      p[3 * m + 1] = c[3 * i + 1];
      p[3 * m + 2] = c[3 * i + 2];
      ++m;
    }
    /* Strict sign change only: a corner exactly on the plane is kept above and never duplicated as
     * an intersection, and t stays inside (0, 1). */
    if ((di > zero && dj < zero) || (di < zero && dj > zero)) {
      PPRT_REAL t = di / (di - dj);
      PPRT_REAL qx = c[3 * i] + t * (c[3 * j] - c[3 * i]);
      PPRT_REAL qy = c[3 * i + 1] + t * (c[3 * j + 1] - c[3 * i + 1]);
      PPRT_REAL qz = c[3 * i + 2] + t * (c[3 * j + 2] - c[3 * i + 2]);
      PPRT_REAL inv = (PPRT_REAL)1.0f / sqrt(qx * qx + qy * qy + qz * qz);
      p[3 * m] = qx * inv;
      p[3 * m + 1] = qy * inv;
      p[3 * m + 2] = qz * inv;
      ++m;
    }
  }
  /* Fewer than 3 vertices, or only corners lying on the plane: nothing above the horizon. */
  if (m < 3 || !anyAbove) return zero;
  for (i = 0; i < m; ++i) {
    int k = (i + 1 == m) ? 0 : i + 1;
    PPRT_REAL ax = p[3 * i], ay = p[3 * i + 1], az = p[3 * i + 2];
    PPRT_REAL bx = p[3 * k], by = p[3 * k + 1], bz = p[3 * k + 2];
    /* c = a x (b - a): the same vector as a x b, but the products are of size |b - a| instead of 1,
     * so for a small cell c is accurate to a relative epsilon rather than epsilon / |b - a|. The
     * terms below cancel to a sum of size |b - a|^2; this keeps float at ~eps/h relative instead
     * of ~eps/h^2 (6e-4 -> 1e-5 at level 7). */
    PPRT_REAL ex = bx - ax, ey = by - ay, ez = bz - az;
    PPRT_REAL cx = ay * ez - az * ey;
    PPRT_REAL cy = az * ex - ax * ez;
    PPRT_REAL cz = ax * ey - ay * ex;
    PPRT_REAL s = sqrt(cx * cx + cy * cy + cz * cz);
    /* theta / sin(theta) -> 1 as the edge vanishes (an intersection rounded onto a corner). */
    PPRT_REAL f = s > zero ? atan2(s, ax * bx + ay * by + az * bz) / s : (PPRT_REAL)1.0f;
    sum += f * (cx * nx + cy * ny + cz * nz);
  }
  return (PPRT_REAL)0.5f * fabs(sum);
}

#endif /* PPRT_SHARED_H */
