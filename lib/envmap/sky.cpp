// The embedded default sky ("sky"): a procedural lat-long map, so the demo needs no data files.
// A blue zenith fading to a bright horizon, a darker ground, and a soft sun 35 degrees up.
#include <cmath>

#include "envmap/envmap.h"

namespace pprt {

EnvironmentMap defaultSky() {
  EnvironmentMap env;
  env.layout = EnvLayout::LatLong;
  env.width = 512;
  env.height = 256;
  env.path = "sky";
  env.rgb.resize(size_t(3) * env.width * env.height);
  const Vec3 sun = normalize(Vec3(std::sin(0.6) * std::cos(0.61), std::sin(0.61), std::cos(0.6) * std::cos(0.61)));
  for (int y = 0; y < env.height; ++y) {
    for (int x = 0; x < env.width; ++x) {
      // OpenEXR lat-long convention: pixel centres at integers, row 0 = +Y, centre column = +Z.
      double lon = (0.5 - double(x) / (env.width - 1)) * 2 * kPi, lat = (0.5 - double(y) / (env.height - 1)) * kPi;
      Vec3 d(std::sin(lon) * std::cos(lat), std::sin(lat), std::cos(lon) * std::cos(lat));
      float r, g, b;
      if (d.y >= 0) {
        double t = std::pow(1.0 - d.y, 3.0);  // horizon glow
        r = float(0.25 + 0.85 * t), g = float(0.45 + 0.7 * t), b = float(1.0 + 0.3 * t);
      } else {
        double t = std::min(1.0, -d.y * 4);
        r = float(0.35 - 0.15 * t), g = float(0.3 - 0.13 * t), b = float(0.25 - 0.1 * t);
      }
      double angle = std::acos(std::max(-1.0, std::min(1.0, dot(d, sun))));
      double glow = std::exp(-std::pow(angle / 0.05, 2.0)) * 1500.0;  // ~3 degree soft sun, about 3x the sky's irradiance
      float* p = &env.rgb[(size_t(y) * env.width + x) * 3];
      p[0] = r + float(glow * 1.0);
      p[1] = g + float(glow * 0.9);
      p[2] = b + float(glow * 0.75);
    }
  }
  return env;
}

} // namespace pprt
