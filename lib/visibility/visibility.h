// Visibility (docs/design.md, "Visibility"): Embree rays from every referenced vertex over a level's
// cells, only for cells above the horizon, multithreaded over vertices. Produces the sparse
// intersection matrix I (occluded entries only), the occlusion bit mask the DS kernel reads, and the
// merged IR operator A. The library's header for the stage; the pieces live in
//   bvh.h        SceneBvh: the Embree scene, ray origins, triangle records (bvh.cpp) and the
//                near fields (near_field.cpp)
//   result.h     Visibility: I, the mask, A, the straddling cells
//   join.h       VisibilityBlock and joinBlocks: a level's rows from blocks of vertices (join.cpp)
//   trace.cpp    computeVisibility, with the cells' horizon classes from cell_classes.cpp
#pragma once
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "scene/scene.h"
#include "sphere/cells.h"
#include "visibility/bvh.h"
#include "visibility/join.h"
#include "visibility/result.h"

namespace pprt {

// How the side of a hit is judged (docs/design.md, "Back faces", docs/back_faces.md). A hit on the
// back side occludes and reflects nothing; a hit on the front side reflects (IR interpolates T_{b-1}).
//   Shading (default): by the shading normal at the hit, the barycentric blend of the hit
//     triangle's vertex normals: front when the direction back to the ray's origin lies in its upper
//     hemisphere (as Mitsuba and pbrt judge a one-sided diffuse surface). On a closed mesh, grazing
//     hits in creases that land below the blended normal reflect nothing (energy is lost).
//   Winding: by the hit triangle's winding, its geometric normal (p1 - p0) x (p2 - p0): front when
//     the ray meets it from the side that normal points to. Energy-conserving on a closed,
//     consistently wound mesh (a white furnace gives L everywhere).
enum class BackFaceRule : uint8_t { Shading = 0, Winding = 1 };
const char* backFaceRuleName(BackFaceRule rule);         // "shading", "winding"
bool parseBackFaceRule(const std::string& name, BackFaceRule* rule);  // false for an unknown name

struct VisibilityOptions {
  int level = 4;
  int threads = 1;
  bool skipHorizon = true;  // no rays for cells with F = 0
  // The side of a hit (BackFaceRule). A previous level's reused entries carry its rule's answer:
  // trace every level of one bake with the same rule.
  BackFaceRule backFaces = BackFaceRule::Shading;
  const Visibility* previous = nullptr;  // level-1 result whose rays are reused, or null
  // Only vertices in [vertexBegin, vertexEnd) are traced (others get empty rows): the unit of work
  // a cluster worker is handed. Its rows go back into the whole level through joinBlocks.
  size_t vertexBegin = 0, vertexEnd = SIZE_MAX;
  // Progress: (vertices done, total); return false to cancel (throws CANCELLED).
  std::function<bool(int64_t, int64_t)> progress;
  std::atomic<int64_t>* raysTraced = nullptr;  // optional: incremented as blocks finish
  // Rows of A are merged with a dense per-thread accumulator up to this many vertices, by a stable
  // sort above (the same sums; tests lower it to compare the two).
  size_t denseMergeMaxVertices = size_t(4) << 20;
  // false: I's entries are counted (rowStart) but not stored, for a level whose rays nothing reuses
  // (the last level of a bake): the mask and A are all DS and IR read.
  bool keepEntries = true;
  // A 16-ray packet predicted to be mostly blocked gets one closest-hit query instead of an
  // occlusion query and then a closest-hit query per blocked ray: with a parent level
  // (options.previous), when at least closestHitParentMin of its rays had a blocked parent ray;
  // without, when the vertex's previous packet had at least closestHitPacketMin blocked rays; at
  // level 0, whose packets span several vertices and have no history, always (up to 16).
  // Embree answers each ray the same either way, so this changes only the time (the defaults are
  // the measured best on the bunny, with near fields). Tests set 1 (nearly every packet) and 17
  // (none) to check that.
  int closestHitParentMin = 2;
  int closestHitPacketMin = 4;
  // Rays in a vertex's free near field (SceneBvh::prepareNearFields) start past it: the same
  // answers in less time. Used from level 1 on (level 0's few rays do not repay finding the near
  // fields), over the whole mesh only (not for a cluster task's vertex range), and never for a
  // level-0 sample, so a progressive bake traces each direction as a one-shot bake does.
  bool nearField = true;
  // The join hands the blocks' freed memory back to the system as it goes (keeping the peak low).
  // A progressive bake turns that off for a level before its last: the next level reuses the
  // pages at once, and returning and faulting them back in costs time.
  bool releaseMemory = true;
  // The blocks take the vertices in the scene's spatial order (whole-mesh traces only; a cluster
  // task's range stays in index order): a block's rays then leave from one small patch of the
  // surface and the BVH nodes they visit stay in cache, and the join puts every row back at its
  // vertex, so the result is the same. A progressive bake uses it for the levels before its last:
  // at the last, where the peak comes, the scattered join and the heap it leaves raise the peak
  // memory.
  bool spatialBlocks = false;
};

Visibility computeVisibility(const SceneData& scene, const SceneBvh& bvh, const VisibilityOptions& options);

} // namespace pprt
