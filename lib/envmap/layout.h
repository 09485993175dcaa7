// Internal to lib/envmap: the geometry of each layout (texel footprints, their directions and exact
// solid angles, the inverse mapping), shared by lookup and projection. Conventions: SOURCES.md §2.
#pragma once
#include <array>
#include <vector>

#include "envmap/envmap.h"

namespace pprt {
namespace envmap_detail {

// Rotation about +Y by the map's rotateDegrees, right-handed: +90 degrees takes +Z to +X. A map
// direction m is seen in the world at toWorld(m).
struct Rotation {
  double c = 1, s = 0;
  explicit Rotation(double degrees);
  Vec3 toWorld(const Vec3& m) const { return {c * m.x + s * m.z, m.y, -s * m.x + c * m.z}; }
  Vec3 toMap(const Vec3& w) const { return {c * w.x - s * w.z, w.y, s * w.x + c * w.z}; }
};

// A patch is a rectangle of texels that maps continuously onto the sphere: the whole lat-long or
// probe image, or one cube face (of a cube or cross). Patch-local pixel coordinates (x right, y down)
// put texel (i, j)'s centre at (i, j), as OpenEXR does. A texel's footprint is [i-1/2, i+1/2] x
// [j-1/2, j+1/2] clipped to [lo, hi]^2: lat-long and OpenEXR cube maps have their edge texel
// centres on the seam, pole or face edge, so their edge texels are half texels; a cross face or
// probe is not clipped.
struct Patch {
  int x0 = 0, y0 = 0;  // first texel in the image
  int nx = 0, ny = 0;
  int face = -1;       // cube face (0..5, +X -X +Y -Y +Z -Z) for cube and cross patches
  double lo = 0, hi = 0;
  double loY = 0, hiY = 0;
};

class Geometry {
public:
  // Throws INVALID_ARGUMENT when the image size does not fit the layout.
  explicit Geometry(const EnvironmentMap& env);

  EnvLayout layout() const { return layout_; }
  int patchCount() const { return count_; }
  const Patch& patch(int p) const { return patches_[size_t(p)]; }

  // Unit direction (map frame, before rotation) of patch-local pixel position (x, y).
  Vec3 direction(int p, double x, double y) const;
  // Exact solid angle of the pixel-coordinate rectangle [x0, x1] x [y0, y1] of patch p (the probe's
  // is the midpoint rule: its texels are not bounded by simple curves).
  double solidAngle(int p, double x0, double x1, double y0, double y1) const;
  // False outside the probe's disc (r > 1); true everywhere else.
  bool inside(double x, double y) const;
  // Inverse of direction(): patch and patch-local pixel position of a map-frame direction.
  void toPixel(const Vec3& mapDir, int* p, double* x, double* y) const;
  // The largest texel solid angle (sets the sub-texel count of the projection).
  double maxTexelSolidAngle() const;
  // Whether image texel (x, y) can contribute to the map (face cells of a cross, the probe's disc).
  bool texelUsed(int x, int y) const;

private:
  EnvLayout layout_;
  int width_ = 0, height_ = 0, size_ = 0;  // size_: face size (cube, cross) or N (probe)
  // Fixed storage: lookupEnvironment builds a Geometry per call, so no heap allocation here.
  std::array<Patch, 6> patches_{};
  int count_ = 0;
};

// Bilinear lookup in a map direction (map frame, no scale): the kernel of lookupEnvironment.
std::array<double, 3> lookupMap(const EnvironmentMap& env, const Geometry& g, const Vec3& mapDir);

} // namespace envmap_detail
} // namespace pprt
