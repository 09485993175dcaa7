// Environment maps (docs/design.md, "Environment maps"): loading (OpenEXR lat-long and cube, Radiance .hdr, .pfm), layouts
// (lat-long, OpenEXR cube, Debevec vertical cross, Debevec angular probe), rotation about +Y, and
// the projection onto level-r cells: the mean radiance of each cell, integrating the texels it
// covers with their exact solid angles.
#pragma once
#include <array>
#include <string>
#include <vector>

#include "core/common.h"

namespace pprt {

enum class EnvLayout { Constant, LatLong, Cube, Cross, Probe };
const char* envLayoutName(EnvLayout layout);
// "auto" -> false is returned and layout untouched; unknown names throw INVALID_ARGUMENT.
bool parseEnvLayout(const std::string& name, EnvLayout* layout);

struct EnvironmentMap {
  EnvLayout layout = EnvLayout::Constant;
  std::array<float, 3> constant{{0, 0, 0}};
  int width = 0, height = 0;     // texels of the whole image
  std::vector<float> rgb;        // 3 per texel, row 0 first (top of the image)
  double rotateDegrees = 0;      // about +Y, applied to directions
  double scale = 1;              // radiance factor
  std::string path;              // the file, or "constant:R,G,B"
};

// spec: "constant:R,G,B", "sky" (the embedded default sky) or a path (.exr, .hdr, .pfm). layout "auto" picks from the file's
// envmap attribute or the aspect ratio (2:1 lat-long, 1:6 cube, 3:4 cross, 1:1 probe).
// Throws pprt::Error(PPRT_ERROR_IO / INVALID_ARGUMENT) naming the file and the problem (missing,
// not a supported image, truncated, zero size, NaN/Inf/negative texels).
EnvironmentMap loadEnvironment(const std::string& spec, const std::string& layout = "auto");

// The embedded default sky (spec "sky"): a procedural lat-long map with a soft sun.
EnvironmentMap defaultSky();

// Mean radiance over each level-r cell: 3 floats per cell ([cell][rgb]), scale applied.
std::vector<float> projectEnvironment(const EnvironmentMap& env, int level);

// Radiance seen in direction d (unit, world frame), bilinear; for backgrounds and previews.
std::array<float, 3> lookupEnvironment(const EnvironmentMap& env, const Vec3& d);

// As loadEnvironment, but clampInvalid = true replaces NaN, -Inf and negative texels by 0 and +Inf
// by the largest finite texel instead of throwing (clamping is the user's choice).
EnvironmentMap loadEnvironment(const std::string& spec, const std::string& layout, bool clampInvalid);

// Levels 0..maxLevel from one pass, [level][cell][rgb]. Every level is the solid-angle-weighted mean
// of its children exactly (to float rounding), here and across calls as long as maxLevel <= 5:
// projectEnvironment(env, r) is projectEnvironmentLevels(env, max(r, 5))[r].
std::vector<std::vector<float>> projectEnvironmentLevels(const EnvironmentMap& env, int maxLevel);

// Layout mappings, world frame (rotation applied), for tests and previews. Pixel coordinates are of
// the whole image, x right and y down, with texel (i, j)'s centre at (i, j) (OpenEXR's convention)
// in every layout. Both throw INVALID_ARGUMENT for a constant map.
Vec3 environmentPixelDirection(const EnvironmentMap& env, double x, double y);
void environmentDirectionPixel(const EnvironmentMap& env, const Vec3& d, double* x, double* y);

} // namespace pprt
