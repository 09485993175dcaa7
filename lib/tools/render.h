// Pictures (docs/design.md): the relit mesh seen from a pinhole camera (primary visibility by
// Embree, per-vertex radiance interpolated with the hit's barycentrics, the environment as the
// background) and lat-long previews of an environment and of its projection onto level-r cells.
// Images are 3 floats (linear RGB) per pixel, row 0 at the top (tools/image.h turns them into files).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "core/common.h"
#include "envmap/envmap.h"
#include "transport/bake.h"

namespace pprt {

struct Camera {
  Vec3 position, target, up{0, 1, 0};
  double fovDegrees = 30;  // vertical
};

// Looks at the centre of the bounding box of the referenced vertices from azimuth (degrees about +Y:
// 0 = from +Z, 90 = from +X, OpenEXR's longitude) and elevation (degrees above the XZ plane).
// distance <= 0: the smallest distance at which all eight box corners fit in the frame (aspect =
// width / height), with a small margin.
Camera defaultCamera(const std::vector<float>& positions, const std::vector<uint32_t>& triangles, double azimuthDeg,
                     double elevationDeg, double distance, double fovDeg, double aspect);

// Renders t's mesh with per-vertex radiance vertexRgb (3 per vertex). background: null = black.
// samples: per-axis supersampling (samples^2 rays on a regular grid per pixel). rgb: 3*w*h floats;
// coverage: null or w*h floats, the fraction of a pixel's rays that hit the mesh. Every pixel is
// computed on its own in a fixed order, so the result does not depend on the thread count.
void renderTransport(const Transport& t, const float* vertexRgb, const EnvironmentMap* background, const Camera& cam,
                     int width, int height, int samples, float* rgb, float* coverage);

// Direction of preview pixel (x, y) of a width x height lat-long image: Imf::LatLongMap::direction
// with the data window (0, 0)-(width-1, height-1).
Vec3 latLongPixelDirection(int width, int height, double x, double y);
// Lat-long preview: level < 0 samples the map (lookupEnvironment); level >= 0 shows the mean radiance
// of the level-r cell containing each pixel's direction (projectEnvironment + directionToCell).
void renderEnvironmentPreview(const EnvironmentMap& env, int level, int width, int height, float* rgb);

}  // namespace pprt
