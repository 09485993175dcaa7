// libFuzzer harness: the mesh loading path (pprt::loadScene: our pre-scans, OpenMesh's readers into
// the soup importer, validation, normals). The first byte picks the extension (PLY, OBJ, OFF, STL),
// the rest is the file. A loaded scene must be consistent: indices in range, finite unit normals.
#include <cmath>

#include "common.h"
#include "scene/scene.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* const ext[] = {"ply", "obj", "off", "stl"};
  const std::string path = pprt_fuzz::writeInput(data + 1, size - 1, std::string("input.") + ext[data[0] & 3]);
  pprt_fuzz::guarded([&] {
    pprt::SceneData s = pprt::loadScene(path);
    const size_t nv = s.vertexCount();
    if (nv == 0 || s.triangles.empty() || s.normals.size() != 3 * nv || s.albedo.size() != 3 * nv) std::abort();
    for (uint32_t i : s.triangles)
      if (i >= nv) std::abort();
    for (float x : s.positions)
      if (!std::isfinite(x)) std::abort();
    for (size_t v = 0; v < nv; ++v) {
      double l = std::sqrt(double(s.normals[3 * v]) * s.normals[3 * v] + double(s.normals[3 * v + 1]) * s.normals[3 * v + 1] +
                           double(s.normals[3 * v + 2]) * s.normals[3 * v + 2]);
      if (s.referenced[v] && !(std::fabs(l - 1.0) < 1e-3)) std::abort();
    }
  });
  return 0;
}
