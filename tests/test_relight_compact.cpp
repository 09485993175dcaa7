// Compact (Haar) transports end to end on a baked scene with shadows and interreflection: the device
// relight against the host's double-precision sum, the error against Cauchy-Schwarz bounds from the
// dense transport, the .pprt file (version 2) with its checks, and the C API.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <vector>

#include "api_util.h"
#include "engine_device.h"
#include "io/pprt_file.h"
#include "pprt/pprt.h"
#include "pprt/pprt.hpp"
#include "shapes.h"
#include "support.h"
#include "transport/bake.h"

using namespace pprt;
using pprt_test::errorMessage;
using pprt_test::newCommittedDevice;

namespace {

// A sphere on a ground plane: occluded vertices, a crease, IR.
std::shared_ptr<Transport> bakedScene(int level, float r = 0.8f, float g = 0.8f, float b = 0.8f) {
  pprt_test::Mesh m = pprt_test::merge(pprt_test::translate(pprt_test::icosphere(2, 0.5), 0, 0.5, 0),
                                       pprt_test::plane(2.0, 12));
  SceneData s = pprt_test::toScene(m, 0.8f);
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    s.albedo[3 * v] = r;
    s.albedo[3 * v + 1] = g;
    s.albedo[3 * v + 2] = b;
  }
  BakeOptions o;
  o.level = level;
  o.bounces = 3;
  return runBake(pprt_test::engineDevice(), std::make_shared<SceneData>(s), o, {}).transport;
}

std::vector<float> randomLight(int level, uint32_t seed, bool peaked) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> l(size_t(18) << (2 * level));
  for (float& x : l) x = u(rng);
  if (peaked)
    for (int k = 0; k < 3; ++k) l[3 * 5 + k] = 500.0f;  // a small bright source
  return l;
}

std::vector<float> readAll(const Transport& t) {
  std::vector<float> v(t.floatCount());
  t.read(v.data());
  return v;
}

}  // namespace

TEST_CASE("compact relighting on the device matches the host sum and the dense transport's bound", "[compact]") {
  for (bool rgb : {false, true}) {
    const int level = 3;
    auto dense = rgb ? bakedScene(level, 0.9f, 0.5f, 0.2f) : bakedScene(level);
    REQUIRE(dense->channels == (rgb ? 3u : 1u));
    const std::vector<float> T = readAll(*dense);
    for (double keep : {8.0, 40.0, 200.0}) {
      INFO((rgb ? "rgb" : "grey") << ", keep " << keep);
      auto compact = compressTransport(*dense, {HaarBudget::Kind::Keep, keep});
      REQUIRE(compact->compact());
      CHECK(compact->vertices == dense->vertices);
      CHECK(compact->positions == dense->positions);
      CHECK(compact->storedBytes() < dense->bytes());
      const std::vector<float> Tc = readAll(*compact);
      for (bool peaked : {false, true}) {
        const std::vector<float> light = randomLight(level, 11, peaked);
        const std::vector<float> got = relightHost(*compact, light);
        const std::vector<float> host = relightHaarReference(*compact->haar, light.data());
        const std::vector<float> exact = relightHost(*dense, light);
        for (uint32_t v = 0; v < dense->vertices; ++v)
          for (int c = 0; c < 3; ++c) {
            const size_t i = 3 * size_t(v) + c;
            REQUIRE(got[i] == Approx(host[i]).epsilon(1e-4).margin(1e-5));
            // |(T - T') . L| <= ||T - T'|| ||L|| for the vertex's row of the channel.
            const size_t row = (size_t(rgb ? c : 0) * dense->vertices + v) * dense->cells;
            double d2 = 0, l2 = 0;
            for (uint32_t j = 0; j < dense->cells; ++j) {
              d2 += std::pow(double(T[row + j]) - Tc[row + j], 2);
              l2 += double(light[3 * j + c]) * light[3 * j + c];
            }
            REQUIRE(std::fabs(got[i] - exact[i]) <= std::sqrt(d2 * l2) * 1.001 + 1e-4);
          }
      }
    }
    // More coefficients, less error, under a peaked light.
    const std::vector<float> light = randomLight(level, 12, true);
    const std::vector<float> exact = relightHost(*dense, light);
    double previous = 1e30;
    for (double keep : {4.0, 16.0, 64.0, 256.0}) {
      const std::vector<float> got = relightHost(*compressTransport(*dense, {HaarBudget::Kind::Keep, keep}), light);
      double e = 0, n = 0;
      for (size_t i = 0; i < got.size(); ++i) {
        e += std::pow(double(got[i]) - exact[i], 2);
        n += double(exact[i]) * exact[i];
      }
      INFO("keep " << keep << " relative error " << std::sqrt(e / n));
      CHECK(std::sqrt(e / n) < previous);
      previous = std::sqrt(e / n);
    }
    CHECK(previous < 1e-3);
  }
}

TEST_CASE("compact relighting indexes every level: 16-bit indices up to level 6, 32-bit at level 7", "[compact]") {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int level : {0, 1, 6, 7}) {
    INFO("level " << level);
    const uint32_t vertices = 3, channels = 3, cells = uint32_t(6) << (2 * level);
    std::vector<float> dense(size_t(channels) * vertices * cells);
    for (float& x : dense) x = u(rng);
    auto haar = std::make_shared<HaarTransport>(
        compressHaar(dense.data(), vertices, uint32_t(level), channels, {HaarBudget::Kind::Keep, 0.4 * cells}));
    // The listed indices are the masks' set bits, row after row.
    const std::vector<uint32_t> index = haarIndices<uint32_t>(*haar);
    REQUIRE(index.size() == haar->kept());
    size_t k = 0;
    for (size_t r = 0; r < haar->rows(); ++r)
      for (uint32_t j = 0; j < cells; ++j)
        if (haar->masks[r * haar->wordsPerRow() + j / 32] >> (j % 32) & 1u) REQUIRE(index[k++] == j);
    if (level == 7) CHECK_THROWS_AS(haarIndices<uint16_t>(*haar), Error);
    Transport t(pprt_test::engineDevice(), haar);
    std::vector<float> light(size_t(3) * cells);
    for (float& x : light) x = u(rng) + 1.0f;
    const std::vector<float> host = relightHaarReference(*haar, light.data());
    for (int twice = 0; twice < 2; ++twice) {  // the second relight reuses the index buffer
      const std::vector<float> got = relightHost(t, light);
      for (size_t i = 0; i < got.size(); ++i) REQUIRE(got[i] == Approx(host[i]).epsilon(1e-4).margin(1e-4));
    }
  }
}

TEST_CASE("compact transports round-trip through .pprt version 2; dense files stay version 1", "[compact][io]") {
  auto dense = bakedScene(2);
  auto compact = compressTransport(*dense, {HaarBudget::Kind::Error, 0.01});
  const std::string dir = pprt_test::tempDir();
  const std::string densePath = dir + "/dense.pprt", compactPath = dir + "/compact.pprt";
  saveTransport(*dense, densePath);
  saveTransport(*compact, compactPath);
  auto versionOf = [](const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    unsigned char h[40];
    f.read(reinterpret_cast<char*>(h), sizeof h);
    return std::make_pair(uint32_t(h[8]) | uint32_t(h[9]) << 8, uint32_t(h[32]) | uint32_t(h[33]) << 8);
  };
  CHECK(versionOf(densePath) == std::make_pair(1u, 1u));    // version 1, byte-planed float32
  CHECK(versionOf(compactPath) == std::make_pair(2u, 2u));  // version 2, Haar
  TransportFile f = readTransportFile(compactPath);
  REQUIRE(f.haar);
  CHECK(f.transport.empty());
  CHECK(f.haar->masks == compact->haar->masks);
  CHECK(f.haar->values == compact->haar->values);
  CHECK(f.haar->scales == compact->haar->scales);
  CHECK(f.haar->offsets == compact->haar->offsets);
  CHECK(f.positions == dense->positions);
  CHECK(f.triangles == dense->triangles);
  CHECK_FALSE(readTransportFile(densePath).haar);

  // Damage: a flipped byte in the last block (the report or geometry) or a cut file is named.
  std::vector<char> bytes;
  {
    std::ifstream in(compactPath, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  const std::string bad = dir + "/bad.pprt";
  auto writeBad = [&](const std::vector<char>& b) {
    std::ofstream out(bad, std::ios::binary);
    out.write(b.data(), std::streamsize(b.size()));
  };
  std::vector<char> flipped = bytes;
  flipped[80] ^= 0x40;  // inside the first block (the scales)
  writeBad(flipped);
  CHECK_THROWS_WITH(readTransportFile(bad), Catch::Contains(bad) && (Catch::Contains("checksum") || Catch::Contains("corrupt") ||
                                                                      Catch::Contains("inflate") || Catch::Contains("zlib")));
  writeBad(std::vector<char>(bytes.begin(), bytes.begin() + std::ptrdiff_t(bytes.size() / 2)));
  CHECK_THROWS_WITH(readTransportFile(bad), Catch::Contains(bad) && Catch::Contains("truncated"));
}

TEST_CASE("the C API compresses, relights and saves compact transports", "[compact][api]") {
  PPRTDevice dev = nullptr;
  REQUIRE(newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  pprt::DeviceRef device(dev);
  pprt_test::Mesh m = pprt_test::merge(pprt_test::translate(pprt_test::icosphere(1, 0.5), 0, 0.5, 0),
                                       pprt_test::plane(2.0, 6));
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                 m.triangles.size() / 3, nullptr, &s) == PPRT_ERROR_NONE);
  pprt::SceneRef scene(s);
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  pprt::BakeRef bake(b);
  REQUIRE(pprtSetBakeInt(b, "level", 2) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(b, &t) == PPRT_ERROR_NONE);
  pprt::TransportRef dense(t, dev);

  PPRTTransport c = nullptr;
  CHECK(pprtCompressTransport(t, "most", 10, &c) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK_THAT(errorMessage(dev), Catch::Contains("unknown budget 'most'"));
  CHECK(pprtCompressTransport(t, "keep", 97, &c) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK_THAT(errorMessage(dev), Catch::Contains("keep must be in 1..96"));
  CHECK(pprtCompressTransport(t, "error", 0, &c) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK_THAT(errorMessage(dev), Catch::Contains("error must be in (0, 1)"));
  CHECK(c == nullptr);
  REQUIRE(pprtCompressTransport(t, "keep", 24, &c) == PPRT_ERROR_NONE);
  pprt::TransportRef compact(c, dev);
  CHECK(compact.getInt("compact") == 1);
  CHECK(dense.getInt("compact") == 0);
  const int64_t vertices = compact.getInt("vertices");
  CHECK(compact.getInt("coefficients") >= 24 * vertices);
  CHECK(compact.getInt("coefficients") <= 25 * vertices);
  CHECK(compact.getInt("bytes") < dense.getInt("bytes"));
  CHECK(dense.getInt("bytes") == 4 * dense.getInt("coefficients"));
  struct _cl_mem* buffer = nullptr;
  CHECK(pprtGetTransportCLBuffer(c, &buffer) == PPRT_ERROR_INVALID_OPERATION);
  CHECK_THAT(errorMessage(dev), Catch::Contains("compact transport has no dense buffer"));

  // The three relight entry points agree on the compact form.
  std::vector<float> light = randomLight(2, 5, true);
  std::vector<float> viaArray = compact.relight(light);
  PPRTEnvironment e = nullptr;
  REQUIRE(pprtNewEnvironment(dev, "constant:1,2,3", &e) == PPRT_ERROR_NONE);
  pprt::EnvironmentRef env(e, dev);
  REQUIRE(pprtCommitEnvironment(e) == PPRT_ERROR_NONE);
  std::vector<float> constant = compact.relight(env);
  std::vector<float> constantLight;
  for (int j = 0; j < 96; ++j) constantLight.insert(constantLight.end(), {1.0f, 2.0f, 3.0f});
  std::vector<float> constantArray = compact.relight(constantLight);
  for (size_t i = 0; i < constant.size(); ++i) REQUIRE(constant[i] == Approx(constantArray[i]).epsilon(1e-6));
  const std::string path = pprt_test::tempDir() + "/api.pprt";
  compact.save(path);
  pprt::TransportRef loaded = device.loadTransport(path);
  CHECK(loaded.getInt("compact") == 1);
  CHECK(loaded.relight(light) == viaArray);
  // The reconstruction has the dense shape.
  CHECK(loaded.read().size() == dense.read().size());

  // The bake option: compressed while baking, equal to compressing afterwards.
  CHECK(pprtSetBakeFloat(b, "compress_keep", 0.5) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK_THAT(errorMessage(dev), Catch::Contains("'compress_keep' must be 0 (off) or >= 1"));
  REQUIRE(pprtSetBakeFloat(b, "compress_keep", 24) == PPRT_ERROR_NONE);
  double keep = 0;
  REQUIRE(pprtGetBakeFloat(b, "compress_keep", &keep) == PPRT_ERROR_NONE);
  CHECK(keep == 24);
  REQUIRE(pprtSetBakeInt(b, "level", 3) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport baked = nullptr;
  REQUIRE(pprtExecuteBake(b, &baked) == PPRT_ERROR_NONE);
  pprt::TransportRef compactBake(baked, dev);
  CHECK(compactBake.getInt("compact") == 1);
  CHECK(compactBake.getInt("coefficients") == 24 * vertices);
}

TEST_CASE("a compressing bake gives the compressed dense bake bit for bit, every level compact", "[compact]") {
  pprt_test::Mesh m = pprt_test::merge(pprt_test::translate(pprt_test::icosphere(2, 0.5), 0, 0.5, 0),
                                       pprt_test::plane(2.0, 12));
  for (bool rgb : {false, true}) {
    SceneData s = pprt_test::toScene(m, 0.8f);
    if (rgb)
      for (size_t v = 0; v < s.vertexCount(); ++v) s.albedo[3 * v + 2] = 0.3f;
    auto scene = std::make_shared<SceneData>(s);
    for (int level : {3, 4}) {
      for (double keep : {10.0, 100.0}) {
        INFO((rgb ? "rgb" : "grey") << " level " << level << " keep " << keep);
        BakeOptions o;
        o.level = level;
        o.bounces = 3;
        auto dense = runBake(pprt_test::engineDevice(), scene, o, {}).transport;
        o.compressKeep = keep;
        BakeResult r = runBake(pprt_test::engineDevice(), scene, o, {});
        REQUIRE(r.transport->compact());
        auto expected = compressTransport(*dense, {HaarBudget::Kind::Keep, keep});
        CHECK(r.transport->bounces == dense->bounces);
        CHECK(r.transport->haar->masks == expected->haar->masks);
        CHECK(r.transport->haar->scales == expected->haar->scales);
        CHECK(r.transport->haar->values == expected->haar->values);
        CHECK(r.levels.back().transportBytes == int64_t(expected->storedBytes()));
        CHECK(r.levels.back().bouncesRun == int(dense->bounces));
      }
    }
  }
  // Progressive: every level is published compact (the coarse ones compressed whole).
  BakeOptions o;
  o.level = 3;
  o.bounces = 2;
  o.progressive = true;
  o.compressKeep = 20;
  std::vector<int> compactLevels;
  BakeCallbacks cb;
  cb.onLevel = [&](const std::shared_ptr<Transport>& t, const LevelReport& rep) {
    if (t->compact()) compactLevels.push_back(rep.level);
    return true;
  };
  runBake(pprt_test::engineDevice(), std::make_shared<SceneData>(pprt_test::toScene(m, 0.8f)), o, cb);
  CHECK(compactLevels == std::vector<int>{0, 1, 2, 3});
}
