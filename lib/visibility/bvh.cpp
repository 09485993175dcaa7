// SceneBvh: the Embree scene of the kept triangles, centred on their bounding box, each vertex's
// ray origin, and the per-triangle records a hit reads. The near fields are in near_field.cpp.
#include "visibility/bvh.h"

#include <algorithm>
#include <string>

namespace pprt {

SceneBvh::SceneBvh(RTCDevice device, const SceneData& scene, RTCBuildQuality quality) {
  // Centre on the bounding box in double so a scene far from the origin keeps float precision.
  Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
  size_t nv = scene.vertexCount();
  for (size_t i = 0; i < nv; ++i) {
    if (!scene.referenced.empty() && !scene.referenced[i]) continue;
    for (int k = 0; k < 3; ++k) {
      double p = scene.positions[3 * i + k];
      (k == 0 ? lo.x : k == 1 ? lo.y : lo.z) = std::min(k == 0 ? lo.x : k == 1 ? lo.y : lo.z, p);
      (k == 0 ? hi.x : k == 1 ? hi.y : hi.z) = std::max(k == 0 ? hi.x : k == 1 ? hi.y : hi.z, p);
    }
  }
  if (lo.x > hi.x) lo = hi = Vec3();
  centre_ = (lo + hi) * 0.5;
  offset_ = 1e-5 * std::max(length(hi - lo), 1e-30);
  vertices_.resize(3 * nv + 1);  // Embree reads 16 bytes at a time: one spare float at the end
  for (size_t i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) vertices_[3 * i + k] = float(double(scene.positions[3 * i + k]) - centre_[k]);

  // Inset toward the 1-ring: the tangential part of (mean of incident triangle centroids - p),
  // scaled to the offset; then lifted by the offset along the normal. Summed relative to the centre,
  // so a translated scene (by an amount its coordinates carry exactly) gets the same origins.
  // Where the 1-ring is point-symmetric (a regular grid) the tangential part is rounding noise whose
  // direction is arbitrary, along the normal included, which could cancel the lift: it is used only
  // when it is more than 1e-6 of the ring's size.
  origins_.assign(3 * nv, 0.0);
  std::vector<double> ring(5 * nv, 0.0);  // centroid sum (3), count, sum of centroid distances
  auto rel = [&](uint32_t v, int k) { return double(scene.positions[3 * size_t(v) + size_t(k)]) - centre_[k]; };
  for (size_t t = 0; t < scene.triangleCount(); ++t) {
    const uint32_t* f = &scene.triangles[3 * t];
    double c[3];
    for (int k = 0; k < 3; ++k) {
      c[k] = (rel(f[0], k) + rel(f[1], k) + rel(f[2], k)) / 3.0;
      for (int i = 0; i < 3; ++i) ring[5 * f[i] + size_t(k)] += c[k];
    }
    for (int i = 0; i < 3; ++i) {
      ring[5 * f[i] + 3] += 1.0;
      ring[5 * f[i] + 4] += length(Vec3(c[0] - rel(f[i], 0), c[1] - rel(f[i], 1), c[2] - rel(f[i], 2)));
    }
  }
  for (size_t v = 0; v < nv; ++v) {
    const Vec3 p(rel(uint32_t(v), 0), rel(uint32_t(v), 1), rel(uint32_t(v), 2));
    Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
    Vec3 o = p + n * offset_;
    if (ring[5 * v + 3] > 0) {
      Vec3 d = Vec3(ring[5 * v], ring[5 * v + 1], ring[5 * v + 2]) / ring[5 * v + 3] - p;
      d = d - n * dot(d, n);
      const double size = ring[5 * v + 4] / ring[5 * v + 3];
      if (dot(d, d) > 1e-12 * size * size) o += normalize(d) * offset_;
    }
    origins_[3 * v] = o.x;
    origins_[3 * v + 1] = o.y;
    origins_[3 * v + 2] = o.z;
  }
  scene_ = rtcNewScene(device);
  if (!scene_) fail(PPRT_ERROR_EMBREE, "rtcNewScene failed");
  rtcSetSceneBuildQuality(scene_, quality);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices_.data(), 0,
                             3 * sizeof(float), nv);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, scene.triangles.data(), 0,
                             3 * sizeof(uint32_t), scene.triangleCount());
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene_, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene_);
  RTCError err = rtcGetDeviceError(device);
  if (err != RTC_ERROR_NONE) fail(PPRT_ERROR_EMBREE, "Embree scene build failed (error " + std::to_string(int(err)) + ")");
}

SceneBvh::~SceneBvh() {
  if (scene_) rtcReleaseScene(scene_);
}

const std::vector<SceneBvh::TriangleRecord>& SceneBvh::triangleRecords(const SceneData& scene) const {
  std::call_once(triangleRecordsOnce_, [&] {
    triangleRecords_.resize(scene.triangleCount());
    for (size_t t = 0; t < triangleRecords_.size(); ++t)
      for (int k = 0; k < 3; ++k) {
        const uint32_t v = scene.triangles[3 * t + size_t(k)];
        triangleRecords_[t].vertex[k] = v;
        for (int c = 0; c < 3; ++c) triangleRecords_[t].normal[3 * k + c] = scene.normals[3 * size_t(v) + size_t(c)];
      }
  });
  return triangleRecords_;
}

} // namespace pprt
