// The .pprt file and the radiance PLY (docs/design.md, ".pprt files"): exact round trips, every kind of damage reported
// by name, atomic writes.
#include <catch2/catch.hpp>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "io/pprt_file.h"
#include "io/testing.h"
#include "scene/scene.h"
#include "support.h"

using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void writeFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), std::streamsize(bytes.size()));
  REQUIRE(out.good());
}

uint32_t u32(const std::string& s, size_t at) {
  uint32_t v = 0;
  for (int k = 3; k >= 0; --k) v = v << 8 | uint8_t(s[at + k]);
  return v;
}
uint64_t u64(const std::string& s, size_t at) { return uint64_t(u32(s, at)) | uint64_t(u32(s, at + 4)) << 32; }
void setU32(std::string& s, size_t at, uint32_t v) {
  for (int k = 0; k < 4; ++k) s[at + k] = char(uint8_t(v >> (8 * k)));
}
// Re-seals the header after an edit, to reach the checks behind the CRC.
void resealHeader(std::string& s) {
  setU32(s, 48, uint32_t(crc32(0, reinterpret_cast<const Bytef*>(s.data()), 48)));
}

// Lowers the writer's block size for one test.
struct BlockBytes {
  size_t old;
  explicit BlockBytes(size_t b) : old(pprt::setTransportBlockBytes(b)) {}
  ~BlockBytes() { pprt::setTransportBlockBytes(old); }
};

// Bit patterns a float copy could disturb: NaN payloads, -0, denormals, infinities.
float bits(uint32_t b) {
  float f;
  std::memcpy(&f, &b, 4);
  return f;
}

pprt::TransportFile sample(uint32_t vertices, uint32_t level, uint32_t channels) {
  pprt::TransportFile t;
  t.vertexCount = vertices;
  t.level = level;
  t.cellCount = 6u << (2 * level);
  t.channels = channels;
  t.bounces = 5;
  t.transport.resize(size_t(channels) * vertices * t.cellCount);
  uint32_t x = 12345;
  for (auto& v : t.transport) {
    x = x * 1664525u + 1013904223u;
    v = bits(x);  // every bit pattern, NaNs included
  }
  for (uint32_t v = 0; v < vertices; ++v) {
    for (int k = 0; k < 3; ++k) {
      t.positions.push_back(float(v) * 0.25f + float(k));
      t.normals.push_back(k == 1 ? 1.0f : 0.0f);
    }
  }
  for (uint32_t v = 0; v + 2 < vertices; v += 3) t.triangles.insert(t.triangles.end(), {v, v + 1, v + 2});
  t.report = "{\"rays\": 42, \"note\": \"bake report\"}";
  return t;
}

bool sameBits(const void* a, const void* b, size_t bytes) { return bytes == 0 || std::memcmp(a, b, bytes) == 0; }

void checkEqual(const pprt::TransportFile& a, const pprt::TransportFile& b) {
  CHECK(a.vertexCount == b.vertexCount);
  CHECK(a.level == b.level);
  CHECK(a.cellCount == b.cellCount);
  CHECK(a.channels == b.channels);
  CHECK(a.bounces == b.bounces);
  REQUIRE(a.transport.size() == b.transport.size());
  CHECK(sameBits(a.transport.data(), b.transport.data(), 4 * a.transport.size()));
  REQUIRE(a.positions.size() == b.positions.size());
  CHECK(sameBits(a.positions.data(), b.positions.data(), 4 * a.positions.size()));
  REQUIRE(a.normals.size() == b.normals.size());
  CHECK(sameBits(a.normals.data(), b.normals.data(), 4 * a.normals.size()));
  CHECK(a.triangles == b.triangles);
  CHECK(a.report == b.report);
}

// The error reading path throws: pprt::Error with PPRT_ERROR_IO, naming the file.
std::string readError(const std::string& path) {
  try {
    pprt::readTransportFile(path);
  } catch (const pprt::Error& e) {
    CHECK(e.code() == PPRT_ERROR_IO);
    std::string m = e.what();
    CHECK_THAT(m, Contains(path));
    return m;
  }
  FAIL("readTransportFile(" << path << ") did not throw");
  return "";
}

struct BlockInfo {
  size_t at;  // offset of the block header
  std::string tag;
  uint64_t raw, compressed;
};

// Walks the blocks of a well-formed file (the test's own reading of the format).
std::vector<BlockInfo> blocksOf(const std::string& s) {
  std::vector<BlockInfo> out;
  size_t at = u32(s, 12);
  uint32_t n = u32(s, 44);
  for (uint32_t b = 0; b < n; ++b) {
    BlockInfo i{at, s.substr(at, 4), u64(s, at + 4), u64(s, at + 12)};
    out.push_back(i);
    at += 24 + i.compressed;
  }
  REQUIRE(at == s.size());
  return out;
}

std::vector<std::string> listDir(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  return names;
}

}  // namespace

TEST_CASE("transport file round trip is bitwise exact", "[io]") {
  std::string dir = pprt_test::tempDir();
  std::string path = dir + "/t.pprt";

  SECTION("small, RGB") {
    pprt::TransportFile t = sample(10, 1, 3);
    t.transport[0] = bits(0x7fc00001u);  // a NaN with a payload
    t.transport[1] = -0.0f;
    t.transport[2] = bits(1u);  // smallest denormal
    pprt::writeTransportFile(path, t);
    std::string s = readFile(path);
    CHECK(s.compare(0, 8, std::string("PPRT\0\r\n\x1a", 8)) == 0);
    CHECK(u32(s, 8) == 1);
    CHECK(u32(s, 12) == 52);
    CHECK(u32(s, 16) == 10);
    CHECK(u32(s, 44) == 5);  // one block per section
    std::vector<BlockInfo> blocks = blocksOf(s);
    CHECK(blocks[0].tag == "TRNS");
    CHECK(blocks[1].tag == "POSN");
    CHECK(blocks[2].tag == "NRML");
    CHECK(blocks[3].tag == "TRIS");
    CHECK(blocks[4].tag == "RPRT");
    checkEqual(pprt::readTransportFile(path), t);
    CHECK(listDir(dir) == std::vector<std::string>{"t.pprt"});
  }

  SECTION("no triangles, empty report, grey, level 0") {
    pprt::TransportFile t = sample(2, 0, 1);
    t.triangles.clear();
    t.report.clear();
    pprt::writeTransportFile(path, t);
    CHECK(u32(readFile(path), 44) == 3);
    checkEqual(pprt::readTransportFile(path), t);
  }

  SECTION("many small blocks") {
    BlockBytes small(1000);
    pprt::TransportFile t = sample(50, 2, 3);  // 57,600 transport bytes: 58 blocks
    pprt::writeTransportFile(path, t);
    CHECK(u32(readFile(path), 44) == 58 + 1 + 1 + 1 + 1);
    checkEqual(pprt::readTransportFile(path), t);
  }

  SECTION("more than 64 MiB: several real blocks") {
    // 12,000 vertices x 1,536 cells = 70.3 MiB of a cheap pattern.
    pprt::TransportFile t;
    t.vertexCount = 12000;
    t.level = 4;
    t.cellCount = 1536;
    t.transport.resize(size_t(12000) * 1536);
    for (size_t i = 0; i < t.transport.size(); ++i) t.transport[i] = float(i % 977) * 0.125f;
    t.positions.assign(3 * 12000, 1.5f);
    t.normals.assign(3 * 12000, 0.5f);
    t.triangles = {0, 1, 2, 11997, 11998, 11999};
    size_t previous = pprt::setTransportBlockBytes(64u << 20);  // the format's largest blocks
    pprt::writeTransportFile(path, t);
    pprt::setTransportBlockBytes(previous);
    pprt::TransportFile r = pprt::readTransportFile(path);
    std::vector<BlockInfo> blocks = blocksOf(readFile(path));
    REQUIRE(blocks.size() == 5);  // TRNS x 2, POSN, NRML, TRIS; no report
    CHECK(blocks[0].raw == 64ull << 20);
    CHECK(blocks[1].tag == "TRNS");
    CHECK(blocks[2].tag == "POSN");
    CHECK(blocks[0].raw + blocks[1].raw == 4ull * 12000 * 1536);
    checkEqual(r, t);
  }
}

TEST_CASE("damaged transport files are rejected by name", "[io]") {
  std::string dir = pprt_test::tempDir();
  std::string good = dir + "/good.pprt", bad = dir + "/bad.pprt";
  BlockBytes small(256);  // block 3 is still transport data
  pprt::writeTransportFile(good, sample(20, 1, 1));  // 1,920 bytes of transport: 8 blocks
  const std::string s = readFile(good);
  const std::vector<BlockInfo> blocks = blocksOf(s);
  REQUIRE(blocks[3].tag == "TRNS");
  auto flipped = [&](size_t at, uint8_t mask = 0x01) {
    std::string c = s;
    c[at] = char(uint8_t(c[at]) ^ mask);
    writeFile(bad, c);
    return bad;
  };

  SECTION("each header byte") {
    for (size_t at = 0; at < 52; ++at) {
      INFO("header byte " << at);
      std::string m = readError(flipped(at));
      if (at < 8) CHECK_THAT(m, Contains("not a pprt file (bad magic)"));
      else if (at < 12) CHECK_THAT(m, Contains("unsupported version"));
      else if (at >= 16) CHECK_THAT(m, Contains("header checksum mismatch"));
    }
    CHECK_THAT(readError(flipped(8, 0x06)), Contains("unsupported version 7 (this build reads 1 and 2)"));
  }

  SECTION("each byte of a block header") {
    const size_t b = blocks[3].at;
    for (size_t k = 0; k < 24; ++k)
      for (uint8_t mask : {uint8_t(0x01), uint8_t(0x80)}) {
        INFO("block header byte " << k << " mask " << int(mask));
        std::string m = readError(flipped(b + k, mask));
        CHECK_THAT(m, Contains("block 3"));
        if (k < 4) CHECK_THAT(m, Contains("unknown tag"));
        if (k >= 20) CHECK_THAT(m, Contains("block 3 (TRNS) checksum mismatch"));
      }
  }

  SECTION("compressed data") {
    const size_t b = blocks[3].at + 24;
    for (size_t k = 0; k < blocks[3].compressed; ++k) {
      INFO("data byte " << k);
      std::string m = readError(flipped(b + k));
      CHECK_THAT(m, Contains("block 3 (TRNS)"));
    }
    // A flip inside the deflate data that still inflates is caught by a checksum.
    CHECK_THAT(readError(flipped(b + blocks[3].compressed - 1)), Contains("block 3 (TRNS) checksum mismatch"));
  }

  SECTION("wrong magic, future version, bad dtype, absurd sizes") {
    writeFile(bad, "GARBAGE! this is not a transport file at all, but it is long enough");
    CHECK_THAT(readError(bad), Contains("not a pprt file (bad magic)"));
    writeFile(bad, "ply\nformat ascii 1.0\n");
    CHECK_THAT(readError(bad), Contains("bad magic"));
    std::string c = s;
    setU32(c, 8, 7);
    writeFile(bad, c);
    CHECK_THAT(readError(bad), Contains("unsupported version 7 (this build reads 1 and 2)"));
    c = s;
    setU32(c, 32, 3);
    resealHeader(c);
    writeFile(bad, c);
    CHECK_THAT(readError(bad), Contains("unsupported dtype 3"));
    c = s;
    setU32(c, 16, 0xffffffffu);  // 4 billion vertices in a 4 KB file: refused before allocating
    resealHeader(c);
    writeFile(bad, c);
    CHECK_THAT(readError(bad), Contains("declares more data than"));
    c = s;
    setU32(c, 24, 25);  // cells that do not match the level
    resealHeader(c);
    writeFile(bad, c);
    CHECK_THAT(readError(bad), Contains("bad header"));
    c = s;
    setU32(c, 12, 9);
    writeFile(bad, c);
    CHECK_THAT(readError(bad), Contains("bad header (header size 9)"));
    c = s;
    setU32(c, 44, u32(c, 44) - 1);  // one block fewer: the rest is trailing data
    resealHeader(c);
    writeFile(bad, c);
    CHECK_THAT(readError(bad), Contains("trailing data"));
  }

  SECTION("truncation anywhere") {
    const size_t cuts[] = {0, 5, 12, 30, 51, 52, 60, blocks[3].at + 10, blocks[3].at + 30, s.size() - 1};
    for (size_t cut : cuts) {
      INFO("cut at " << cut);
      writeFile(bad, s.substr(0, cut));
      CHECK_THAT(readError(bad), Contains("truncated"));
    }
    writeFile(bad, s + "x");
    CHECK_THAT(readError(bad), Contains("trailing data"));
    CHECK_THAT(readError(dir + "/missing.pprt"), Contains("No such file"));
  }

  CHECK_NOTHROW(pprt::readTransportFile(good));
}

TEST_CASE("writers validate their input and report write failures", "[io]") {
  std::string dir = pprt_test::tempDir();
  pprt::TransportFile t = sample(10, 1, 1);
  t.transport.pop_back();
  try {
    pprt::writeTransportFile(dir + "/x.pprt", t);
    FAIL("no error");
  } catch (const pprt::Error& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
    CHECK_THAT(std::string(e.what()), Contains("transport has"));
  }
  t = sample(10, 1, 1);
  t.cellCount = 25;
  CHECK_THROWS_AS(pprt::writeTransportFile(dir + "/x.pprt", t), pprt::Error);
  t = sample(10, 1, 1);
  t.triangles[4] = 10;
  CHECK_THROWS_WITH(pprt::writeTransportFile(dir + "/x.pprt", t), Contains("triangle 1 references vertex 10"));
  CHECK(listDir(dir).empty());

  std::string missing = dir + "/no/such/folder/x.pprt";
  try {
    pprt::writeTransportFile(missing, sample(10, 1, 1));
    FAIL("no error");
  } catch (const pprt::Error& e) {
    CHECK(e.code() == PPRT_ERROR_IO);
    CHECK_THAT(std::string(e.what()), Contains(missing) && Contains("No such file"));
  }
  CHECK_THROWS_WITH(pprt::writeRadiancePly(missing, {0, 0, 0}, {0, 0, 1}, {}, {1, 1, 1}),
                    Contains(missing) && Contains("cannot write"));
  CHECK_THROWS_WITH(pprt::writeRadiancePly(dir + "/x.ply", {0, 0, 0}, {0, 0, 1}, {}, {1, 1}), Contains("rgb has 2"));
}

TEST_CASE("writeAtomically leaves either the whole file or nothing", "[io]") {
  std::string dir = pprt_test::tempDir();
  std::string path = dir + "/out.bin";

  // A writer that fails halfway: no temporary, no target.
  CHECK_THROWS_WITH(pprt::writeAtomically(path,
                                          [&](const std::string& tmp) {
                                            CHECK(fs::path(tmp).parent_path() == fs::path(dir));
                                            CHECK_THAT(tmp, Contains(path + ".tmp."));
                                            writeFile(tmp, "half");
                                            throw std::runtime_error("disk on fire");
                                          }),
                    "disk on fire");
  CHECK(listDir(dir).empty());

  pprt::writeAtomically(path, [](const std::string& tmp) { writeFile(tmp, "complete"); });
  CHECK(readFile(path) == "complete");
  CHECK(listDir(dir) == std::vector<std::string>{"out.bin"});

  // A failed rewrite keeps the previous version.
  CHECK_THROWS(pprt::writeAtomically(path, [](const std::string& tmp) {
    writeFile(tmp, "partial");
    throw pprt::Error(PPRT_ERROR_IO, "fail");
  }));
  CHECK(readFile(path) == "complete");
  CHECK(listDir(dir) == std::vector<std::string>{"out.bin"});

  // A writer that writes nothing is an error too, not an empty file.
  CHECK_THROWS_AS(pprt::writeAtomically(dir + "/none.bin", [](const std::string&) {}), pprt::Error);
  CHECK(listDir(dir) == std::vector<std::string>{"out.bin"});
}

TEST_CASE("writeAtomically removes the temporaries of killed writers of the same file", "[io]") {
  std::string dir = pprt_test::tempDir();
  std::string path = dir + "/out.bin";
  // A pid that has exited: a child reaped before its number is used.
  pid_t dead = fork();
  REQUIRE(dead >= 0);
  if (dead == 0) _exit(0);
  waitpid(dead, nullptr, 0);
  char hostName[256] = {0};
  gethostname(hostName, sizeof hostName - 1);
  std::string host = hostName;
  std::replace(host.begin(), host.end(), '.', '_');
  const std::string stale = path + ".tmp." + host + "." + std::to_string(dead) + ".0";
  const std::string live = path + ".tmp." + host + "." + std::to_string(getppid()) + ".0";  // a running process
  const std::string other = dir + "/other.bin.tmp." + host + "." + std::to_string(dead) + ".0";  // another target
  const std::string remote = path + ".tmp.some-other-node." + std::to_string(dead) + ".0";  // another host
  writeFile(stale, "half");
  writeFile(live, "in progress");
  writeFile(other, "half");
  writeFile(remote, "half");
  pprt::writeAtomically(path, [](const std::string& tmp) { writeFile(tmp, "complete"); });
  CHECK(readFile(path) == "complete");
  CHECK(!fs::exists(stale));
  CHECK(fs::exists(live));
  CHECK(fs::exists(other));
  CHECK(fs::exists(remote));
}

TEST_CASE("radiance PLY is parseable and round-trips its values", "[io]") {
  std::string dir = pprt_test::tempDir();
  std::string path = dir + "/radiance.ply";
  pprt_test::Mesh m = pprt_test::icosphere(1);
  const size_t nv = m.positions.size() / 3, nt = m.triangles.size() / 3;
  std::vector<float> normals(m.positions), rgb(3 * nv);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = float(i) * 0.01f + 0.001f;
  pprt::writeRadiancePly(path, m.positions, normals, m.triangles, rgb);
  CHECK(listDir(dir) == std::vector<std::string>{"radiance.ply"});

  std::string s = readFile(path);
  size_t end = s.find("end_header\n");
  REQUIRE(end != std::string::npos);
  std::istringstream header(s.substr(0, end));
  std::vector<std::string> lines;
  for (std::string l; std::getline(header, l);)
    if (l.rfind("comment", 0) != 0) lines.push_back(l);
  std::vector<std::string> want = {"ply",
                                   "format binary_little_endian 1.0",
                                   "element vertex " + std::to_string(nv),
                                   "property float x",
                                   "property float y",
                                   "property float z",
                                   "property float red",
                                   "property float green",
                                   "property float blue",
                                   "property float nx",
                                   "property float ny",
                                   "property float nz",
                                   "element face " + std::to_string(nt),
                                   "property list uchar int vertex_indices"};
  CHECK(lines == want);
  const char* body = s.data() + end + 11;
  REQUIRE(s.size() == end + 11 + 36 * nv + 13 * nt);
  for (size_t v = 0; v < nv; ++v) {
    float rec[9];
    std::memcpy(rec, body + 36 * v, 36);
    for (int k = 0; k < 3; ++k) {
      CHECK(rec[k] == m.positions[3 * v + k]);
      CHECK(rec[3 + k] == rgb[3 * v + k]);
      CHECK(rec[6 + k] == normals[3 * v + k]);
    }
  }
  for (size_t f = 0; f < nt; ++f) {
    const char* r = body + 36 * nv + 13 * f;
    CHECK(uint8_t(r[0]) == 3);
    int32_t idx[3];
    std::memcpy(idx, r + 1, 12);
    for (int k = 0; k < 3; ++k) CHECK(uint32_t(idx[k]) == m.triangles[3 * f + k]);
  }

  // An independent reader (OpenMesh, through loadScene) sees the same geometry and normals.
  pprt::SceneData scene = pprt::loadScene(path);
  CHECK(scene.positions == m.positions);
  CHECK(scene.triangles == m.triangles);
  CHECK(scene.fileNormals);
}
