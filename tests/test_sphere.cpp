// Direction cells (lib/sphere, docs/design.md, "Direction cells"): tiling, nesting of cells and samples, the exact
// clipped-cosine integral (kernels/pprt_shared.h) in double and float, trace directions.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <thread>
#include <vector>

#include "pprt_shared.h"
#include "sphere/cells.h"

using namespace pprt;

namespace {

constexpr int kTestLevels = 5;  // 0..5; level 6 and 7 are checked more lightly (size)

Vec3 randomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  for (;;) {
    Vec3 v{g(rng), g(rng), g(rng)};
    if (length(v) > 1e-6) return normalize(v);
  }
}

// Lambert's formula on the unclipped quad, written independently of pprt_shared.h (acos, explicit
// normalisation): the reference for cells wholly above the horizon.
double lambertUnclipped(const CellLevel& cl, int64_t j, const Vec3& n) {
  double e = 0;
  for (int k = 0; k < 4; ++k) {
    const Vec3& a = cl.corners[size_t(4 * j + k)];
    const Vec3& b = cl.corners[size_t(4 * j + (k + 1) % 4)];
    double theta = std::acos(std::max(-1.0, std::min(1.0, dot(a, b))));
    e += theta * dot(normalize(cross(a, b)), n);
  }
  return 0.5 * std::fabs(e);
}

// Kahan-summed, so the 4*pi check measures the cells and not the summation.
struct Sum {
  double s = 0, c = 0;
  void add(double x) {
    double y = x - c, t = s + y;
    c = (t - s) - y;
    s = t;
  }
};

}  // namespace

TEST_CASE("morton codes round-trip and interleave iu in the even bits", "[sphere]") {
  CHECK(mortonEncode(1, 0) == 1u);
  CHECK(mortonEncode(0, 1) == 2u);
  CHECK(mortonEncode(3, 0) == 5u);
  CHECK(mortonEncode(0, 3) == 10u);
  for (uint32_t iu = 0; iu < 128; ++iu)
    for (uint32_t iv = 0; iv < 128; iv += 3) {
      uint32_t u, v;
      mortonDecode(mortonEncode(iu, iv), &u, &v);
      REQUIRE(u == iu);
      REQUIRE(v == iv);
      // The children of (iu, iv) are 4 m + 0..3.
      REQUIRE(mortonEncode(2 * iu + 1, 2 * iv + 1) == 4 * mortonEncode(iu, iv) + 3);
    }
}

TEST_CASE("faceDirection follows the OpenEXR cube convention and round-trips", "[sphere]") {
  // Face centres and the a/b axes of +X and +Z, as in cells.h.
  const Vec3 centres[6] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  for (int f = 0; f < 6; ++f) {
    Vec3 c = faceDirection(f, 0, 0);
    CHECK(length(c - centres[f]) == 0);
  }
  CHECK(length(faceDirection(0, 0.5, 0.25) - Vec3(1, -0.25, 0.5)) == 0);
  CHECK(length(faceDirection(4, 0.5, 0.25) - Vec3(-0.5, -0.25, 1)) == 0);

  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-0.999, 0.999);
  for (int f = 0; f < 6; ++f)
    for (int i = 0; i < 200; ++i) {
      double a = u(rng), b = u(rng);
      Vec3 d = normalize(faceDirection(f, a, b)) * 3.7;  // any scale
      int face;
      double a2, b2;
      directionToFace(d, &face, &a2, &b2);
      REQUIRE(face == f);
      REQUIRE(a2 == Approx(a).margin(1e-14));
      REQUIRE(b2 == Approx(b).margin(1e-14));
    }
  for (int i = 0; i < 1000; ++i) {
    Vec3 d = randomUnit(rng);
    int face;
    double a, b;
    directionToFace(d, &face, &a, &b);
    REQUIRE(std::fabs(a) <= 1.0);
    REQUIRE(std::fabs(b) <= 1.0);
    REQUIRE(length(normalize(faceDirection(face, a, b)) - d) < 1e-14);
  }
  int face;
  double a, b;
  CHECK_THROWS_AS(directionToFace(Vec3{}, &face, &a, &b), Error);
}

TEST_CASE("cellLevel rejects levels out of range", "[sphere]") {
  CHECK_THROWS_AS(cellLevel(-1), Error);
  CHECK_THROWS_AS(cellLevel(kMaxLevel + 1), Error);
  CHECK_THROWS_AS(directionToCell(kMaxLevel + 1, Vec3{0, 0, 1}), Error);
  try {
    cellLevel(kMaxLevel + 1);
  } catch (const Error& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
  }
  CHECK(&cellLevel(2) == &cellLevel(2));  // cached
}

TEST_CASE("cellLevel builds once under concurrent first use", "[sphere]") {
  // Declared before any other use of level 6, so the threads race on its first build.
  std::vector<const CellLevel*> seen(4, nullptr);
  std::vector<std::thread> threads;
  for (size_t t = 0; t < seen.size(); ++t) threads.emplace_back([&seen, t] { seen[t] = &cellLevel(6); });
  for (auto& th : threads) th.join();
  for (const CellLevel* p : seen) REQUIRE(p == seen[0]);
  CHECK(seen[0]->count == cellCount(6));
}

TEST_CASE("solid angles are positive and sum to 4 pi", "[sphere]") {
  for (int r = 0; r <= kMaxLevel; ++r) {
    const CellLevel& cl = cellLevel(r);
    REQUIRE(cl.level == r);
    REQUIRE(cl.count == cellCount(r));
    REQUIRE(cl.solidAngle.size() == size_t(cl.count));
    REQUIRE(cl.corners.size() == size_t(4 * cl.count));
    REQUIRE(cl.cornersF.size() == size_t(12 * cl.count));
    Sum s;
    for (int64_t j = 0; j < cl.count; ++j) {
      REQUIRE(cl.solidAngle[size_t(j)] > 0);
      s.add(cl.solidAngle[size_t(j)]);
    }
    INFO("level " << r);
    CHECK(std::fabs(s.s - 4 * kPi) < 1e-12);
    for (size_t k = 0; k < cl.corners.size(); ++k) {
      REQUIRE(std::fabs(length(cl.corners[k]) - 1) < 1e-15);
      REQUIRE(cl.cornersF[3 * k] == float(cl.corners[k].x));
    }
  }
  // Level 0: six equal faces.
  for (int j = 0; j < 6; ++j) CHECK(cellLevel(0).solidAngle[size_t(j)] == Approx(4 * kPi / 6).epsilon(1e-14));
}

TEST_CASE("cells nest: children 4j..4j+3 tile cell j", "[sphere]") {
  std::mt19937_64 rng(2);
  for (int r = 0; r < kTestLevels; ++r) {
    const CellLevel& p = cellLevel(r);
    const CellLevel& c = cellLevel(r + 1);
    for (int64_t j = 0; j < p.count; ++j) {
      double sum = 0;
      for (int64_t k = 4 * j; k < 4 * j + 4; ++k) {
        sum += c.solidAngle[size_t(k)];
        // Every child corner is inside or on the parent: on the inner side of each edge plane.
        for (int q = 0; q < 4; ++q) {
          const Vec3& w = c.corners[size_t(4 * k + q)];
          for (int e = 0; e < 4; ++e) {
            Vec3 plane = cross(p.corners[size_t(4 * j + e)], p.corners[size_t(4 * j + (e + 1) % 4)]);
            // Parent corners are wound the same way on all faces up to a sign: orient by the centre.
            Vec3 centre = p.corners[size_t(4 * j)] + p.corners[size_t(4 * j + 2)];
            double side = dot(plane, centre) > 0 ? 1 : -1;
            REQUIRE(side * dot(plane, w) > -1e-14);
          }
        }
      }
      REQUIRE(sum == Approx(p.solidAngle[size_t(j)]).epsilon(1e-12));
    }
    for (int i = 0; i < 2000; ++i) {
      Vec3 d = randomUnit(rng);
      REQUIRE(directionToCell(r + 1, d) / 4 == directionToCell(r, d));
    }
  }
  // A random direction lies inside the cell it maps to (checked against the cell's edge planes).
  for (int r = 0; r <= kTestLevels; ++r) {
    const CellLevel& cl = cellLevel(r);
    for (int i = 0; i < 500; ++i) {
      Vec3 d = randomUnit(rng);
      int64_t j = directionToCell(r, d);
      REQUIRE(j >= 0);
      REQUIRE(j < cl.count);
      Vec3 centre = cl.corners[size_t(4 * j)] + cl.corners[size_t(4 * j + 2)];
      for (int e = 0; e < 4; ++e) {
        Vec3 plane = cross(cl.corners[size_t(4 * j + e)], cl.corners[size_t(4 * j + (e + 1) % 4)]);
        double side = dot(plane, centre) > 0 ? 1 : -1;
        REQUIRE(side * dot(plane, d) > -1e-14);
      }
    }
  }
}

TEST_CASE("samples nest and each lies in its own cell", "[sphere]") {
  for (int r = 0; r <= kMaxLevel; ++r) {
    const CellLevel& cl = cellLevel(r);
    REQUIRE(cl.samples.size() == size_t(cl.count));
    REQUIRE(cl.sampleRank.size() == size_t(cl.count));
    int64_t newCount = 0;
    for (int64_t j = 0; j < cl.count; ++j) {
      REQUIRE(std::fabs(length(cl.samples[size_t(j)]) - 1) < 1e-15);
      REQUIRE(directionToCell(r, cl.samples[size_t(j)]) == j);
      REQUIRE(cl.sampleRank[size_t(j)] < (1u << (2 * r)));
      newCount += cl.isNewSample(j);
    }
    // 6, +18, +72, ... new rays per vertex.
    CHECK(newCount == (r == 0 ? 6 : cl.count - cl.count / 4));
  }
  for (int r = 0; r < kMaxLevel; ++r) {
    const CellLevel& p = cellLevel(r);
    const CellLevel& c = cellLevel(r + 1);
    for (int64_t j = 0; j < p.count; ++j) {
      int same = 0;
      for (int64_t k = 4 * j; k < 4 * j + 4; ++k) {
        bool eq = c.samples[size_t(k)].x == p.samples[size_t(j)].x && c.samples[size_t(k)].y == p.samples[size_t(j)].y &&
                  c.samples[size_t(k)].z == p.samples[size_t(j)].z;
        same += eq;
        REQUIRE(c.isNewSample(k) == !eq);
        if (eq) REQUIRE(c.sampleRank[size_t(k)] == p.sampleRank[size_t(j)]);
      }
      REQUIRE(same == 1);
    }
  }
}

TEST_CASE("clipped cosine integrals sum to pi for any normal", "[sphere]") {
  std::mt19937_64 rng(3);
  std::vector<Vec3> normals;
  for (int i = 0; i < 200; ++i) normals.push_back(randomUnit(rng));
  // Axis-aligned and diagonal normals put cell corners and edges exactly on the horizon.
  for (int f = 0; f < 6; ++f) normals.push_back(faceDirection(f, 0, 0));
  normals.push_back(normalize(Vec3{1, 1, 0}));
  normals.push_back(normalize(Vec3{1, -1, 1}));
  normals.push_back(normalize(Vec3{0, 1, -0.5}));
  for (int r = 0; r <= kTestLevels; ++r) {
    const CellLevel& cl = cellLevel(r);
    for (const Vec3& n : normals) {
      Sum sd;
      double sf = 0;
      for (int64_t j = 0; j < cl.count; ++j) {
        double f = clippedCosine(cl, j, n);
        sd.add(f);
        sf += pprt_clipped_cosine<float>(&cl.cornersF[size_t(12 * j)], float(n.x), float(n.y), float(n.z));
      }
      INFO("level " << r << " normal " << n.x << " " << n.y << " " << n.z);
      REQUIRE(std::fabs(sd.s - kPi) < 1e-6);
      REQUIRE(std::fabs(sf - kPi) < 1e-4 * kPi);
    }
  }
}

TEST_CASE("clipped cosine per cell: bounds, exact zero below, Lambert above", "[sphere]") {
  std::mt19937_64 rng(4);
  for (int r = 0; r <= kTestLevels; ++r) {
    const CellLevel& cl = cellLevel(r);
    int above = 0, below = 0, straddle = 0;
    for (int i = 0; i < 40; ++i) {
      Vec3 n = randomUnit(rng);
      for (int64_t j = 0; j < cl.count; ++j) {
        double f = clippedCosine(cl, j, n);
        REQUIRE(f >= 0);
        REQUIRE(f <= cl.solidAngle[size_t(j)] * (1 + 1e-12));
        bool allAbove = true;
        for (int k = 0; k < 4; ++k) allAbove = allAbove && dot(cl.corners[size_t(4 * j + k)], n) > 0;
        if (cellBelowHorizon(cl, j, n)) {
          REQUIRE(f == 0.0);
          REQUIRE(pprt_clipped_cosine<float>(&cl.cornersF[size_t(12 * j)], float(n.x), float(n.y), float(n.z)) == 0.0f);
          ++below;
        } else if (allAbove) {
          REQUIRE(f == Approx(lambertUnclipped(cl, j, n)).epsilon(1e-9).margin(1e-15));
          ++above;
        } else {
          REQUIRE(f < cl.solidAngle[size_t(j)]);
          ++straddle;
        }
      }
    }
    CHECK(above > 0);
    CHECK(below > 0);
    CHECK(straddle > 0);
  }
}

TEST_CASE("clipped cosine is additive over children, straddling cells included", "[sphere]") {
  // The integral over a cell equals the sum over its descendants: a test of the clipping itself,
  // since a wrong cut would not add up. Also against midpoint quadrature on level-7 cells.
  std::mt19937_64 rng(5);
  const CellLevel& coarse = cellLevel(2);
  const CellLevel& fine = cellLevel(kMaxLevel);
  const int64_t ratio = int64_t(1) << (2 * (kMaxLevel - 2));
  for (int i = 0; i < 20; ++i) {
    Vec3 n = randomUnit(rng);
    for (int64_t j = 0; j < coarse.count; ++j) {
      double f = clippedCosine(coarse, j, n);
      double sum = 0, quad = 0;
      for (int64_t k = j * ratio; k < (j + 1) * ratio; ++k) {
        sum += clippedCosine(fine, k, n);
        Vec3 c = normalize(fine.corners[size_t(4 * k)] + fine.corners[size_t(4 * k + 1)] +
                           fine.corners[size_t(4 * k + 2)] + fine.corners[size_t(4 * k + 3)]);
        quad += std::max(0.0, dot(c, n)) * fine.solidAngle[size_t(k)];
      }
      REQUIRE(sum == Approx(f).margin(1e-13));
      REQUIRE(quad == Approx(f).margin(2e-5));
    }
  }
}

TEST_CASE("the host's clippedCosine (edge tables) equals the shared formula in double", "[sphere]") {
  // The visibility's weights use the table-driven version; the kernels and the tests' references
  // use pprt_clipped_cosine. Both against long double, at levels 0-5: random normals, normals
  // with a corner exactly on the horizon and normals along a cell edge's great circle.
  std::mt19937 rng(7);
  std::normal_distribution<double> g;
  for (int level = 0; level <= 5; ++level) {
    const CellLevel& cl = cellLevel(level);
    std::vector<Vec3> normals;
    for (int i = 0; i < 40; ++i) normals.push_back(normalize(Vec3(g(rng), g(rng), g(rng))));
    for (int i = 0; i < 20; ++i) {
      const int64_t j = int64_t(rng() % uint32_t(cl.count));
      const Vec3& a = cl.corners[size_t(4 * j)];
      const Vec3& b = cl.corners[size_t(4 * j + 1)];
      normals.push_back(normalize(cross(a, b)));                          // a and b on the horizon
      normals.push_back(normalize(cross(a, normalize(Vec3(g(rng), g(rng), g(rng))))));  // a on it
    }
    double worst = 0, wRef = 0, wFast = 0;
    int64_t straddling = 0;
    for (const Vec3& n : normals)
      for (int64_t j = 0; j < cl.count; ++j) {
        if (horizonClass(cl, j, n) != Horizon::Straddles) continue;
        ++straddling;
        double c[12];
        for (int k = 0; k < 4; ++k)
          for (int q = 0; q < 3; ++q) c[3 * k + q] = cl.corners[size_t(4 * j + k)][q];
        const double ref = pprt_clipped_cosine<double>(c, n.x, n.y, n.z);
        const double fast = clippedCosine(cl, j, n);
        worst = std::max(worst, std::fabs(fast - ref) / cl.solidAngle[size_t(j)]);
        long double cl12[12];
        for (int k = 0; k < 12; ++k) cl12[k] = c[k];
        const long double truth = pprt_clipped_cosine<long double>(cl12, n.x, n.y, n.z);
        wRef = std::max(wRef, double(std::fabs(ref - truth)) / cl.solidAngle[size_t(j)]);
        wFast = std::max(wFast, double(std::fabs(fast - truth)) / cl.solidAngle[size_t(j)]);
      }
    INFO("level " << level << ", " << straddling << " straddling (cell, normal) pairs");
    CHECK(straddling > 100);
    // Relative to the cell's solid angle, F's natural scale. Both formulas lose ~eps/h to the
    // cancellation in Lambert's sum (h: the cell's size); measured at level 5: 1.4e-14 (shared
    // formula) and 7e-14 (tables) against long double, far below the float rounding (6e-8) of the
    // weights they feed.
    CHECK(worst < 1e-12);
    CHECK(wRef < 1e-12);
    CHECK(wFast < 1e-12);
  }
}

TEST_CASE("pprt_clipped_cosine handles corners on the horizon and tiny cells", "[sphere]") {
  // N = (1,-1,0)/sqrt2: the horizon x = y runs exactly through four cube corners (+-1,+-1,+-1).
  const CellLevel& l0 = cellLevel(0);
  Vec3 n = normalize(Vec3{1, -1, 0});
  double total = 0;
  for (int64_t j = 0; j < 6; ++j) total += clippedCosine(l0, j, n);
  CHECK(total == Approx(kPi).epsilon(1e-14));
  // A tiny cell (level 7) in float agrees with double to float precision.
  const CellLevel& l7 = cellLevel(kMaxLevel);
  std::mt19937_64 rng(6);
  for (int i = 0; i < 2000; ++i) {
    Vec3 d = randomUnit(rng);
    int64_t j = directionToCell(kMaxLevel, d);
    Vec3 nn = normalize(d + randomUnit(rng) * 0.3);
    double f = clippedCosine(l7, j, nn);
    float ff = pprt_clipped_cosine<float>(&l7.cornersF[size_t(12 * j)], float(nn.x), float(nn.y), float(nn.z));
    REQUIRE(ff == Approx(f).epsilon(1e-4).margin(1e-9));
  }
}

TEST_CASE("traceDirection lifts low samples to 1e-3 rad above the horizon", "[sphere]") {
  std::mt19937_64 rng(7);
  int lifted = 0;
  for (int r = 0; r <= 3; ++r) {
    const CellLevel& cl = cellLevel(r);
    for (int i = 0; i < 50; ++i) {
      Vec3 n = randomUnit(rng);
      for (int64_t j = 0; j < cl.count; ++j) {
        const Vec3& s = cl.samples[size_t(j)];
        Vec3 t = traceDirection(s, n);
        REQUIRE(std::fabs(length(t) - 1) < 1e-14);
        if (dot(s, n) >= std::sin(kHorizonLift)) {
          REQUIRE(length(t - s) == 0);
        } else {
          ++lifted;
          REQUIRE(std::asin(dot(t, n)) == Approx(kHorizonLift).epsilon(1e-9));
          // Moved along the great circle through s and N: t stays in that plane.
          Vec3 p = cross(s, n);
          if (length(p) > 1e-6) REQUIRE(std::fabs(dot(t, normalize(p))) < 1e-12);
        }
      }
    }
  }
  CHECK(lifted > 0);
  // Degenerate: the sample opposite the normal.
  Vec3 n{0, 0, 1};
  Vec3 t = traceDirection(Vec3{0, 0, -1}, n);
  CHECK(std::fabs(length(t) - 1) < 1e-14);
  CHECK(std::asin(dot(t, n)) == Approx(kHorizonLift).epsilon(1e-9));
}
