// The bake end to end on procedural scenes: analytic cases, kernel vs a double-precision host
// implementation, determinism, skips.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <numeric>

#include "sphere/cells.h"
#include "engine_device.h"
#include "support.h"
#include "transport/bake.h"
#include "visibility/visibility.h"

using namespace pprt;
using pprt_test::Mesh;

namespace {

std::shared_ptr<ClDevice> testDevice() { return pprt_test::engineDevice(); }

std::vector<float> constantLight(int level, float r, float g, float b) {
  std::vector<float> l;
  for (int64_t j = 0; j < cellCount(level); ++j) l.insert(l.end(), {r, g, b});
  return l;
}

BakeResult bake(const SceneData& s, int level, int bounces, bool adaptive = true, int threads = 2) {
  BakeOptions o;
  o.level = level;
  o.bounces = bounces;
  o.adaptive = adaptive;
  o.threads = threads;
  return runBake(testDevice(), std::make_shared<SceneData>(s), o, {});
}

std::vector<float> readAll(const Transport& t) {
  std::vector<float> v(t.floatCount());
  t.read(v.data());
  return v;
}

}  // namespace

TEST_CASE("a convex mesh under a constant sky gives rho * L0 at every level", "[transport]") {
  SceneData s = pprt_test::toScene(pprt_test::icosphere(2), 0.7f);
  for (int level = 0; level <= 4; ++level) {
    for (int bounces : {0, 2, 8}) {
      BakeResult r = bake(s, level, bounces);
      REQUIRE(r.levels.size() == 1);
      CHECK(r.levels[0].occludedRays == 0);
      CHECK(r.levels[0].irSkipped);
      CHECK(r.transport->channels == 1);
      std::vector<float> rgb = relightHost(*r.transport, constantLight(level, 1.0f, 2.0f, 3.0f));
      double worst = 0;
      for (size_t v = 0; v < s.vertexCount(); ++v)
        for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(rgb[3 * v + c] / (0.7 * (c + 1)) - 1.0));
      INFO("level " << level << " bounces " << bounces);
      CHECK(worst < 1e-5);
    }
  }
}

TEST_CASE("a closed box seen from inside receives nothing from the sky", "[transport]") {
  SceneData s = pprt_test::toScene(pprt_test::box(2.0, 4, /*inward=*/true), 0.9f);
  for (int level : {0, 2, 3}) {
    BakeResult r = bake(s, level, 8);
    const LevelReport& rep = r.levels[0];
    CHECK(rep.occludedRays == rep.raysTraced);  // every ray hits a wall
    CHECK(rep.irRows > 0);
    std::vector<float> t = readAll(*r.transport);
    CHECK(*std::max_element(t.begin(), t.end()) == 0.0f);
    std::vector<float> rgb = relightHost(*r.transport, constantLight(level, 5.0f, 5.0f, 5.0f));
    CHECK(*std::max_element(rgb.begin(), rgb.end()) == 0.0f);
  }
}

namespace {

// Host double-precision DS: T0 = rho/pi * V * F.
std::vector<double> hostDs(const SceneData& s, const Visibility& vis, int channels) {
  const CellLevel& cl = cellLevel(vis.level);
  size_t nv = s.vertexCount(), cells = size_t(cl.count);
  std::vector<double> t(size_t(channels) * nv * cells, 0.0);
  for (size_t v = 0; v < nv; ++v) {
    Vec3 n(s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]);
    if (dot(n, n) == 0) continue;
    for (size_t j = 0; j < cells; ++j) {
      bool blocked = (vis.occludedMask[v * vis.wordsPerRow + j / 32] >> (j % 32)) & 1u;
      if (blocked) continue;
      double f = clippedCosine(cl, int64_t(j), n) / kPi;
      for (int c = 0; c < channels; ++c) t[(c * nv + v) * cells + j] = s.albedo[3 * v + c] * f;
    }
  }
  return t;
}

// One host IR bounce in double: out = diag(rho) A in.
std::vector<double> hostBounce(const SceneData& s, const Visibility& vis, const std::vector<double>& in, int channels) {
  size_t nv = s.vertexCount(), cells = size_t(vis.cells);
  std::vector<double> out(in.size(), 0.0);
  const SparseRows& A = vis.A;
  for (size_t r = 0; r < A.rows(); ++r) {
    uint32_t v = A.rowVertex[r];
    for (int c = 0; c < channels; ++c) {
      double* dst = &out[(c * nv + v) * cells];
      for (uint32_t e = A.rowPtr[r]; e < A.rowPtr[r + 1]; ++e) {
        const double* src = &in[(c * nv + A.cols[e]) * cells];
        for (size_t j = 0; j < cells; ++j) dst[j] += double(A.vals[e]) * src[j];
      }
      for (size_t j = 0; j < cells; ++j) dst[j] *= s.albedo[3 * v + c];
    }
  }
  return out;
}

SceneData sphereOnPlane(bool rgb) {
  Mesh m = pprt_test::merge(pprt_test::plane(2.0, 10), pprt_test::translate(pprt_test::icosphere(2, 0.6), 0.0, 0.65, 0.0));
  SceneData s = pprt_test::toScene(m, 0.8f);
  if (rgb)
    for (size_t v = 0; v < s.vertexCount(); ++v) {
      s.albedo[3 * v + 1] = 0.5f;
      s.albedo[3 * v + 2] = 0.2f + 0.6f * float(v % 7) / 7.0f;
    }
  return s;
}

}  // namespace

TEST_CASE("the OpenCL DS, IR and relight kernels equal a double-precision host implementation", "[transport][kernel]") {
  // Level 4 too: 1536 cells, where most horizon-straddling cells are thin slivers and each vertex
  // has many 16-cell groups for the DS horizon kernel.
  const std::pair<bool, int> cases[] = {{false, 2}, {true, 2}, {false, 4}};
  for (const auto& [rgb, level] : cases) {
    SceneData s = sphereOnPlane(rgb);
    const int bounces = 3, channels = rgb ? 3 : 1;
    auto dev = testDevice();
    SceneBvh bvh(dev->embree(), s);
    VisibilityOptions vo;
    vo.level = level;
    vo.threads = 2;
    Visibility vis = computeVisibility(s, bvh, vo);
    REQUIRE(vis.A.nnz() > 0);
    std::vector<double> host = hostDs(s, vis, channels), term = host;
    for (int b = 1; b <= bounces; ++b) {
      term = hostBounce(s, vis, term, channels);
      for (size_t i = 0; i < host.size(); ++i) host[i] += term[i];
    }
    BakeResult r = bake(s, level, bounces, /*adaptive=*/false);
    REQUIRE(r.transport->channels == uint32_t(channels));
    REQUIRE(r.levels[0].bouncesRun == bounces);
    std::vector<float> dev_t = readAll(*r.transport);
    REQUIRE(dev_t.size() == host.size());
    // Relative to each entry, with a floor of 1e-5 of the cell's unshadowed weight: F in float on the
    // device differs from double by ~1e-5 of the cell's solid angle on thin horizon slivers.
    const CellLevel& cl = cellLevel(level);
    size_t nv = s.vertexCount(), cells = size_t(cl.count), bad = 0;
    double worst = 0;
    for (size_t i = 0; i < host.size(); ++i) {
      size_t j = i % cells;
      double floorTol = 1e-5 * cl.solidAngle[j] / kPi;
      double err = std::fabs(double(dev_t[i]) - host[i]);
      worst = std::max(worst, err / std::max(std::fabs(host[i]), 1e-30));
      if (err > 1e-5 * std::fabs(host[i]) + floorTol) ++bad;
    }
    INFO("rgb " << rgb << " level " << level << " worst relative " << worst);
    CHECK(bad == 0);
    // Reported energies are the sums of the bounce terms (level 2 has a partial 32-cell chunk).
    double e0 = 0;
    for (double x : hostDs(s, vis, channels)) e0 += x;
    CHECK(r.levels[0].bounceEnergy[0] == Approx(e0).epsilon(1e-5));

    // Relight: kernel vs host double with a random light.
    std::vector<float> light(3 * cells);
    for (size_t i = 0; i < light.size(); ++i) light[i] = float(0.1 + std::fmod(i * 0.618034, 1.0) * 3.0);
    std::vector<float> rgbOut = relightHost(*r.transport, light);
    double worstRelight = 0;
    for (size_t v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) {
        double sum = 0;
        int src = channels == 1 ? 0 : c;
        for (size_t j = 0; j < cells; ++j) sum += double(dev_t[(src * nv + v) * cells + j]) * light[3 * j + c];
        worstRelight = std::max(worstRelight, std::fabs(rgbOut[3 * v + c] - sum) / std::max(sum, 1e-6));
      }
    CHECK(worstRelight < 1e-5);
  }
}

TEST_CASE("shadowed transport never exceeds the unshadowed one; bounces add energy that shrinks like rho^b",
          "[transport]") {
  SceneData s = sphereOnPlane(false);
  const int level = 2;
  const CellLevel& cl = cellLevel(level);
  size_t nv = s.vertexCount(), cells = size_t(cl.count);
  std::vector<std::vector<float>> totals;
  for (int b = 0; b <= 4; ++b) totals.push_back(readAll(*bake(s, level, b, /*adaptive=*/false).transport));
  // Direct part bounded by the unshadowed rho/pi F.
  for (size_t v = 0; v < nv; ++v) {
    Vec3 n(s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]);
    for (size_t j = 0; j < cells; ++j)
      REQUIRE(totals[0][v * cells + j] <= 0.8 * (clippedCosine(cl, int64_t(j), n) + 2e-5 * cl.solidAngle[j]) / kPi);
  }
  // T_b = total(b) - total(b-1): non-negative, and max row sum shrinks by at least rho per bounce.
  double previousNorm = 0;
  for (int b = 0; b <= 4; ++b) {
    double norm = 0;
    for (size_t v = 0; v < nv; ++v) {
      double row = 0;
      for (size_t j = 0; j < cells; ++j) {
        double term = totals[size_t(b)][v * cells + j] - (b ? totals[size_t(b) - 1][v * cells + j] : 0.0f);
        REQUIRE(term >= -1e-7);
        row += term;
      }
      norm = std::max(norm, row);
    }
    if (b > 0) {
      INFO("bounce " << b << ": " << norm << " vs previous " << previousNorm);
      CHECK(norm > 0);
      CHECK(norm <= 0.8 * previousNorm * (1 + 1e-4));
    }
    previousNorm = norm;
  }
}

TEST_CASE("results are bit-identical with 1 and 2 threads and across runs", "[transport]") {
  SceneData s = sphereOnPlane(true);
  std::vector<float> a = readAll(*bake(s, 3, 2, true, 1).transport);
  std::vector<float> b = readAll(*bake(s, 3, 2, true, 2).transport);
  std::vector<float> c = readAll(*bake(s, 3, 2, true, 2).transport);
  REQUIRE(a.size() == b.size());
  CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
  CHECK(std::memcmp(b.data(), c.data(), b.size() * sizeof(float)) == 0);
}

namespace {

void checkSameOperator(const SparseRows& a, const SparseRows& b) {
  CHECK(a.rowVertex == b.rowVertex);
  CHECK(a.rowPtr == b.rowPtr);
  CHECK(a.cols == b.cols);
  REQUIRE(a.vals.size() == b.vals.size());
  CHECK(std::memcmp(a.vals.data(), b.vals.data(), a.vals.size() * sizeof(float)) == 0);
}

// The same I (entries, row starts), occlusion mask and A, bit for bit.
void checkSameVisibility(const Visibility& v, const Visibility& reference) {
  REQUIRE(v.entries.size() == reference.entries.size());
  CHECK(v.rowStart == reference.rowStart);
  CHECK(std::memcmp(v.entries.data(), reference.entries.data(), v.entries.size() * sizeof(OccludedEntry)) == 0);
  CHECK(v.occludedMask == reference.occludedMask);
  checkSameOperator(v.A, reference.A);
}

VisibilityOptions levelOptions(int level) {
  VisibilityOptions o;
  o.level = level;
  o.threads = 2;
  return o;
}

}  // namespace

TEST_CASE("the trace's blocks in spatial order give the rows of blocks in vertex order", "[transport]") {
  // With spatialBlocks, computeVisibility hands its blocks the vertices in scene.spatialOrder and the join puts every
  // row back at its vertex: the same I, mask, straddle lists and A as blocks of consecutive
  // vertices (no order), one-shot and reusing a parent level. A reversed order as well, so a
  // join that kept the blocks' order would fail.
  SceneData s = sphereOnPlane(false);
  SceneBvh bvh(testDevice()->embree(), s);
  REQUIRE(s.spatialOrder.size() == s.vertexCount());
  SceneData plain = s, reversed = s;
  plain.spatialOrder.clear();
  std::reverse(reversed.spatialOrder.begin(), reversed.spatialOrder.end());
  VisibilityOptions o = levelOptions(2);
  o.spatialBlocks = true;
  Visibility parent = computeVisibility(plain, bvh, o);
  o.level = 3;
  for (const Visibility* previous : std::vector<const Visibility*>{nullptr, &parent}) {
    o.previous = previous;
    Visibility reference = computeVisibility(plain, bvh, o);
    REQUIRE(reference.occludedRays > 1000);
    REQUIRE(reference.A.rows() > 100);
    for (const SceneData* ordered : {&s, &reversed}) {
      Visibility v = computeVisibility(*ordered, bvh, o);
      checkSameVisibility(v, reference);
      CHECK(v.straddleStart == reference.straddleStart);
      CHECK(v.straddleCells == reference.straddleCells);
      CHECK(v.raysTraced == reference.raysTraced);
      CHECK(v.rowsWithOcclusion == reference.rowsWithOcclusion);
    }
  }
}

TEST_CASE("the dense and the sorted merge of A's rows give the same operator", "[transport]") {
  SceneData s = sphereOnPlane(true);
  SceneBvh bvh(testDevice()->embree(), s);
  VisibilityOptions o = levelOptions(3);
  Visibility dense = computeVisibility(s, bvh, o);
  o.denseMergeMaxVertices = 0;
  Visibility sorted = computeVisibility(s, bvh, o);
  REQUIRE(dense.A.nnz() > 1000);
  CHECK(dense.A.nnzBeforeMerge > int64_t(dense.A.nnz()));  // there was something to merge
  checkSameOperator(dense.A, sorted.A);
}

TEST_CASE("visibility is the same whichever Embree query each packet gets", "[transport]") {
  // A packet predicted to be mostly blocked (from its parent rays, or from the vertex's previous
  // packet) gets one closest-hit query instead of an occlusion query and a closest-hit query per
  // blocked ray; Embree must answer every ray the same both ways.
  SceneData s = sphereOnPlane(true);
  SceneBvh bvh(testDevice()->embree(), s);
  VisibilityOptions o = levelOptions(2);
  Visibility parent = computeVisibility(s, bvh, o);
  o.level = 3;
  o.closestHitPacketMin = o.closestHitParentMin = 17;  // never
  Visibility reference = computeVisibility(s, bvh, o);
  CHECK(reference.hitPacketRays == 0);
  REQUIRE(reference.occludedRays > 1000);
  auto same = [&](const Visibility& v) {
    CHECK(v.hitPacketRays > 0);
    CHECK(v.hitPacketRays < v.raysTraced);
    checkSameVisibility(v, reference);
  };
  for (int min : {4, 1}) {
    o.closestHitPacketMin = o.closestHitParentMin = min;
    o.previous = nullptr;  // predicted from the previous packet
    same(computeVisibility(s, bvh, o));
    o.previous = &parent;  // predicted from the parent rays
    same(computeVisibility(s, bvh, o));
  }
  // Level 0: every packet closest-hit unless told never.
  VisibilityOptions o0 = levelOptions(0);
  o0.closestHitPacketMin = o0.closestHitParentMin = 17;
  Visibility reference0 = computeVisibility(s, bvh, o0);
  CHECK(reference0.hitPacketRays == 0);
  REQUIRE(reference0.occludedRays > 10);
  o0.closestHitPacketMin = o0.closestHitParentMin = 4;
  Visibility all0 = computeVisibility(s, bvh, o0);
  CHECK(all0.hitPacketRays == all0.raysTraced);
  checkSameVisibility(all0, reference0);
}

TEST_CASE("a vertex's free near field holds no geometry, and rays started past it get the same answers", "[transport]") {
  // A sphere resting on a plane (concave where they meet) and the inside of a box (creases, corners).
  for (SceneData s : {sphereOnPlane(false), pprt_test::toScene(pprt_test::box(2.0, 6, /*inward=*/true), 0.5f)}) {
    SceneBvh bvh(testDevice()->embree(), s);
    const size_t nv = s.vertexCount();
    bvh.prepareNearFields(s, 2);
    std::vector<float> radius(nv), sine(nv);
    for (size_t v = 0; v < nv; ++v) {
      radius[v] = bvh.nearRadius(v);
      sine[v] = bvh.nearSine(v);
    }
    // The contract, ray by ray: a direction above the near field's sine meets nothing within its
    // radius (Embree's closest hit on [0, radius]); some vertices have one, some (in a crease) not.
    const CellLevel& cl = cellLevel(4);
    int64_t checked = 0, withField = 0, withoutField = 0;
    RTCIntersectContext ctx;
    for (size_t v = 0; v < nv; ++v) {
      const Vec3 n(s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]);
      (sine[v] <= 1.0f ? withField : withoutField) += 1;
      const Vec3 o = bvh.origin(v);
      for (int64_t j = 0; j < cl.count; ++j) {
        const Vec3 d = cl.samples[size_t(j)];
        if (!(dot(d, n) > double(sine[v]))) continue;
        RTCRayHit rh;
        rh.ray.org_x = float(o.x), rh.ray.org_y = float(o.y), rh.ray.org_z = float(o.z);
        rh.ray.dir_x = float(d.x), rh.ray.dir_y = float(d.y), rh.ray.dir_z = float(d.z);
        rh.ray.tnear = 0, rh.ray.tfar = radius[v], rh.ray.mask = ~0u, rh.ray.flags = 0, rh.ray.time = 0;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rtcInitIntersectContext(&ctx);
        rtcIntersect1(bvh.handle(), &ctx, &rh);
        REQUIRE(rh.hit.geomID == RTC_INVALID_GEOMETRY_ID);
        ++checked;
      }
    }
    INFO("vertices " << nv << " with a near field " << withField << ", rays checked " << checked);
    CHECK(checked > 10000);
    CHECK(withField > int64_t(nv) / 2);
    CHECK(withoutField > 0);
    // Visibility with and without: the same bits, one-shot and reusing a parent level.
    VisibilityOptions o = levelOptions(2);
    o.nearField = false;
    Visibility parent = computeVisibility(s, bvh, o);
    o.level = 3;
    for (const Visibility* previous : std::vector<const Visibility*>{nullptr, &parent}) {
      o.previous = previous;
      o.nearField = false;
      Visibility reference = computeVisibility(s, bvh, o);
      CHECK(reference.nearFieldRays == 0);
      REQUIRE(reference.occludedRays > 1000);
      o.nearField = true;
      Visibility v = computeVisibility(s, bvh, o);
      INFO("rays " << v.raysTraced << " near field " << v.nearFieldRays);
      CHECK(v.nearFieldRays > v.raysTraced / 10);
      CHECK(v.nearFieldRays < v.raysTraced);
      checkSameVisibility(v, reference);
    }
  }
}

TEST_CASE("each vertex's cells get the horizon class horizonClass gives them, cell by cell", "[transport][skip]") {
  // computeVisibility classifies coarse to fine from the face planes; the straddle lists and the
  // rays traced must be exactly those of testing every cell's corners. Axis-aligned normals (the
  // box) put corners exactly on the horizon; the sphere's are in general position.
  for (int inward = 0; inward < 2; ++inward) {
    SceneData s = inward ? pprt_test::toScene(pprt_test::box(2.0, 3, /*inward=*/true), 0.5f) : sphereOnPlane(false);
    ClDevice& dev = *testDevice();
    SceneBvh bvh(dev.embree(), s);
    for (int level = 0; level <= 5; ++level) {
      VisibilityOptions o;
      o.level = level;
      o.threads = 2;
      Visibility v = computeVisibility(s, bvh, o);
      const CellLevel& cl = cellLevel(level);
      int64_t traced = 0, below = 0;
      for (size_t i = 0; i < s.vertexCount(); ++i) {
        const Vec3 n(s.normals[3 * i], s.normals[3 * i + 1], s.normals[3 * i + 2]);
        std::vector<uint32_t> straddle;
        for (int64_t j = 0; j < cl.count; ++j) {
          const Horizon h = horizonClass(cl, j, n);
          if (h == Horizon::Straddles) straddle.push_back(uint32_t(j));
          (h == Horizon::Below ? below : traced) += 1;
        }
        const std::vector<uint32_t> got(v.straddleCells.begin() + v.straddleStart[i],
                                        v.straddleCells.begin() + v.straddleStart[i + 1]);
        REQUIRE(got == straddle);
      }
      CHECK(v.raysTraced == traced);
      CHECK(v.cellsBelowHorizon == below);
    }
  }
}

TEST_CASE("IR buffers kept from a level with more rows of A give the bounces fresh buffers give", "[transport]") {
  // A progressive bake keeps IR's chunk buffers from level to level; rows an earlier A wrote and a
  // later one lacks must read as zero again (a later bounce gathers them through A's columns).
  SceneData s = sphereOnPlane(true);
  std::shared_ptr<ClDevice> dev = testDevice();
  SceneBvh bvh(dev->embree(), s);
  VisibilityOptions vo;
  vo.level = 2;
  vo.threads = 2;
  Visibility v = computeVisibility(s, bvh, vo);
  REQUIRE(v.A.rows() > 40);
  BakeOptions o;
  o.level = 2;
  o.bounces = 3;
  o.adaptive = false;
  BakeCallbacks cb;
  // keep(r): whether row r stays; every other row (many stale rows: one fill) or all but 3 (a fill per row).
  for (int variant = 0; variant < 2; ++variant) {
    SparseRows fewer;
    for (size_t r = 0; r < v.A.rows(); ++r) {
      if (variant == 0 ? r % 2 == 1 : (r == 5 || r == 17 || r == 33)) continue;
      fewer.rowVertex.push_back(v.A.rowVertex[r]);
      fewer.cols.insert(fewer.cols.end(), v.A.cols.begin() + v.A.rowPtr[r], v.A.cols.begin() + v.A.rowPtr[r + 1]);
      fewer.vals.insert(fewer.vals.end(), v.A.vals.begin() + v.A.rowPtr[r], v.A.vals.begin() + v.A.rowPtr[r + 1]);
      fewer.rowPtr.push_back(uint32_t(fewer.cols.size()));
    }
    LevelReport rep;
    std::shared_ptr<Transport> fresh = shadeDirect(dev, s, v, 3, rep);
    SparseRows a = fewer;
    addInterreflections(dev, s, a, 2, o, 3, *fresh, rep, cb);
    std::shared_ptr<IrBuffers> kept = newIrBuffers();
    std::shared_ptr<Transport> first = shadeDirect(dev, s, v, 3, rep);
    SparseRows all = v.A;
    addInterreflections(dev, s, all, 2, o, 3, *first, rep, cb, kept.get());
    std::shared_ptr<Transport> second = shadeDirect(dev, s, v, 3, rep);
    a = fewer;
    addInterreflections(dev, s, a, 2, o, 3, *second, rep, cb, kept.get());
    const std::vector<float> want = readAll(*fresh), got = readAll(*second), full = readAll(*first);
    REQUIRE(want != full);  // the dropped rows matter
    REQUIRE(got == want);
  }
}

TEST_CASE("skips: horizon cells are not traced, grey is one channel, unoccluded rows get no IR", "[transport][skip]") {
  SceneData s = sphereOnPlane(false);
  BakeOptions o;
  o.level = 2;
  o.bounces = 2;
  BakeResult skip = runBake(testDevice(), std::make_shared<SceneData>(s), o, {});
  o.skipHorizon = false;
  o.skipGrey = false;
  BakeResult full = runBake(testDevice(), std::make_shared<SceneData>(s), o, {});
  const LevelReport &a = skip.levels[0], &b = full.levels[0];
  CHECK(a.cellsBelowHorizon > 0);
  CHECK(b.cellsBelowHorizon == 0);
  CHECK(a.raysTraced + a.cellsBelowHorizon == b.raysTraced);
  CHECK(a.channels == 1);
  CHECK(b.channels == 3);
  // The plane's far vertices see no occluder: they have no IR row.
  CHECK(a.irRows < int64_t(s.vertexCount()));
  CHECK(a.irRows == a.rowsWithOcclusion - 0);
  // Same relit answer either way (tracing below-horizon cells only adds zero-weight entries).
  std::vector<float> light = constantLight(2, 1.0f, 0.5f, 0.25f);
  std::vector<float> ra = relightHost(*skip.transport, light), rb = relightHost(*full.transport, light);
  for (size_t i = 0; i < ra.size(); ++i) REQUIRE(ra[i] == Approx(rb[i]).epsilon(1e-5).margin(1e-7));
}

TEST_CASE("a bake stopped by the bounce cap says so and estimates the energy left", "[transport]") {
  SceneData s = pprt_test::toScene(pprt_test::box(2.0, 4, /*inward=*/true), 0.95f);
  // Open the box's top: drop the triangles of the +Y face (its vertices all have y = +1).
  std::vector<uint32_t> kept;
  for (size_t t = 0; t < s.triangles.size(); t += 3) {
    bool top = true;
    for (int k = 0; k < 3; ++k) top = top && s.positions[3 * s.triangles[t + k] + 1] > 0.999f;
    if (!top) kept.insert(kept.end(), s.triangles.begin() + long(t), s.triangles.begin() + long(t) + 3);
  }
  SceneData open = pprt::sceneFromArrays(s.positions.data(), s.vertexCount(), kept.data(), kept.size() / 3, nullptr);
  for (float& a : open.albedo) a = 0.95f;
  auto capped = nlohmann::json::parse(bake(open, 2, 2).reportJson)["levels"][0];
  CHECK(capped["stopped_at_bounce_cap"].get<bool>());
  CHECK(capped["energy_left_fraction_estimate"].get<double>() > 1e-3);
  auto converged = nlohmann::json::parse(bake(open, 2, 200).reportJson)["levels"][0];
  CHECK_FALSE(converged["stopped_at_bounce_cap"].get<bool>());
  CHECK(converged["bounces_run"].get<int>() < 200);
  // Level 2's 96 cells are two IR chunks: every chunk runs bounce 0, and each stops on its own.
  const int chunks = converged["ir_chunks"].get<int>();
  CHECK(chunks == 2);
  const auto perBounce = converged["bounce_chunks"].get<std::vector<int>>();
  REQUIRE(perBounce.size() == size_t(converged["bounces_run"].get<int>() + 1));
  CHECK(perBounce.front() == chunks);
  CHECK(perBounce.back() >= 1);
  for (size_t b = 1; b < perBounce.size(); ++b) CHECK(perBounce[b] <= perBounce[b - 1]);
}
