// Scene geometry as the bake sees it: positions, triangles, unit normals, albedo, and what loading
// found (unreferenced vertices, degenerate triangles). docs/design.md, "Meshes".
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/common.h"

namespace pprt {

struct SceneData {
  std::vector<float> positions;       // 3 per vertex, as given (output vertex i = input vertex i)
  std::vector<uint32_t> triangles;    // 3 per triangle, only the non-degenerate ones
  std::vector<float> normals;         // 3 per vertex, unit; (0,0,0) for unreferenced vertices
  std::vector<float> albedo;          // 3 per vertex, in [0, 1]
  std::vector<uint8_t> referenced;    // 1 per vertex: used by at least one kept triangle
  int64_t unreferencedVertices = 0;
  int64_t degenerateTriangles = 0;    // dropped: zero area or repeated index
  int64_t inputTriangles = 0;         // after triangulating polygons, before dropping
  bool fileNormals = false;           // normals came from the file
  bool fileColors = false;            // albedo came from per-vertex colours in the file
  std::string source;                 // the path, or "<arrays>"
  // The vertices in Morton order of their positions (spatialOrder[slot] = vertex): IR keeps its
  // per-vertex rows in this order, so rows of nearby surfaces are near in memory. Empty = identity.
  std::vector<uint32_t> spatialOrder;
  size_t vertexCount() const { return positions.size() / 3; }
  size_t triangleCount() const { return triangles.size() / 3; }
  // Bounding box diagonal of the referenced vertices (the scale for ray offsets).
  double diagonal() const;
  bool greyAlbedo() const;            // every vertex has r == g == b
};

// Reads PLY, OBJ, OFF, STL via OpenMesh, keeping vertex order. Throws pprt::Error(PPRT_ERROR_IO or
// INVALID_ARGUMENT) naming the file and the problem: missing, unreadable, no faces, NaN/Inf
// coordinates, out-of-range indices. Per-vertex colours in the file become the albedo (else 0.8).
SceneData loadScene(const std::string& path);

// From caller arrays (copied). normals may be null. Validates as loadScene does.
SceneData sceneFromArrays(const float* positions, size_t vertexCount, const uint32_t* triangles,
                          size_t triangleCount, const float* normals, const std::string& source = "<arrays>");

// Area-weighted vertex normals of the kept triangles; unreferenced vertices get (0,0,0).
void computeNormals(SceneData& scene);
// Fills scene.spatialOrder (the loaders do).
void computeSpatialOrder(SceneData& scene);

} // namespace pprt
