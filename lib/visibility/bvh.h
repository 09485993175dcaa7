// The scene as the tracer sees it: an Embree BVH of the kept triangles, each vertex's ray origin,
// its free near field (near_field.cpp) and per-triangle records for the hits.
#pragma once
#include <embree3/rtcore.h>

#include <cstddef>
#include <cstdint>
#include <mutex>
#include <vector>

#include "scene/scene.h"

namespace pprt {

// Embree BVH of a scene's kept triangles, centred on the bounding box (precision far from the origin).
class SceneBvh {
public:
  // quality: Embree's build quality; HIGH (spatial splits) traces faster, MEDIUM builds faster
  // (progressive bakes use it: the first level is published sooner).
  SceneBvh(RTCDevice device, const SceneData& scene, RTCBuildQuality quality = RTC_BUILD_QUALITY_HIGH);
  ~SceneBvh();
  SceneBvh(const SceneBvh&) = delete;
  SceneBvh& operator=(const SceneBvh&) = delete;
  RTCScene handle() const { return scene_; }
  Vec3 centre() const { return centre_; }
  double rayOffset() const { return offset_; }  // scene-relative: 1e-5 of the diagonal
  // Ray origin of a vertex (centred frame): lifted along its normal and moved the same distance
  // toward the centroid of its triangles, so a vertex on a crease of unwelded geometry (a box's
  // floor-wall edge with split vertices) starts inside its own face, not on the other face's plane.
  Vec3 origin(size_t v) const { return {origins_[3 * v], origins_[3 * v + 1], origins_[3 * v + 2]}; }
  // The near field of vertex v's rays: no triangle meets a ray from origin(v) in direction w (unit)
  // within distance nearRadius(v) when dot(n, w) > nearSine(v), n its normal (a sine above 1: no
  // such ray). Embree spends a large part of a ray's time in the small boxes around its origin;
  // such a ray can start at tnear = nearRadius(v) and gets the same answer. prepareNearFields
  // computes them for every vertex on first call (thread-safe; later calls return at once).
  void prepareNearFields(const SceneData& scene, int threads) const;
  float nearRadius(size_t v) const { return nearRadius_[v]; }
  float nearSine(size_t v) const { return nearSine_[v]; }
  // Per triangle of the scene, its vertex indices and normals side by side: a hit reads one record
  // (48 bytes) instead of the index triple and three scattered normals. Built on first call, once
  // for every level traced on this BVH (thread-safe).
  struct TriangleRecord {
    uint32_t vertex[3];
    float normal[9];
  };
  const std::vector<TriangleRecord>& triangleRecords(const SceneData& scene) const;

private:
  struct NearFieldScratch {  // one per thread: the candidates of one vertex's point query
    std::vector<uint32_t> prims;
    std::vector<float> corners;
  };
  void computeNearField(const SceneData& scene, size_t v, const double* corners, NearFieldScratch& scratch) const;
  RTCScene scene_ = nullptr;
  std::vector<float> vertices_;  // centred, 3 per vertex plus Embree's padding
  std::vector<double> origins_;  // 3 per vertex
  Vec3 centre_;
  double offset_ = 0;
  mutable std::vector<float> nearRadius_, nearSine_;  // per vertex, set by prepareNearFields
  mutable std::once_flag nearFieldsOnce_;
  mutable std::vector<TriangleRecord> triangleRecords_;
  mutable std::once_flag triangleRecordsOnce_;
};

} // namespace pprt
