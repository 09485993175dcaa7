// The Haar transform on the cell quadtree and the compression built on it (lib/compact), against
// closed forms and brute-force sums: orthonormality, the coefficient layout, budgets, quantisation.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numeric>
#include <random>
#include <vector>

#include "compact/haar.h"
#include "compact/haar_chunks.h"
#include "compact/haar_transport.h"

using namespace pprt;

namespace {

std::vector<float> randomRow(int level, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> v(size_t(6) << (2 * level));
  for (float& x : v) x = u(rng);
  return v;
}

double dot(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return s;
}

}  // namespace

TEST_CASE("the Haar transform is orthonormal: it inverts and keeps dot products", "[compact]") {
  for (int level = 0; level <= 5; ++level) {
    INFO("level " << level);
    const std::vector<float> a = randomRow(level, 1 + level), b = randomRow(level, 100 + level);
    std::vector<float> ca(a.size()), cb(b.size()), back(a.size()), scratch(size_t(1) << (2 * level));
    haarForwardRow(a.data(), level, ca.data(), scratch.data());
    haarForwardRow(b.data(), level, cb.data(), scratch.data());
    haarInverseRow(ca.data(), level, back.data(), scratch.data());
    for (size_t i = 0; i < a.size(); ++i) REQUIRE(back[i] == Approx(a[i]).margin(1e-5));
    CHECK(dot(ca, cb) == Approx(dot(a, b)).margin(1e-4));
    CHECK(dot(ca, ca) == Approx(dot(a, a)).epsilon(1e-5));
  }
}

TEST_CASE("Haar coefficients follow the documented layout", "[compact]") {
  const int level = 3;
  const uint32_t n = 1u << (2 * level);
  std::vector<float> scratch(n), coeff(6 * n), row(6 * n, 0.0f);
  // A constant face: only its scaling coefficient, sum / 2^level.
  for (uint32_t j = 0; j < n; ++j) row[2 * n + j] = 3.0f;
  haarForwardRow(row.data(), level, coeff.data(), scratch.data());
  for (uint32_t k = 0; k < 6 * n; ++k) REQUIRE(coeff[k] == Approx(k == 2 * n ? 3.0 * n / 8.0 : 0.0).margin(1e-5));
  // One cell: every coefficient whose support holds it is +-1 / 2^(level - l) (the scaling one at
  // l = 0 too); every other is zero. Cell j's ancestor at level l is j >> 2 (level - l) in Morton order.
  std::fill(row.begin(), row.end(), 0.0f);
  const uint32_t cell = 37;
  row[cell] = 1.0f;
  haarForwardRow(row.data(), level, coeff.data(), scratch.data());
  CHECK(coeff[0] == Approx(1.0 / 8.0));
  for (uint32_t k = 1; k < n; ++k) {
    const int l = haarCoefficientLevel(k);
    const uint32_t node = (k - (1u << (2 * l))) / 3;
    const bool inSupport = node == cell >> (2 * (level - l));
    INFO("coefficient " << k << " level " << l);
    CHECK(std::fabs(coeff[k]) == Approx(inSupport ? 1.0 / double(1u << (level - l)) : 0.0).margin(1e-6));
  }
  CHECK(haarCoefficientLevel(0) == 0);
  CHECK(haarCoefficientLevel(3) == 0);
  CHECK(haarCoefficientLevel(4) == 1);
  CHECK(haarCoefficientLevel(15) == 1);
  CHECK(haarCoefficientLevel(16) == 2);
}

TEST_CASE("compression keeps the budget, the largest coefficients and bounded errors", "[compact]") {
  const int level = 3;
  const uint32_t cells = 6u << (2 * level), vertices = 200, channels = 3;
  std::vector<float> dense;
  for (uint32_t r = 0; r < vertices * channels; ++r) {
    std::vector<float> row = randomRow(level, 7 + r);
    // Rows of very different energies and smoothness: a shared threshold must favour the strong.
    const float gain = 1.0f + float(r % 7) * 3.0f;
    for (uint32_t j = 0; j < cells; ++j) row[j] = gain * (row[j] * float(r % 3) * 0.1f + std::sin(0.05f * float(j)));
    dense.insert(dense.end(), row.begin(), row.end());
  }
  const size_t rows = size_t(vertices) * channels;
  std::vector<float> scratch(size_t(1) << (2 * level)), coeff(cells), back(cells);
  // The brute-force ranking of every coefficient magnitude.
  std::vector<float> magnitudes;
  double total = 0;
  for (size_t r = 0; r < rows; ++r) {
    haarForwardRow(dense.data() + r * cells, level, coeff.data(), scratch.data());
    for (float c : coeff) {
      magnitudes.push_back(std::fabs(c));
      total += double(c) * c;
    }
  }
  std::sort(magnitudes.begin(), magnitudes.end(), std::greater<float>());

  SECTION("keep K per row") {
    for (double keep : {4.0, 20.0, 100.0}) {
      INFO("keep " << keep);
      HaarTransport t = compressHaar(dense.data(), vertices, level, channels, {HaarBudget::Kind::Keep, keep});
      CHECK(haarTransportProblem(t).empty());
      const double want = keep * double(rows);
      // The budget exactly: whole bins above the threshold, the rest from the boundary bin.
      CHECK(double(t.kept()) == want);
      // Every coefficient kept is at least as large as any dropped one, up to the bin width (2^(1/128)
      // = 1.0054: inside the boundary bin, row order decides).
      const float threshold = magnitudes[size_t(want) - 1];
      for (size_t r = 0; r < rows; ++r) {
        haarForwardRow(dense.data() + r * cells, level, coeff.data(), scratch.data());
        for (uint32_t j = 0; j < cells; ++j) {
          const bool kept = (t.masks[r * t.wordsPerRow() + j / 32] >> (j % 32)) & 1u;
          if (kept) REQUIRE(std::fabs(coeff[j]) >= threshold / 1.0055f);
          else REQUIRE(std::fabs(coeff[j]) <= threshold * 1.0055f);
        }
      }
    }
  }
  SECTION("an error target") {
    for (double error : {0.01, 0.05, 0.2}) {
      INFO("error " << error);
      HaarTransport t = compressHaar(dense.data(), vertices, level, channels, {HaarBudget::Kind::Error, error});
      double diff = 0;
      for (size_t r = 0; r < rows; ++r) {
        decompressHaarRow(t, r, back.data(), scratch.data());
        for (uint32_t j = 0; j < cells; ++j) diff += std::pow(double(back[j]) - dense[r * cells + j], 2);
      }
      // Dropped coefficients within the target; 16-bit rounding adds at most half a step per value.
      double quantisation = 0;
      for (size_t r = 0; r < rows; ++r) quantisation += 0.25 * double(t.scales[r]) * t.scales[r] * double(cells);
      CHECK(std::sqrt(diff) <= error * std::sqrt(total) + std::sqrt(quantisation));
      CHECK(t.kept() < rows * cells);
    }
  }
  SECTION("keeping everything reconstructs to 16-bit precision") {
    HaarTransport t = compressHaar(dense.data(), vertices, level, channels, {HaarBudget::Kind::Keep, double(cells)});
    for (size_t r = 0; r < rows; ++r) {
      decompressHaarRow(t, r, back.data(), scratch.data());
      // Each of the row's coefficients is off by at most half a step: the row's error is at most
      // that times sqrt(cells) in L2, hence in any one cell.
      const double bound = 0.5 * t.scales[r] * std::sqrt(double(cells)) + 1e-6;
      for (uint32_t j = 0; j < cells; ++j) REQUIRE(std::fabs(back[j] - dense[r * cells + j]) <= bound);
    }
  }
  SECTION("bad budgets are named") {
    CHECK_THROWS_WITH(compressHaar(dense.data(), vertices, level, channels, {HaarBudget::Kind::Keep, 0.5}),
                      Catch::Contains("keep must be in 1..384"));
    CHECK_THROWS_WITH(compressHaar(dense.data(), vertices, level, channels, {HaarBudget::Kind::Keep, 385}),
                      Catch::Contains("keep must be in"));
    CHECK_THROWS_WITH(compressHaar(dense.data(), vertices, level, channels, {HaarBudget::Kind::Error, 1.0}),
                      Catch::Contains("error must be in (0, 1)"));
    std::vector<float> bad = dense;
    bad[cells * 5 + 3] = std::nanf("");
    CHECK_THROWS_WITH(compressHaar(bad.data(), vertices, level, channels, {HaarBudget::Kind::Keep, 10}),
                      Catch::Contains("row 5 is not finite"));
  }
}

TEST_CASE("the host relight of a compact transport is its dot product in the Haar basis", "[compact]") {
  const int level = 2;
  const uint32_t cells = 6u << (2 * level), vertices = 30;
  std::vector<float> dense;
  for (uint32_t v = 0; v < vertices; ++v) {
    std::vector<float> row = randomRow(level, 500 + v);
    dense.insert(dense.end(), row.begin(), row.end());
  }
  std::vector<float> light(3 * cells);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 2.0f);
  for (float& x : light) x = u(rng);
  HaarTransport t = compressHaar(dense.data(), vertices, level, 1, {HaarBudget::Kind::Keep, double(cells)});
  std::vector<float> rgb = relightHaarReference(t, light.data());
  for (uint32_t v = 0; v < vertices; ++v)
    for (int c = 0; c < 3; ++c) {
      double expect = 0, norm = 0;
      for (uint32_t j = 0; j < cells; ++j) {
        expect += double(dense[v * cells + j]) * light[3 * j + c];
        norm += double(light[3 * j + c]) * light[3 * j + c];
      }
      // Cauchy-Schwarz on the quantisation error of the row.
      const double bound = 0.5 * t.scales[v] * std::sqrt(double(cells)) * std::sqrt(norm) + 1e-5;
      REQUIRE(std::fabs(rgb[3 * v + c] - expect) <= bound);
    }
}

TEST_CASE("compressing 64 cells at a time gives compressHaar's transport bit for bit", "[compact]") {
  for (int level : {3, 4}) {
    const uint32_t cells = 6u << (2 * level), vertices = 150, channels = 3;
    std::vector<float> dense;
    for (uint32_t r = 0; r < vertices * channels; ++r) {
      std::vector<float> row = randomRow(level, 900 + r);
      // Repeated rows make ties at the threshold, where row order decides.
      if (r % 5 == 1) row = randomRow(level, 900 + r - 1);
      for (uint32_t j = 0; j < cells; ++j) row[j] = row[j] * 0.2f + std::cos(0.01f * float(j * (r % 4 + 1)));
      dense.insert(dense.end(), row.begin(), row.end());
    }
    const size_t rows = size_t(vertices) * channels;
    for (HaarBudget budget : {HaarBudget{HaarBudget::Kind::Keep, 17.0}, HaarBudget{HaarBudget::Kind::Keep, 200.0},
                              HaarBudget{HaarBudget::Kind::Error, 0.05}}) {
      INFO("level " << level << " budget " << budget.value);
      const HaarTransport whole = compressHaar(dense.data(), vertices, level, channels, budget);
      HaarChunkCompressor chunked(vertices, level, channels, budget);
      std::vector<uint32_t> order(chunked.chunks());
      std::iota(order.begin(), order.end(), 0u);
      std::mt19937 rng(level);
      std::vector<float> chunk(rows * 64);
      auto give = [&](bool collect) {
        std::shuffle(order.begin(), order.end(), rng);  // the bake's order is not the cells' order
        for (uint32_t c : order) {
          for (size_t r = 0; r < rows; ++r)
            std::copy(dense.begin() + std::ptrdiff_t(r * cells + c * 64), dense.begin() + std::ptrdiff_t(r * cells + c * 64 + 64),
                      chunk.begin() + std::ptrdiff_t(r * 64));
          if (collect) chunked.collect(c * 64, chunk.data());
          else chunked.observe(c * 64, chunk.data());
        }
      };
      give(false);
      give(true);
      const HaarTransport t = chunked.finish();
      CHECK(haarTransportProblem(t).empty());
      CHECK(t.masks == whole.masks);
      CHECK(t.offsets == whole.offsets);
      CHECK(t.scales == whole.scales);
      CHECK(t.values == whole.values);
    }
  }
  HaarChunkCompressor early(10, 3, 1, {HaarBudget::Kind::Keep, 4});
  std::vector<float> zeros(10 * 64, 0.0f);
  CHECK_THROWS_WITH(early.collect(0, zeros.data()), Catch::Contains("collect before every chunk was observed"));
  CHECK_THROWS_WITH(HaarChunkCompressor(10, 2, 1, {HaarBudget::Kind::Keep, 4}), Catch::Contains("level 3 or more"));
  // A bad value in a worker thread's rows comes back as the error, not a terminate.
  HaarChunkCompressor big(4000, 3, 1, {HaarBudget::Kind::Keep, 4});
  std::vector<float> rows(4000 * 64, 1.0f);
  rows[3999 * 64 + 5] = std::nanf("");
  CHECK_THROWS_WITH(big.observe(0, rows.data()), Catch::Contains("row 3999 is not finite"));
}
