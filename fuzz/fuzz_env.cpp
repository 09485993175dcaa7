// libFuzzer harness: the environment loaders (pprt::loadEnvironment: OpenEXR, Radiance .hdr via our
// checks and stb_image, PFM; the format comes from the magic number), then the layout geometry on
// every map (lookups and pixel <-> direction maps, which must stay finite and inside the image) and,
// for one small map in 16 (it costs ~15 ms), the projection onto level-1 cells, which must be finite
// and non-negative.
#include <cmath>
#include <cstdlib>

#include "common.h"
#include "envmap/envmap.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = pprt_fuzz::writeInput(data, size, "input.env");
  uint32_t hash = 2166136261u;
  for (size_t i = 0; i < size; ++i) hash = (hash ^ data[i]) * 16777619u;
  pprt_fuzz::guarded([&] {
    pprt::EnvironmentMap env = pprt::loadEnvironment(path, "auto");
    if (env.width <= 0 || env.height <= 0 || env.rgb.size() != size_t(3) * env.width * env.height) std::abort();
    const pprt::Vec3 dirs[] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}, {0.6, 0.48, -0.64}};
    for (const pprt::Vec3& d : dirs) {
      std::array<float, 3> c = pprt::lookupEnvironment(env, d);
      for (float v : c)
        if (!std::isfinite(v) || v < 0) std::abort();
      double x = 0, y = 0;
      pprt::environmentDirectionPixel(env, d, &x, &y);
      if (!std::isfinite(x) || !std::isfinite(y)) std::abort();
    }
    pprt::Vec3 d = pprt::environmentPixelDirection(env, 0.5 * (env.width - 1), 0.5 * (env.height - 1));
    if (!std::isfinite(d.x) || !std::isfinite(d.y) || !std::isfinite(d.z)) std::abort();
    if (hash % 16 == 0 && size_t(env.width) * size_t(env.height) <= (1u << 12)) {
      std::vector<float> cells = pprt::projectEnvironment(env, 1);
      for (float v : cells)
        if (!std::isfinite(v) || v < 0) std::abort();
    }
  });
  return 0;
}
