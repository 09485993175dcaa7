// Internal to lib/scene: the limits a mesh must keep, the error a loader throws, and the steps that
// turn a polygon soup into a SceneData, shared by loadScene (import.cpp) and sceneFromArrays
// (scene.cpp).
#pragma once
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>

#include "scene/scene.h"

namespace pprt {
namespace detail {

// Most vertices a mesh may have: OpenMesh handles are int, our indices uint32.
constexpr uint64_t kMaxVertices = uint64_t(std::numeric_limits<int32_t>::max());
// Most corners of one polygon (a list count above this is a corrupt file, not a polygon).
constexpr uint64_t kMaxPolygonCorners = 1u << 20;

// Throws PPRT_ERROR_IO with "path: what".
[[noreturn]] void ioFail(const std::string& path, const std::string& what);

inline Vec3 position(const SceneData& s, uint32_t v) {
  return {s.positions[3 * size_t(v)], s.positions[3 * size_t(v) + 1], s.positions[3 * size_t(v) + 2]};
}

// Fan-triangulates one polygon into s.triangles, dropping degenerate triangles (repeated index or
// zero area in double precision). A polygon with fewer than 3 corners counts as one degenerate
// triangle, so every face of the input shows up in inputTriangles.
template <class Index> void addPolygon(SceneData& s, const Index* idx, size_t n) {
  if (n < 3) {
    ++s.inputTriangles;
    ++s.degenerateTriangles;
    return;
  }
  for (size_t k = 1; k + 1 < n; ++k) {
    uint32_t a = uint32_t(idx[0]), b = uint32_t(idx[k]), c = uint32_t(idx[k + 1]);
    ++s.inputTriangles;
    if (a == b || b == c || a == c) {
      ++s.degenerateTriangles;
      continue;
    }
    Vec3 pa = position(s, a);
    if (!(length(cross(position(s, b) - pa, position(s, c) - pa)) > 0)) {
      ++s.degenerateTriangles;
      continue;
    }
    s.triangles.insert(s.triangles.end(), {a, b, c});
  }
}

// Throws `code` naming the first vertex with a NaN or infinite coordinate.
void checkFinite(const SceneData& s, PPRTError code);

// Normals after the triangles are final: area-weighted, then the file's where it has a usable one
// (fileNormals may be null; has, if not null, says which vertices have one). Also fills
// spatialOrder.
void finishNormals(SceneData& s, const float* fileNormals, const uint8_t* has);

// Throws `code` when every triangle was dropped as degenerate.
void requireTriangles(const SceneData& s, PPRTError code);

} // namespace detail
} // namespace pprt
