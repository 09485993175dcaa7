// Area-weighted vertex normals (computeNormals, scene.h).
#include "scene/scene.h"

#include <cmath>

#include "scene/detail/build.h"

namespace pprt {

using detail::position;

// Also refreshes referenced / unreferencedVertices from the triangles, so they always agree.
void computeNormals(SceneData& s) {
  const size_t nv = s.vertexCount();
  std::vector<Vec3> sum(nv);
  std::vector<double> largest(nv, 0.0);  // the largest adjacent face, the fallback where faces cancel
  std::vector<Vec3> largestNormal(nv);
  s.referenced.assign(nv, 0);
  for (size_t t = 0; t < s.triangleCount(); ++t) {
    const uint32_t* tri = &s.triangles[3 * t];
    Vec3 pa = position(s, tri[0]);
    Vec3 c = cross(position(s, tri[1]) - pa, position(s, tri[2]) - pa);  // length = 2 * area
    double l = length(c);
    for (int k = 0; k < 3; ++k) {
      uint32_t v = tri[k];
      s.referenced[v] = 1;
      sum[v] += c;
      if (l > largest[v]) {
        largest[v] = l;
        largestNormal[v] = c / l;
      }
    }
  }
  s.normals.assign(3 * nv, 0.0f);
  s.unreferencedVertices = 0;
  for (size_t v = 0; v < nv; ++v) {
    if (!s.referenced[v]) {
      ++s.unreferencedVertices;
      continue;
    }
    double l = length(sum[v]);
    // "Undefined" includes a sum that is tiny against the faces it came from (near-cancelling).
    Vec3 n = l > 1e-12 * largest[v] && std::isfinite(l) ? sum[v] / l : largestNormal[v];
    for (int k = 0; k < 3; ++k) s.normals[3 * v + k] = float(n[k]);
  }
}

}  // namespace pprt
