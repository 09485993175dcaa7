// The cluster layer's pieces without MPI: task partitioning, the zlib block codec, visibility parts
// joined back, DS rows of a range, V1's bounce-major IR over row ranges (bit-identical to runBake),
// and the threshold model's sanity. The MPI runs themselves are in tests/cli_cluster.sh.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <numeric>
#include <random>

#include "cluster/budget.h"
#include "cluster/codec.h"
#include "cluster/model.h"
#include "cluster/partition.h"
#include "cluster/parts.h"
#include "sphere/cells.h"
#include "support.h"
#include "transport/bake.h"
#include "visibility/visibility.h"

using namespace pprt;
using namespace pprt::cluster;

namespace {

std::shared_ptr<ClDevice> testDevice() {
  static std::shared_ptr<ClDevice> dev =
      std::make_shared<ClDevice>(std::map<std::string, std::string>{{"threads", "2"}}, nullptr);
  return dev;
}

// A sphere resting on a plane: occlusion, interreflection, straddling cells.
SceneData testScene(float albedo = 0.8f) {
  pprt_test::Mesh m = pprt_test::merge(pprt_test::translate(pprt_test::icosphere(2, 0.5), 0, 0.5, 0), pprt_test::plane(2.0, 10));
  return pprt_test::toScene(m, albedo);
}

Visibility traced(const SceneData& s, const SceneBvh& bvh, int level, const Visibility* prev, size_t b = 0,
                  size_t e = SIZE_MAX) {
  VisibilityOptions o;
  o.level = level;
  o.threads = 2;
  o.previous = prev;
  o.vertexBegin = b;
  o.vertexEnd = e;
  return computeVisibility(s, bvh, o);
}

// Splits [0, n) at random points.
std::vector<Range> randomRanges(size_t n, int pieces, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<uint64_t> cuts{0, n};
  for (int i = 0; i < pieces - 1; ++i) cuts.push_back(rng() % (n + 1));
  std::sort(cuts.begin(), cuts.end());
  std::vector<Range> out;
  for (size_t i = 0; i + 1 < cuts.size(); ++i) out.push_back({cuts[i], cuts[i + 1]});
  return out;
}

void requireSameVisibility(const Visibility& a, const Visibility& b) {
  REQUIRE(a.rowStart == b.rowStart);
  REQUIRE(a.entries.size() == b.entries.size());
  REQUIRE(std::memcmp(a.entries.data(), b.entries.data(), a.entries.size() * sizeof(OccludedEntry)) == 0);
  REQUIRE(a.occludedMask == b.occludedMask);
  REQUIRE(a.straddleStart == b.straddleStart);
  REQUIRE(a.straddleCells == b.straddleCells);
  REQUIRE(a.A.rowVertex == b.A.rowVertex);
  REQUIRE(a.A.rowPtr == b.A.rowPtr);
  REQUIRE(a.A.cols == b.A.cols);
  REQUIRE(std::memcmp(a.A.vals.data(), b.A.vals.data(), a.A.vals.size() * 4) == 0);
  CHECK(a.A.nnzBeforeMerge == b.A.nnzBeforeMerge);
  CHECK(a.raysTraced == b.raysTraced);
  CHECK(a.raysReused == b.raysReused);
  CHECK(a.occludedRays == b.occludedRays);
  CHECK(a.rowsWithOcclusion == b.rowsWithOcclusion);
}

}  // namespace

TEST_CASE("adaptive partitioning: tasks tile the pass, start large, shrink, respect min and alignment", "[cluster]") {
  for (uint64_t n : {uint64_t(0), uint64_t(1), uint64_t(63), uint64_t(1000), uint64_t(35947), uint64_t(1) << 22})
    for (int w : {1, 2, 3, 11}) {
      PartitionRule rule;
      std::vector<Range> plan = planTasks(n, w, rule);
      uint64_t at = 0;
      for (size_t i = 0; i < plan.size(); ++i) {
        REQUIRE(plan[i].begin == at);
        REQUIRE(plan[i].size() > 0);
        at = plan[i].end;
        if (i + 1 < plan.size()) {
          CHECK(plan[i].size() % rule.align == 0);
          CHECK(plan[i].size() >= rule.minSize);
          CHECK(plan[i + 1].size() <= plan[i].size());
        }
      }
      REQUIRE(at == n);
      if (n >= 100000) {
        // The first task is about 1/(2W) of the pass, the last ones the minimum.
        CHECK(double(plan[0].size()) >= double(n) / (2.0 * w));
        CHECK(double(plan[0].size()) <= double(n) / (2.0 * w) + 64);
        CHECK(plan[plan.size() - 2].size() == rule.minSize);
        CHECK(plan.size() < size_t(2 * w * 20));
      }
    }
  std::vector<size_t> order = taskOrder(50, 12345);
  std::vector<size_t> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  std::vector<size_t> identity(50);
  std::iota(identity.begin(), identity.end(), size_t(0));
  CHECK(sorted == identity);
  CHECK(order != identity);
  CHECK(taskOrder(50, 0) == identity);
}

TEST_CASE("zlib broadcast blocks round trip; corrupt or mismatched blocks are errors", "[cluster][codec]") {
  std::vector<uint8_t> smooth(1 << 20), noise(100000);
  for (size_t i = 0; i < smooth.size() / 4; ++i) {
    float f = (i / 64) % 4 == 0 ? 0.0f : 0.25f + 0.001f * float(i % 97);
    std::memcpy(&smooth[4 * i], &f, 4);
  }
  std::mt19937 rng(7);
  for (auto& b : noise) b = uint8_t(rng());
  for (const auto* data : {&smooth, &noise})
    for (bool compress : {true, false}) {
      Block b = encodeBlock(data->data(), data->size(), compress);
      CHECK(b.rawBytes == data->size());
      CHECK(b.payloadBytes == b.payload.size());
      if (!compress) CHECK(b.compressed == 0);
      if (compress && data == &smooth) {
        CHECK(b.compressed == 1);
        CHECK(b.payloadBytes * 4 < b.rawBytes);
      }
      if (compress && data == &noise) CHECK(b.compressed == 0);  // incompressible: sent raw
      std::vector<uint8_t> back(data->size());
      decodeBlock(b.payload.data(), b.payload.size(), b.compressed != 0, back.data(), back.size());
      CHECK(back == *data);
    }
  Block b = encodeBlock(smooth.data(), smooth.size(), true);
  std::vector<uint8_t> back(smooth.size());
  std::vector<uint8_t> bad = b.payload;
  bad[bad.size() / 2] ^= 0x5a;
  CHECK_THROWS(decodeBlock(bad.data(), bad.size(), true, back.data(), back.size()));
  CHECK_THROWS(decodeBlock(b.payload.data(), b.payload.size(), true, back.data(), back.size() - 1));
  CHECK_THROWS(decodeBlock(smooth.data(), 10, false, back.data(), 11));
  Block empty = encodeBlock(nullptr, 0, true);
  CHECK(empty.payloadBytes == 0);
  CHECK(blockCount(0, 4096) == 0);
  CHECK(blockCount(4097, 4096) == 2);
}

TEST_CASE("visibility traced over random vertex ranges and joined equals the whole, with ray reuse", "[cluster][parts]") {
  SceneData s = testScene();
  auto dev = testDevice();
  SceneBvh bvh(dev->embree(), s);
  const size_t nv = s.vertexCount();
  Visibility whole1 = traced(s, bvh, 1, nullptr);
  Visibility whole2 = traced(s, bvh, 2, &whole1);  // runBake's progressive path: level 2 reusing level 1
  for (uint64_t seed : {1u, 2u, 3u}) {
    // Level 1 without a parent, level 2 with the parent rows of each range travelling with it.
    for (int level : {1, 2}) {
      std::vector<VisPart> parts;
      std::vector<Range> ranges = randomRanges(nv, 2 + int(seed) * 2, seed);
      std::shuffle(ranges.begin(), ranges.end(), std::mt19937_64(seed));  // any task order
      for (const Range& r : ranges) {
        Visibility parent;
        if (level == 2) {
          ByteWriter w;
          writeParentRows(w, whole1, r.begin, r.end);
          ByteReader rd(w.bytes(), "parent");
          parent = readParentRows(rd, nv, 1, r.begin, r.end);
        }
        Visibility v = traced(s, bvh, level, level == 2 ? &parent : nullptr, r.begin, r.end);
        ByteWriter w;
        writePart(w, extractPart(v, r.begin, r.end));
        ByteReader rd(w.bytes(), "part");
        parts.push_back(readPart(rd));
        CHECK(rd.left() == 0);
      }
      Visibility joined = assembleVisibility(parts, nv, level);
      requireSameVisibility(joined, level == 1 ? whole1 : whole2);
    }
  }
  // Parts that leave a gap are refused.
  std::vector<VisPart> gap;
  gap.push_back(extractPart(whole1, 0, nv / 2));
  gap.push_back(extractPart(whole1, nv / 2 + 1, nv));
  CHECK_THROWS(assembleVisibility(gap, nv, 1));
  // A truncated part is an error, not a crash.
  ByteWriter w;
  writePart(w, extractPart(whole1, 0, nv));
  ByteReader rd(w.bytes().data(), w.bytes().size() / 2, "half a part");
  CHECK_THROWS(readPart(rd));
}

TEST_CASE("V1: DS rows of ranges and bounce-major IR over row ranges equal runBake bit for bit", "[cluster][parts]") {
  auto dev = testDevice();
  for (int level : {0, 2, 3}) {  // level 2: 96 cells, a partial last chunk
    for (float albedo : {0.8f, 0.95f}) {
      SceneData s = testScene(albedo);
      BakeOptions o;
      o.level = level;
      o.bounces = 8;
      o.threads = 2;
      BakeResult ref = runBake(dev, std::make_shared<SceneData>(s), o, {});
      std::vector<float> want(ref.transport->floatCount());
      ref.transport->read(want.data());

      SceneBvh bvh(dev->embree(), s);
      Visibility vis = traced(s, bvh, level, nullptr);
      const size_t nv = s.vertexCount();
      const uint32_t cells = uint32_t(vis.cells), ch = 1;
      std::vector<float> T(size_t(ch) * nv * cells);
      for (const Range& r : randomRanges(nv, 5, uint64_t(level) + 10)) {
        std::vector<float> rows = directRows(dev, s, extractPart(vis, r.begin, r.end), level, ch, o);
        std::copy(rows.begin(), rows.end(), T.begin() + long(r.begin * cells));
      }
      RowIr ir(dev, s, vis.A, ch);
      const size_t rows = vis.A.rows(), chunkFloats = size_t(ch) * nv * kIrWidth;
      LevelReport rep;
      std::vector<double> active;
      bounceMajorIr(vis.A, ch, uint32_t(nv), cells, o, T, rep, active,
                    [&](int, const std::vector<uint32_t>&, std::vector<float>& prev,
                        const std::vector<uint32_t>& widths, std::vector<float>& energy, std::vector<float>& next) {
                      const size_t na = widths.size();
                      next.assign(prev.size(), 0.0f);
                      for (const Range& r : randomRanges(rows, 4, widths.size() * 7 + 1)) {
                        std::vector<float> e, v;
                        ir.run(prev.data(), widths, r.begin, r.end, e, v);
                        const size_t n = r.size();
                        for (size_t c = 0; c < na; ++c) {
                          std::copy(e.begin() + long(c * n), e.begin() + long((c + 1) * n),
                                    energy.begin() + long(c * rows + r.begin));
                          for (size_t k = 0; k < n; ++k)
                            std::memcpy(next.data() + c * chunkFloats + size_t(vis.A.rowVertex[r.begin + k]) * kIrWidth,
                                        v.data() + (c * n + k) * kIrWidth, kIrWidth * sizeof(float));
                        }
                      }
                    });
      INFO("level " << level << " albedo " << albedo);
      const LevelReport& rr = ref.levels[0];
      CHECK(rep.bouncesRun == rr.bouncesRun);
      REQUIRE(rep.bounceEnergy.size() == rr.bounceEnergy.size());
      for (size_t b = 0; b < rep.bounceEnergy.size(); ++b) CHECK(rep.bounceEnergy[b] == rr.bounceEnergy[b]);
      REQUIRE(T.size() == want.size());
      CHECK(std::memcmp(T.data(), want.data(), T.size() * 4) == 0);
      CHECK(!active.empty());
    }
  }
}

TEST_CASE("threshold model: costs move the predictions the right way; the forecast follows the sparsity trend",
          "[cluster][model]") {
  LevelShape L;
  L.level = 4;
  L.vertices = 35000;
  L.cells = 1536;
  L.raysTraced = 20e6;
  L.raysTested = 30e6;
  L.occludedFraction = 0.1;
  L.rowsA = 33000;
  L.nnz = 6.5e6;
  L.chunks = 24;
  L.chunkBounces = 24 * 3;
  L.activePerBounce = {24, 24, 24};
  L.visBytes = 100e6;
  Costs c;
  c.rayMs = 2e-4;
  c.dsMs = 1e-5;
  c.nzMs = 1e-5;
  c.taskMs = 1;
  c.bcastBytesPerMs = 117e3 / 2;
  c.p2pBytesPerMs = 117e3;
  c.compressBytesPerMs = 136e3;
  c.decompressBytesPerMs = 390e3;
  c.ratioA = 1.7, c.ratioT0 = 3.9, c.ratioTb = 2;
  c.publishBytesPerMs = 100e3;
  Setup s;
  s.workers = 11;
  Prediction v1 = predictV1(L, c, s, 0), v2 = predictV2(L, c, s, 0);
  CHECK(v1.totalMs > 0);
  CHECK(v2.totalMs > 0);
  CHECK(v1.traceMs == Approx(v2.traceMs));
  CHECK(v1.restMs() + v1.traceMs == Approx(v1.totalMs));
  // More workers: V1's IR shrinks, V2's IR does not.
  Setup more = s;
  more.workers = 22;
  CHECK(predictV1(L, c, more, 0).irMs < v1.irMs);
  CHECK(predictV2(L, c, more, 0).irMs == Approx(v2.irMs));
  // A faster network helps V1 only; a denser I (more nnz) costs V2 more than V1.
  Costs fast = c;
  fast.bcastBytesPerMs *= 10, fast.p2pBytesPerMs *= 10;
  CHECK(predictV1(L, fast, s, 0).commMs < v1.commMs);
  LevelShape dense = L;
  dense.nnz *= 4;
  CHECK(predictV2(L, c, s, 0).irMs * 3 < predictV2(dense, c, s, 0).irMs);
  CHECK(predictV2(dense, c, s, 0).irMs - v2.irMs > predictV1(dense, c, s, 0).irMs - v1.irMs);
  // Broadcasts: zlib pays on Gigabit at these speeds and ratios, not on a link 20x faster than zlib;
  // auto takes the faster of the two in both cases.
  {
    const double bytes = 64e6;
    Costs on = c, off = c, autoZ = c;
    on.compress = true, off.compress = false, autoZ.compressAuto = true;
    CHECK(broadcastMs(bytes, 2, on, s) < broadcastMs(bytes, 2, off, s));
    CHECK(broadcastMs(bytes, 2, autoZ, s) == Approx(broadcastMs(bytes, 2, on, s)));
    for (Costs* k : {&on, &off, &autoZ}) k->bcastBytesPerMs = 20 * c.compressBytesPerMs;
    CHECK(broadcastMs(bytes, 2, off, s) < broadcastMs(bytes, 2, on, s));
    CHECK(broadcastMs(bytes, 2, autoZ, s) == Approx(broadcastMs(bytes, 2, off, s)));
  }
  // The previous level's master work delays both modes' publication alike.
  CHECK(predictV2(L, c, s, v2.traceMs + 500).waitMs == Approx(500));
  // Forecast: 4x the cells, tested fraction toward one half, sparsity and nnz following the trend.
  LevelShape a = L, b = L;
  a.level = 2, a.cells = 96, a.chunks = 2, a.raysTested = 0.61 * a.vertices * 96, a.occludedFraction = 0.14, a.nnz = 0.9e6;
  a.chunkBounces = 6;
  b.level = 3, b.cells = 384, b.chunks = 6, b.raysTested = 0.555 * b.vertices * 384, b.occludedFraction = 0.11, b.nnz = 2.4e6;
  b.chunkBounces = 18;
  LevelShape f = forecastShape({a, b}, 4);
  CHECK(f.cells == 1536);
  CHECK(f.raysTested / (f.vertices * f.cells) == Approx(0.5275).epsilon(0.01));
  CHECK(f.occludedFraction < b.occludedFraction);
  CHECK(f.occludedFraction > 0.08);
  CHECK(f.nnz == Approx(2.4e6 * 2.4 / 0.9).epsilon(0.01));
  CHECK(f.chunkBounces == Approx(24 * 3));
}


TEST_CASE("threads per rank from the node's affinity masks: shared cores divided, bound cores kept", "[cluster]") {
  using Masks = std::vector<std::vector<int>>;
  // Unbound: every rank may use every core, so they share them.
  CHECK(threadBudget(Masks{{0, 1, 2, 3}, {0, 1, 2, 3}}, 0) == 2);
  CHECK(threadBudget(Masks{{0, 1}, {0, 1}, {0, 1}}, 2) == 1);  // oversubscribed: at least 1
  // Bound (mpiexec -bind-to core:2): each mask is the rank's own share already. Dividing the
  // affinity count by the ranks on the node (the old rule) gave 1 here.
  CHECK(threadBudget(Masks{{0, 1}, {2, 3}}, 0) == 2);
  CHECK(threadBudget(Masks{{0, 1}, {2, 3}}, 1) == 2);
  CHECK(threadBudget(Masks{{0, 1, 2, 3, 4, 5, 6, 7}, {8, 9, 10, 11, 12, 13, 14, 15}}, 1) == 8);
  // Overlapping masks: a shared core counts half.
  CHECK(threadBudget(Masks{{0, 1, 2}, {2, 3}}, 0) == 2);  // 1 + 1 + 1/2
  CHECK(threadBudget(Masks{{0, 1, 2}, {2, 3}}, 1) == 1);  // 1/2 + 1
  CHECK(threadBudget(Masks{{5}}, 0) == 1);
  CHECK(nodeCpus(Masks{{0, 1}, {2, 3}}) == 4);
  CHECK(nodeCpus(Masks{{0, 1, 2}, {2, 3}}) == 4);
  CHECK(nodeCpus(Masks{{0, 1}, {0, 1}}) == 2);
  CHECK_THROWS(threadBudget(Masks{{0}}, 1));
}

TEST_CASE("partitioning with a largest task: tiles the pass, no task above the cap", "[cluster]") {
  for (uint64_t n : {uint64_t(1), uint64_t(1000), uint64_t(35947)})
    for (int w : {1, 2, 5}) {
      PartitionRule rule{2, 64, 64, (n + 15) / 16};
      std::vector<Range> plan = planTasks(n, w, rule);
      uint64_t at = 0;
      for (const Range& r : plan) {
        REQUIRE(r.begin == at);
        CHECK(r.size() <= std::max<uint64_t>(64, rule.maxSize / 64 * 64));
        at = r.end;
      }
      CHECK(at == n);
    }
}

TEST_CASE("chunks packed in place equal packChunks, and unpack back", "[cluster][parts]") {
  const size_t rows = 37;
  const std::vector<uint32_t> columns{64, 17, 64, 1, 40};
  std::vector<float> chunks(columns.size() * rows * kIrWidth);
  std::mt19937 rng(5);
  for (float& x : chunks) x = float(rng() % 1000) / 7.0f;
  const Bytes want = packChunks(chunks, columns, rows);
  std::vector<float> inPlace = chunks;
  const size_t n = packChunksInPlace(inPlace, columns, rows);
  REQUIRE(n * sizeof(float) == want.size());
  CHECK(std::memcmp(inPlace.data(), want.data(), want.size()) == 0);
  std::vector<float> back = unpackChunks(want, columns, rows);
  for (size_t c = 0; c < columns.size(); ++c)
    for (size_t r = 0; r < rows; ++r)
      for (size_t j = 0; j < kIrWidth; ++j) {
        const size_t i = (c * rows + r) * kIrWidth + j;
        REQUIRE(back[i] == (j < columns[c] ? chunks[i] : 0.0f));
      }
  std::vector<float> tooFew(rows * kIrWidth);
  CHECK_THROWS(packChunksInPlace(tooFew, columns, rows));
}
