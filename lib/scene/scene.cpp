// SceneData's own functions, sceneFromArrays, and the steps both it and loadScene (import.cpp) take
// to build a scene (detail/build.h). Normals are in normals.cpp, the spatial order in
// spatial_order.cpp, the file scans in scan_*.cpp.
#include "scene/scene.h"

#include <algorithm>
#include <cmath>

#include "scene/detail/build.h"

namespace pprt {

namespace detail {

void ioFail(const std::string& path, const std::string& what) { fail(PPRT_ERROR_IO, path + ": " + what); }

void checkFinite(const SceneData& s, PPRTError code) {
  for (size_t v = 0; v < s.vertexCount(); ++v)
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(s.positions[3 * v + k]))
        fail(code, s.source + ": vertex " + std::to_string(v) + " has a non-finite coordinate");
}

// Normals after the triangles are final: area-weighted, then the file's where it has a usable one.
void finishNormals(SceneData& s, const float* fileNormals, const uint8_t* has) {
  computeNormals(s);
  computeSpatialOrder(s);
  s.fileNormals = false;
  if (!fileNormals) return;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    if (!s.referenced[v] || (has && !has[v])) continue;
    Vec3 n(fileNormals[3 * v], fileNormals[3 * v + 1], fileNormals[3 * v + 2]);
    double l = length(n);
    if (!(l > 0) || !std::isfinite(l)) continue;  // zero or broken: keep the recomputed one
    n = n / l;
    for (int k = 0; k < 3; ++k) s.normals[3 * v + k] = float(n[k]);
    s.fileNormals = true;
  }
}

void requireTriangles(const SceneData& s, PPRTError code) {
  if (s.triangles.empty())
    fail(code, s.source + ": all " + std::to_string(s.inputTriangles) + " triangles are degenerate (no usable faces)");
}

} // namespace detail

using namespace detail;

double SceneData::diagonal() const {
  const bool all = referenced.size() != vertexCount();
  double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  bool any = false;
  for (size_t v = 0; v < vertexCount(); ++v) {
    if (!all && !referenced[v]) continue;
    any = true;
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], double(positions[3 * v + k]));
      hi[k] = std::max(hi[k], double(positions[3 * v + k]));
    }
  }
  if (!any) return 0.0;
  return std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                   (hi[2] - lo[2]) * (hi[2] - lo[2]));
}

bool SceneData::greyAlbedo() const {
  for (size_t i = 0; i + 2 < albedo.size(); i += 3)
    if (albedo[i] != albedo[i + 1] || albedo[i] != albedo[i + 2]) return false;
  return true;
}

SceneData sceneFromArrays(const float* positions, size_t vertexCount, const uint32_t* triangles,
                          size_t triangleCount, const float* normals, const std::string& source) {
  const PPRTError code = PPRT_ERROR_INVALID_ARGUMENT;
  if (vertexCount == 0) fail(code, source + ": no vertices");
  if (triangleCount == 0) fail(code, source + ": no triangles");
  if (!positions) fail(code, source + ": positions is null");
  if (!triangles) fail(code, source + ": triangles is null");
  if (vertexCount > kMaxVertices) fail(code, source + ": too many vertices (" + std::to_string(vertexCount) + ")");
  SceneData s;
  s.source = source;
  s.positions.assign(positions, positions + 3 * vertexCount);
  checkFinite(s, code);
  for (size_t t = 0; t < triangleCount; ++t)
    for (int k = 0; k < 3; ++k)
      if (triangles[3 * t + k] >= vertexCount)
        fail(code, source + ": triangle " + std::to_string(t) + " references vertex " +
                       std::to_string(triangles[3 * t + k]) + ", out of range (" + std::to_string(vertexCount) +
                       " vertices)");
  s.triangles.reserve(3 * triangleCount);
  for (size_t t = 0; t < triangleCount; ++t) addPolygon(s, triangles + 3 * t, 3);
  requireTriangles(s, code);
  finishNormals(s, normals, nullptr);
  s.albedo.assign(3 * vertexCount, 0.8f);
  return s;
}


}  // namespace pprt
