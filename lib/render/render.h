// Pictures (docs/design.md): the relit mesh seen from a pinhole camera (primary visibility by
// Embree, per-vertex radiance interpolated with the hit's barycentrics, the environment as the
// background), lat-long previews of an environment and of its projection onto level-r cells, and the
// image helpers the CLI needs: auto-exposure, sRGB tone mapping, bitmap-font labels, PNG and EXR.
// Images are 3 floats (linear RGB) or 3 bytes (sRGB) per pixel, row 0 at the top.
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

// EV mapping the 93rd percentile of luminance (Rec. 709) of pixels with coverage >= 0.5 (all pixels
// when coverage is null or none qualifies) to 0.55. 0 when that luminance is 0.
double autoExposure(const float* rgb, const float* coverage, size_t pixels);
// 8-bit sRGB of clamp(rgb * 2^ev, 0, 1), rounded to nearest.
void toneMapSrgb(const float* rgb, size_t pixels, double ev, uint8_t* out);
uint8_t linearToSrgb8(double v);
// Draws ASCII text with stb_easy_font, (x, y) the top-left corner, each font pixel scale x scale,
// clipped to the image. image null: only measures. Returns the text's size in pixels.
void drawText(uint8_t* image, int width, int height, int x, int y, int scale, const std::string& text,
              const uint8_t color[3], int* textWidth, int* textHeight);

// Atomic writes (temporary name in the same folder, then rename). PNG: 8-bit RGB via
// stb_image_write. EXR: linear float R, G, B (ZIP compression) via OpenEXR.
void writePng(const std::string& path, const uint8_t* rgb, int width, int height);
void writeExr(const std::string& path, const float* rgb, int width, int height);

// Image sizes accepted everywhere: 1..16384 a side, at most 2^28 pixels.
void checkImageSize(int width, int height);

}  // namespace pprt
