// Visibility (DESIGN §1-§2): Embree rays from every referenced vertex over a level's cells, only for
// cells above the horizon, multithreaded over vertices. Produces the sparse intersection matrix I
// (occluded entries only), the occlusion bit mask the DS kernel reads, and the merged IR operator A.
#pragma once
#include <embree3/rtcore.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "scene/scene.h"
#include "sphere/cells.h"

namespace pprt {

// Embree BVH of a scene's kept triangles, centred on the bounding box (precision far from the origin).
class SceneBvh {
public:
  // quality: Embree's build quality; HIGH (spatial splits) traces faster, MEDIUM builds ~2.5x faster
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

// How the side of a hit is judged (DESIGN §1, docs/how-it-works.md "Back faces"). A hit on the back
// side occludes and reflects nothing; a hit on the front side reflects (IR interpolates T_{b-1}).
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

// One occluded (vertex, cell) of I. prim = the hit triangle, or kBackFace when the hit surface faces
// away (it occludes and reflects nothing: surfaces are one-sided, judged by VisibilityOptions::backFaces).
struct OccludedEntry {
  uint32_t cell;
  uint32_t prim;
  float u, v;  // Embree barycentrics: hit = (1-u-v) p0 + u p1 + v p2
};
constexpr uint32_t kBackFace = 0xffffffffu;

// CSR sparse matrix over the rows that have entries (a vertex with no front-facing occluded ray has
// no row): A(rowVertex[r], cols[e]) = vals[e] for e in rowPtr[r]..rowPtr[r+1].
struct SparseRows {
  std::vector<uint32_t> rowVertex;
  std::vector<uint32_t> rowPtr{0};
  std::vector<uint32_t> cols;
  std::vector<float> vals;
  int64_t nnzBeforeMerge = 0;
  size_t rows() const { return rowVertex.size(); }
  size_t nnz() const { return cols.size(); }
};

struct VisibilityOptions {
  int level = 4;
  int threads = 1;
  bool skipHorizon = true;  // no rays for cells with F = 0
  // The side of a hit (BackFaceRule). A previous level's reused entries carry its rule's answer:
  // trace every level of one bake with the same rule.
  BackFaceRule backFaces = BackFaceRule::Shading;
  const struct Visibility* previous = nullptr;  // level-1 result whose rays are reused, or null
  // Only vertices in [vertexBegin, vertexEnd) are traced (others get empty rows): the unit of work
  // a cluster worker is handed. Partial results over disjoint ranges join with mergeVisibility.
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
  // level 0, whose packets span several vertices and have no history, always (up to 16; bunny:
  // level-0 trace 37 -> 29 ms, a third of its rays blocked).
  // Embree answers each ray the same either way, so this changes only the time (bunny: 4 saves ~18%
  // of level 4's trace; with near fields, whose tnear helps closest-hit queries most, 2 beats 4 by
  // 2-4% at levels 2-3 with a parent level, 4 beats 2 by ~3% at level 4 without). Tests set 1
  // (nearly every packet) and 17 (none) to check that.
  int closestHitParentMin = 2;
  int closestHitPacketMin = 4;
  // Rays in a vertex's free near field (SceneBvh::prepareNearFields) start past it: the same
  // answers in less time (bunny, level 3: 10-14% less trace time). Used from level 1 on (level 0's
  // few rays do not repay finding the near fields, ~30 ms on 2 threads), over the whole mesh only
  // (not for a cluster task's vertex range), and never for a level-0 sample, so a progressive bake
  // traces each direction as a one-shot bake does.
  bool nearField = true;
  // The join hands the blocks' freed memory back to the system as it goes (keeping the peak low).
  // A progressive bake turns that off for a level before its last: the next level reuses the
  // pages at once, and returning and faulting them back in cost ~25 ms by level 3.
  bool releaseMemory = true;
  // The blocks take the vertices in the scene's spatial order (whole-mesh traces only; a cluster
  // task's range stays in index order): a block's rays then leave from one small patch of the
  // surface and the BVH nodes they visit stay in cache (bunny, level-3 trace 424 -> 406 ms), and
  // the join puts every row back at its vertex, so the result is the same. A progressive bake
  // uses it for the levels before its last: at the last, where the peak comes, the scattered join
  // and the heap it leaves raised the CLI's peak by 8-19 MiB, past 2x the transport in 3 runs of 5.
  bool spatialBlocks = false;
};

struct Visibility {
  int level = 0;
  int64_t cells = 0;
  std::vector<uint64_t> rowStart;        // vertices + 1, into entries (I is CSR over all vertices)
  std::vector<OccludedEntry> entries;    // sorted by cell within a vertex; empty if not kept
  uint32_t wordsPerRow = 0;
  std::vector<uint32_t> occludedMask;    // bit (v, j) set when the ray of (v, j) is blocked
  SparseRows A;                          // merged IR operator, weights F(N, j)/pi * barycentric
  // Cells straddling each vertex's horizon (CSR over vertices): the DS kernel's dot-product
  // F = N . W_j is exact everywhere else; these get the clipped polygon.
  std::vector<uint32_t> straddleStart;   // vertices + 1
  std::vector<uint32_t> straddleCells;
  int64_t raysTraced = 0, raysReused = 0, cellsBelowHorizon = 0, occludedRays = 0, backFaceHits = 0;
  int64_t rowsWithOcclusion = 0;
  int64_t hitPacketRays = 0;  // rays traced by a closest-hit packet query (closestHitParentMin/PacketMin)
  int64_t nearFieldRays = 0;  // rays started past their vertex's free near field (nearField)
  double traceMs = 0, mergeMs = 0;
  size_t bytes() const;
};

// The rows of a contiguous range of vertices, as one ray thread (a block of 64 vertices) or one
// cluster task (a vertex range) produces them; joinBlocks concatenates them in order.
struct VisibilityBlock {
  std::vector<uint32_t> entryCount;     // per vertex of the range
  std::vector<OccludedEntry> entries;
  std::vector<uint32_t> straddleCount;  // per vertex of the range
  std::vector<uint32_t> straddleCells;
  std::vector<uint32_t> mask;           // per vertex of the range, wordsPerRow words (may be left empty)
  SparseRows A;                         // rows of the range, rowPtr from 0
  int64_t raysTraced = 0, raysReused = 0, cellsBelowHorizon = 0, occludedRays = 0, backFaceHits = 0;
  int64_t hitPacketRays = 0, nearFieldRays = 0;
};

// Fills vis's rows (vis.level, cells and wordsPerRow set) from `count` blocks that tile the
// vertices [0, V) in order; block(i) gives the i-th. With an order, the blocks tile positions
// 0..V-1 and position p is vertex order[p] (rows still come out in vertex order; blocks carry no
// masks then). Each block is emptied once copied and the
// freed memory handed back to the system as the join goes, so the blocks and the whole never
// coexist in full. Masks are copied only if the blocks carry them (a caller that fills
// vis.occludedMask itself leaves them empty). Throws OUT_OF_MEMORY past 2^32 non-zeros.
// releaseMemory false: the freed memory stays with the allocator (VisibilityOptions::releaseMemory).
void joinBlocks(Visibility& vis, size_t vertices, size_t count, const std::function<VisibilityBlock&(size_t)>& block,
                bool releaseMemory = true, const uint32_t* order = nullptr);


Visibility computeVisibility(const SceneData& scene, const SceneBvh& bvh, const VisibilityOptions& options);

// Joins visibilities of one level traced over disjoint vertex ranges (each covering all vertices,
// rows outside its range empty) into the full one, rows taken from the part that owns them.
Visibility mergeVisibility(std::vector<Visibility>& parts);

} // namespace pprt
