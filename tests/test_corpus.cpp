// Issue 8: every file of the corpus of bad inputs (tests/corpus, written by tests/make_corpus.py)
// through the C API: pprtNewSceneFromFile (meshes), pprtNewEnvironment + pprtCommitEnvironment
// (environment maps), pprtLoadTransport (.pprt). Each must fail with an error code (never crash or
// hang), leave the out-parameter untouched, and give a message naming the file and the problem.
// The good/ controls (one valid file per format, written by the same generator) must load, so each
// bad case fails because of its defect.
#include <catch2/catch.hpp>

#include <chrono>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "pprt/pprt.h"
#include "api_util.h"

namespace {

const std::string kCorpus = std::string(PPRT_TESTS_DIR) + "/corpus";

struct Case {
  std::string kind, path, expect;
};

std::vector<Case> manifest() {
  std::ifstream in(kCorpus + "/MANIFEST");
  REQUIRE(in.good());
  std::vector<Case> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    Case c;
    std::getline(ss, c.kind, '\t');
    std::getline(ss, c.path, '\t');
    std::getline(ss, c.expect, '\t');
    c.path = kCorpus + "/" + c.path;
    out.push_back(c);
  }
  return out;
}

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

struct Device {
  PPRTDevice dev = nullptr;
  Device() { REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE); }
  ~Device() { pprtReleaseDevice(dev); }
  // The pending error's message, or the last one taken (a query clears the pending error).
  mutable std::string last;
  std::string message() const {
    std::string m = pprt_test::errorMessage(dev);
    if (!m.empty()) last = m;
    return last;
  }
};

// Runs one file through its loader; returns the error (NONE on success) and the message.
PPRTError load(PPRTDevice dev, const std::string& kind, const std::string& path, bool* outTouched) {
  *outTouched = false;
  if (kind == "mesh") {
    PPRTScene s = nullptr;
    PPRTError e = pprtNewSceneFromFile(dev, path.c_str(), &s);
    if (s) {
      *outTouched = e != PPRT_ERROR_NONE;
      pprtReleaseScene(s);
    }
    return e;
  }
  if (kind == "env") {
    PPRTEnvironment env = nullptr;
    PPRTError e = pprtNewEnvironment(dev, path.c_str(), &env);
    if (e != PPRT_ERROR_NONE) {
      *outTouched = env != nullptr;
      return e;
    }
    e = pprtCommitEnvironment(env);
    pprtReleaseEnvironment(env);
    return e;
  }
  PPRTTransport t = nullptr;
  PPRTError e = pprtLoadTransport(dev, path.c_str(), &t);
  if (t) {
    *outTouched = e != PPRT_ERROR_NONE;
    pprtReleaseTransport(t);
  }
  return e;
}

}  // namespace

TEST_CASE("the good controls of the corpus load", "[corpus]") {
  Device d;
  const char* good[][2] = {{"mesh", "good/tet.ply"},    {"mesh", "good/tet_binary.ply"}, {"mesh", "good/tet.obj"},
                           {"mesh", "good/tet.off"},    {"mesh", "good/tet.stl"},        {"mesh", "good/tet_ascii.stl"},
                           {"env", "good/latlong.exr"}, {"env", "good/latlong.hdr"},     {"env", "good/latlong.pfm"},
                           {"env", "good/latlong_grey.pfm"}, {"pprt", "good/tri.pprt"},  {"pprt", "good/tri_rgb.pprt"},
                           {"pprt", "good/tri_planes.pprt"}};
  for (auto& g : good) {
    const std::string path = kCorpus + "/" + g[1];
    INFO(path);
    bool touched = false;
    PPRTError e = load(d.dev, g[0], path, &touched);
    INFO(d.message());
    CHECK(e == PPRT_ERROR_NONE);
  }
  // The byte-planed file (dtype 1, written by the Python generator) holds the same floats as the
  // plain one (dtype 0).
  auto readValues = [&](const std::string& name) {
    PPRTTransport t = nullptr;
    std::vector<float> v(18, -1.0f);
    if (pprtLoadTransport(d.dev, (kCorpus + "/good/" + name).c_str(), &t) == PPRT_ERROR_NONE) {
      CHECK(pprtReadTransport(t, v.data(), v.size()) == PPRT_ERROR_NONE);
      pprtReleaseTransport(t);
    }
    return v;
  };
  const std::vector<float> plain = readValues("tri.pprt"), planed = readValues("tri_planes.pprt");
  CHECK(plain[17] == float(0.25 + 0.01 * 17));
  CHECK(plain == planed);
  // An STL triangle with a repeated corner is dropped as degenerate (OpenMesh's reader drops it).
  PPRTScene scene = nullptr;
  REQUIRE(pprtNewSceneFromFile(d.dev, (kCorpus + "/good/tet_degenerate.stl").c_str(), &scene) == PPRT_ERROR_NONE);
  int64_t triangles = 0, degenerate = 0;
  REQUIRE(pprtGetSceneInt(scene, "triangles", &triangles) == PPRT_ERROR_NONE);
  REQUIRE(pprtGetSceneInt(scene, "degenerate_triangles", &degenerate) == PPRT_ERROR_NONE);
  CHECK(triangles == 4);
  CHECK(degenerate == 1);
  pprtReleaseScene(scene);
  // The good lat-long EXR holds what the generator wrote: texel (x, y) = (v, v/2, v + 1/4).
  PPRTEnvironment env = nullptr;
  REQUIRE(pprtNewEnvironment(d.dev, (kCorpus + "/good/latlong.exr").c_str(), &env) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(env) == PPRT_ERROR_NONE);
  const char* layout = nullptr;
  REQUIRE(pprtGetEnvironmentString(env, "layout", &layout) == PPRT_ERROR_NONE);
  CHECK(std::string(layout) == "auto");  // the option as set
  REQUIRE(pprtGetEnvironmentString(env, "layout_used", &layout) == PPRT_ERROR_NONE);
  CHECK(std::string(layout) == "latlong");  // what the file is
  pprtReleaseEnvironment(env);
  // The good .pprt: 3 vertices, level 0, the generator's values.
  PPRTTransport t = nullptr;
  REQUIRE(pprtLoadTransport(d.dev, (kCorpus + "/good/tri.pprt").c_str(), &t) == PPRT_ERROR_NONE);
  int64_t v = 0, cells = 0;
  REQUIRE(pprtGetTransportInt(t, "vertices", &v) == PPRT_ERROR_NONE);
  REQUIRE(pprtGetTransportInt(t, "cells", &cells) == PPRT_ERROR_NONE);
  CHECK(v == 3);
  CHECK(cells == 6);
  std::vector<float> values(18);
  REQUIRE(pprtReadTransport(t, values.data(), values.size()) == PPRT_ERROR_NONE);
  CHECK(values[17] == Approx(0.25 + 0.17));
  pprtReleaseTransport(t);
}

TEST_CASE("every bad file of the corpus gives a clear error through the C API", "[corpus]") {
  std::vector<Case> cases = manifest();
  REQUIRE(cases.size() >= 100);
  Device d;
  int meshes = 0, envs = 0, pprts = 0;
  for (const Case& c : cases) {
    INFO(c.kind << " " << c.path);
    auto start = std::chrono::steady_clock::now();
    bool touched = false;
    PPRTError e = load(d.dev, c.kind, c.path, &touched);
    double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::string msg = d.message();
    INFO("error " << pprtGetErrorString(e) << ": " << msg);
    CHECK(e != PPRT_ERROR_NONE);
    CHECK(e != PPRT_ERROR_UNKNOWN);  // a std::exception that nothing turned into a clear error
    CHECK_FALSE(touched);
    // The message names the file (as given) and the problem.
    CHECK(msg.find(c.path) != std::string::npos);
    CHECK(msg.size() > c.path.size() + 8);
    if (!c.expect.empty()) CHECK(lower(msg).find(lower(c.expect)) != std::string::npos);
    CHECK(seconds < 10.0);  // no hang (the files are tiny)
    meshes += c.kind == "mesh";
    envs += c.kind == "env";
    pprts += c.kind == "pprt";
  }
  CHECK(meshes >= 40);
  CHECK(envs >= 30);
  CHECK(pprts >= 20);
}

TEST_CASE("corpus files fed to the wrong loader also fail cleanly", "[corpus]") {
  // Every bad and good file through every loader: no crash, no hang, and a message naming the file
  // whenever it fails (a good file of another kind must fail too: the loaders check magic numbers).
  std::vector<Case> cases = manifest();
  const char* good[] = {"good/tet.ply", "good/tet.stl", "good/latlong.exr", "good/latlong.hdr", "good/latlong.pfm",
                        "good/tri.pprt"};
  for (const char* g : good) cases.push_back({"", kCorpus + "/" + g, ""});
  Device d;
  for (const Case& c : cases) {
    for (const char* kind : {"env", "pprt"}) {
      if (c.kind == kind) continue;
      INFO(kind << " loader on " << c.path);
      bool touched = false;
      PPRTError e = load(d.dev, kind, c.path, &touched);
      if (e == PPRT_ERROR_NONE) {
        // Only a file of that kind may load.
        CHECK(((std::string(kind) == "env" && c.path.find("good/latlong") != std::string::npos) ||
               (std::string(kind) == "pprt" && c.path.find("good/tri") != std::string::npos)));
        continue;
      }
      INFO(d.message());
      CHECK_FALSE(touched);
      CHECK(d.message().find(c.path) != std::string::npos);
    }
  }
}
