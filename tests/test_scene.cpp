// Mesh loading: meshes written here in every supported format (the core suite), the shared data
// meshes (cases tagged [data]: SOURCES.md §1), and the bad files a user will hand us.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

#include "scene/scene.h"
#include "support.h"

using Catch::Matchers::Contains;

namespace {

void writeFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), std::streamsize(bytes.size()));
  REQUIRE(out.good());
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

template <class T> void put(std::string& s, T v) { s.append(reinterpret_cast<const char*>(&v), sizeof v); }

template <class T> void putBE(std::string& s, T v) {
  char b[sizeof v];
  std::memcpy(b, &v, sizeof v);
  for (size_t i = 0; i < sizeof v; ++i) s.push_back(b[sizeof v - 1 - i]);
}

// The error loadScene throws for path (it must throw pprt::Error with the code and name the file).
std::string loadError(const std::string& path, PPRTError code = PPRT_ERROR_IO) {
  try {
    pprt::loadScene(path);
  } catch (const pprt::Error& e) {
    CHECK(e.code() == code);
    std::string m = e.what();
    CHECK_THAT(m, Contains(path));
    return m;
  }
  FAIL("loadScene(" << path << ") did not throw");
  return "";
}

std::string arraysError(const std::vector<float>& p, const std::vector<uint32_t>& t) {
  try {
    pprt::sceneFromArrays(p.data(), p.size() / 3, t.data(), t.size() / 3, nullptr);
  } catch (const pprt::Error& e) {
    CHECK(e.code() == PPRT_ERROR_INVALID_ARGUMENT);
    return e.what();
  }
  FAIL("sceneFromArrays did not throw");
  return "";
}

// Every referenced normal unit and finite, every unreferenced one zero; flags agree with counts.
void checkNormals(const pprt::SceneData& s) {
  REQUIRE(s.normals.size() == s.positions.size());
  REQUIRE(s.referenced.size() == s.vertexCount());
  int64_t unref = 0, bad = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    double x = s.normals[3 * v], y = s.normals[3 * v + 1], z = s.normals[3 * v + 2];
    double l = std::sqrt(x * x + y * y + z * z);
    if (s.referenced[v]) {
      if (!(std::fabs(l - 1) < 1e-5)) ++bad;
    } else {
      ++unref;
      if (l != 0) ++bad;
    }
  }
  CHECK(bad == 0);
  CHECK(unref == s.unreferencedVertices);
}

const char* kTriHeader =
    "ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\nproperty float z\n"
    "element face %d\nproperty list uchar int vertex_indices\nend_header\n";

std::string asciiPly(int nv, int nf, const std::string& body) {
  char h[512];
  std::snprintf(h, sizeof h, kTriHeader, nv, nf);
  return h + body;
}

// A tetrahedron as a binary PLY, optionally with uchar colours.
std::string binaryPly(bool bigEndian, bool colors) {
  const float p[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  const int f[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  std::string s = std::string("ply\nformat ") + (bigEndian ? "binary_big_endian" : "binary_little_endian") +
                  " 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n";
  if (colors) s += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  s += "element face 4\nproperty list uchar int vertex_indices\nend_header\n";
  for (int v = 0; v < 4; ++v) {
    for (int k = 0; k < 3; ++k) bigEndian ? putBE(s, p[v][k]) : put(s, p[v][k]);
    if (colors)
      for (int k = 0; k < 3; ++k) s.push_back(char(uint8_t(v * 60 + k * 10)));
  }
  for (auto& t : f) {
    s.push_back(3);
    for (int k = 0; k < 3; ++k) bigEndian ? putBE(s, t[k]) : put(s, t[k]);
  }
  return s;
}

}  // namespace

TEST_CASE("bunny loads with the file's vertex order and its unreferenced vertices", "[scene][data]") {
  std::string path = pprt_test::dataFile("meshes/bun_zipper.ply");
  pprt::SceneData s = pprt::loadScene(path);
  CHECK(s.vertexCount() == 35947);
  CHECK(s.triangleCount() == 69451);
  CHECK(s.inputTriangles == 69451);
  CHECK(s.degenerateTriangles == 0);
  CHECK(s.unreferencedVertices == 1113);
  CHECK_FALSE(s.fileNormals);
  CHECK_FALSE(s.fileColors);
  CHECK(s.greyAlbedo());
  CHECK(s.albedo[0] == 0.8f);
  CHECK(s.source == path);
  checkNormals(s);

  // Vertex 0 and the last vertex are the first and last vertex lines, bit for bit.
  std::string text = readFile(path);
  size_t body = text.find("end_header\n");
  REQUIRE(body != std::string::npos);
  std::istringstream in(text.substr(body + 11));
  std::string line, last;
  std::getline(in, line);
  float x, y, z;
  REQUIRE(std::sscanf(line.c_str(), "%f %f %f", &x, &y, &z) == 3);
  CHECK(s.positions[0] == x);
  CHECK(s.positions[1] == y);
  CHECK(s.positions[2] == z);
  for (int i = 1; i < 35947; ++i) std::getline(in, last);
  REQUIRE(std::sscanf(last.c_str(), "%f %f %f", &x, &y, &z) == 3);
  CHECK(s.positions[3 * 35946] == x);
  CHECK(s.positions[3 * 35946 + 2] == z);

  // Bounding box of SOURCES.md §1; the bunny is consistently oriented, so normals point outwards.
  CHECK(s.diagonal() == Approx(std::sqrt(0.155699 * 0.155699 + 0.154334 * 0.154334 + 0.120674 * 0.120674)).epsilon(1e-3));
  double c[3] = {0, 0, 0};
  size_t n = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v)
    if (s.referenced[v]) {
      for (int k = 0; k < 3; ++k) c[k] += s.positions[3 * v + k];
      ++n;
    }
  size_t outward = 0;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    if (!s.referenced[v]) continue;
    double d = 0;
    for (int k = 0; k < 3; ++k) d += s.normals[3 * v + k] * (s.positions[3 * v + k] - c[k] / double(n));
    outward += d > 0;
  }
  CHECK(double(outward) / double(n) > 0.8);
}

TEST_CASE("the OBJ bunny has the PLY bunny's topology and order", "[scene][data]") {
  pprt::SceneData ply = pprt::loadScene(pprt_test::dataFile("meshes/bun_zipper.ply"));
  pprt::SceneData obj = pprt::loadScene(pprt_test::dataFile("meshes/stanford-bunny.obj"));
  REQUIRE(obj.vertexCount() == ply.vertexCount());
  CHECK(obj.triangles == ply.triangles);
  CHECK(obj.unreferencedVertices == 1113);
  double worst = 0;
  for (size_t i = 0; i < ply.positions.size(); ++i)
    worst = std::max(worst, std::fabs(double(obj.positions[i]) - ply.positions[i]));
  CHECK(worst < 1e-6);  // the OBJ rounds to 6 decimals
}

TEST_CASE("cornell box: negative relative indices, quads, the commented-out wall", "[scene][data]") {
  pprt::SceneData s = pprt::loadScene(pprt_test::dataFile("meshes/cornell_box.obj"));
  CHECK(s.vertexCount() == 76);
  CHECK(s.inputTriangles == 36);
  CHECK(s.triangleCount() == 36);
  CHECK(s.unreferencedVertices == 4);
  CHECK(s.degenerateTriangles == 0);
  checkNormals(s);
  CHECK(s.diagonal() == Approx(std::sqrt(556.0 * 556.0 + 548.8 * 548.8 + 559.2 * 559.2)).epsilon(1e-3));
  CHECK(s.positions[0] == 552.8f);  // first 'v' line
}

TEST_CASE("dragon: file normals are used, normalised, no vertex is duplicated", "[scene][data]") {
  pprt::SceneData s = pprt::loadScene(pprt_test::dataFile("meshes/dragon_vrip_res3.ply"));
  // OpenMesh's read_mesh would add ~9,000 vertices at the complex edges; we must not.
  CHECK(s.vertexCount() == 22998);
  CHECK(s.triangleCount() == 47794);
  CHECK(s.unreferencedVertices == 16);
  CHECK(s.fileNormals);
  checkNormals(s);
  // Vertex 0's file normal is (1.569258, -2.518971, -4.290431).
  double l = std::sqrt(1.569258 * 1.569258 + 2.518971 * 2.518971 + 4.290431 * 4.290431);
  CHECK(s.normals[0] == Approx(1.569258 / l).margin(1e-6));
  CHECK(s.normals[1] == Approx(-2.518971 / l).margin(1e-6));
  CHECK(s.normals[2] == Approx(-4.290431 / l).margin(1e-6));
}

TEST_CASE("the other shared meshes load with the documented counts", "[scene][data]") {
  struct Case {
    const char* file;
    size_t v, t;
    int64_t unref;
  } cases[] = {{"meshes/bun_zipper_res2.ply", 8171, 16301, 25}, {"meshes/bun_zipper_res3.ply", 1889, 3851, 2},
               {"meshes/bun_zipper_res4.ply", 453, 948, 0},     {"meshes/sphere_plane.obj", 1643, 3200, 0},
               {"meshes/suzanne.obj", 507, 968, 0},             {"meshes/teapot.obj", 3644, 6320, 0}};
  for (const auto& c : cases) {
    INFO(c.file);
    pprt::SceneData s = pprt::loadScene(pprt_test::dataFile(c.file));
    CHECK(s.vertexCount() == c.v);
    CHECK(s.triangleCount() == c.t);
    CHECK(s.unreferencedVertices == c.unref);
    checkNormals(s);
  }
  CHECK(pprt::loadScene(pprt_test::dataFile("meshes/suzanne.obj")).fileNormals);
}

TEST_CASE("a mesh written by OpenMesh in every format loads with its order, topology and normals", "[scene]") {
  // The bumpy sphere with two unreferenced vertices appended (scans have them: the bunny has 1,113).
  std::string dir = pprt_test::tempDir();
  pprt_test::Mesh m = pprt_test::bumpy(2, false);
  const size_t referenced = m.positions.size() / 3;
  m.positions.insert(m.positions.end(), {5.f, 5.f, 5.f, -5.f, 5.f, 5.f});
  const pprt::SceneData want = pprt_test::toScene(m);
  struct Case {
    const char* name;
    bool binary;
    bool indexed;  // STL stores unindexed triangles: OpenMesh merges equal corners
  } cases[] = {{"m.ply", false, true}, {"mb.ply", true, true}, {"m.obj", false, true},
               {"m.off", false, true}, {"m.stl", false, false}, {"mb.stl", true, false}};
  for (const Case& c : cases) {
    INFO(c.name);
    const std::string path = dir + "/" + c.name;
    pprt_test::writeMesh(m, path, c.binary);
    pprt::SceneData s = pprt::loadScene(path);
    CHECK(s.source == path);
    CHECK(s.triangleCount() == want.triangleCount());
    CHECK(s.degenerateTriangles == 0);
    CHECK_FALSE(s.fileColors);
    checkNormals(s);
    if (!c.indexed) {
      CHECK(s.vertexCount() == referenced);  // merged corners, and no room for unreferenced vertices
      continue;
    }
    REQUIRE(s.vertexCount() == want.vertexCount());
    CHECK(s.unreferencedVertices == 2);
    CHECK(s.triangles == want.triangles);
    double worst = 0;
    for (size_t i = 0; i < want.positions.size(); ++i)
      worst = std::max(worst, std::fabs(double(s.positions[i]) - want.positions[i]));
    CHECK(worst < 1e-5);  // OBJ and OFF are text with ~6 significant digits
    // The normals are the scene's own (area-weighted), the same whichever file carried the mesh.
    double worstNormal = 0;
    for (size_t i = 0; i < want.normals.size(); ++i)
      worstNormal = std::max(worstNormal, std::fabs(double(s.normals[i]) - want.normals[i]));
    CHECK(worstNormal < 1e-4);
  }
}

TEST_CASE("OBJ: negative relative indices, quads, v/vt/vn corners and a commented-out face", "[scene]") {
  // A hand-written fixture in the shape of the Cornell box file: a floor quad by relative indices,
  // a wall by absolute v/vt/vn corners, a face commented out, one vertex used by nothing.
  std::string dir = pprt_test::tempDir();
  writeFile(dir + "/room.obj",
            "# room\nv 552.8 0 0\nv 0 0 0\nv 0 0 559.2\nv 549.6 0 559.2\nf -4 -3 -2 -1\n"
            "v 0 548.8 559.2\nv 0 548.8 0\nvt 0 0\nvn 1 0 0\nf 2/1/1 3/1/1 5/1/1 6/1/1\n"
            "# f 1 2 6\nv 9 9 9\n");
  pprt::SceneData s = pprt::loadScene(dir + "/room.obj");
  CHECK(s.vertexCount() == 7);
  CHECK(s.inputTriangles == 4);
  CHECK(s.triangleCount() == 4);
  CHECK(s.unreferencedVertices == 1);
  CHECK(s.positions[0] == 552.8f);  // the first 'v' line
  checkNormals(s);
  // The floor's vertices face +y (wound -4 -3 -2 -1 counter-clockwise from above).
  CHECK(std::fabs(s.normals[3 * 0 + 1]) == Approx(1.0).margin(1e-6));
}

TEST_CASE("PLY normals from the file are used, normalised, and no vertex is duplicated", "[scene]") {
  // OpenMesh's own read_mesh would split vertices at complex edges (it adds ~9,000 to the dragon);
  // the loader must keep the file's vertices one for one and take its normals.
  std::string dir = pprt_test::tempDir();
  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty float ny\nproperty float nz\nelement face 4\n"
      "property list uchar int vertex_indices\nend_header\n"
      "0 0 0 1.569258 -2.518971 -4.290431\n1 0 0 0 0 2\n0 1 0 0 0 3\n0 -1 0 0 0 1\n0 0 1 1 0 0\n"
      "3 0 1 2\n3 1 0 3\n3 0 1 4\n3 0 2 1\n";  // non-manifold edge 0-1 and a back-to-back twin
  writeFile(dir + "/n.ply", ply);
  pprt::SceneData s = pprt::loadScene(dir + "/n.ply");
  CHECK(s.vertexCount() == 5);
  CHECK(s.triangleCount() == 4);
  CHECK(s.fileNormals);
  checkNormals(s);
  double l = std::sqrt(1.569258 * 1.569258 + 2.518971 * 2.518971 + 4.290431 * 4.290431);
  CHECK(s.normals[0] == Approx(1.569258 / l).margin(1e-6));
  CHECK(s.normals[1] == Approx(-2.518971 / l).margin(1e-6));
  CHECK(s.normals[2] == Approx(-4.290431 / l).margin(1e-6));
  CHECK(s.normals[3 * 1 + 2] == Approx(1.0).margin(1e-6));
}

TEST_CASE("OFF, STL and binary PLY written here load", "[scene]") {
  std::string dir = pprt_test::tempDir();
  pprt_test::Mesh box = pprt_test::box(2.0, 1, false);  // 24 vertices, 12 triangles

  SECTION("OFF with quads") {
    // A cube: 8 corners, 6 quads (fan-triangulated into 12 triangles).
    std::string off = "OFF\n8 6 12\n";
    for (int i = 0; i < 8; ++i) off += std::to_string(i & 1) + " " + std::to_string((i >> 1) & 1) + " " + std::to_string(i >> 2) + "\n";
    off += "4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n# a cube\n";
    writeFile(dir + "/cube.off", off);
    pprt::SceneData s = pprt::loadScene(dir + "/cube.off");
    CHECK(s.vertexCount() == 8);
    CHECK(s.triangleCount() == 12);
    CHECK(s.unreferencedVertices == 0);
    for (int i = 0; i < 8; ++i) CHECK(s.positions[3 * i] == float(i & 1));
    checkNormals(s);
    // A cube corner's area-weighted normal points along the diagonal away from the centre.
    for (int k = 0; k < 3; ++k) CHECK(s.normals[k] == Approx(-1 / std::sqrt(3.0)).margin(1e-6));
  }

  SECTION("binary and ASCII STL (unindexed triangles, merged by OpenMesh)") {
    std::string bin(80, ' ');
    put(bin, uint32_t(box.triangles.size() / 3));
    std::string ascii = "solid box\n";
    for (size_t t = 0; t < box.triangles.size() / 3; ++t) {
      for (int k = 0; k < 3; ++k) put(bin, 0.0f);  // normal: ignored
      ascii += "facet normal 0 0 0\nouter loop\n";
      for (int c = 0; c < 3; ++c) {
        const float* p = &box.positions[3 * box.triangles[3 * t + c]];
        for (int k = 0; k < 3; ++k) put(bin, p[k]);
        ascii += "vertex " + std::to_string(p[0]) + " " + std::to_string(p[1]) + " " + std::to_string(p[2]) + "\n";
      }
      put(bin, uint16_t(0));
      ascii += "endloop\nendfacet\n";
    }
    ascii += "endsolid box\n";
    writeFile(dir + "/box.stl", bin);
    writeFile(dir + "/box_ascii.stl", ascii);
    for (const char* f : {"/box.stl", "/box_ascii.stl"}) {
      INFO(f);
      pprt::SceneData s = pprt::loadScene(dir + f);
      CHECK(s.triangleCount() == 12);
      CHECK(s.vertexCount() >= 8);
      CHECK(s.vertexCount() <= 36);
      checkNormals(s);
    }
  }

  SECTION("binary PLY, both byte orders, with colours") {
    for (bool be : {false, true}) {
      INFO("big endian " << be);
      std::string path = dir + (be ? "/be.ply" : "/le.ply");
      writeFile(path, binaryPly(be, true));
      pprt::SceneData s = pprt::loadScene(path);
      CHECK(s.vertexCount() == 4);
      CHECK(s.triangleCount() == 4);
      CHECK(s.positions[3] == 1.0f);
      CHECK(s.positions[11] == 1.0f);
      CHECK(s.triangles[1] == 2);
      CHECK(s.fileColors);
      CHECK_FALSE(s.greyAlbedo());
      CHECK(s.albedo[3 * 1 + 0] == Approx(60 / 255.0f));
      CHECK(s.albedo[3 * 3 + 2] == Approx(200 / 255.0f));
      checkNormals(s);
    }
  }

  SECTION("non-manifold faces and back-to-back twins keep every vertex and face") {
    // Three triangles on one edge (0-1) and a twin of the first with opposite winding: OpenMesh's
    // mesh would refuse or re-vertex these.
    std::string body = "0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n3 0 1 2\n3 1 0 3\n3 0 1 4\n3 0 2 1\n";
    writeFile(dir + "/nm.ply", asciiPly(5, 4, body));
    pprt::SceneData s = pprt::loadScene(dir + "/nm.ply");
    CHECK(s.vertexCount() == 5);
    CHECK(s.triangleCount() == 4);
    checkNormals(s);
    // Vertex 2 touches only the twins, whose normals cancel: it falls back to the largest face.
    CHECK(std::fabs(s.normals[3 * 2 + 2]) == Approx(1.0f));
  }
}

TEST_CASE("bad files throw pprt::Error naming the file and the problem", "[scene]") {
  std::string dir = pprt_test::tempDir();
  auto file = [&](const std::string& name, const std::string& bytes) {
    writeFile(dir + "/" + name, bytes);
    return dir + "/" + name;
  };
  const std::string tetra = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n";

  CHECK_THAT(loadError(dir + "/missing.ply"), Contains("No such file"));
  CHECK_THAT(loadError(file("mesh.xyz", "x")), Contains("unknown extension"));
  CHECK_THAT(loadError(file("empty.ply", "")), Contains("empty"));
  std::string junk = "\x7f" "ELF\x01\x02 this is not a mesh \xff\xfe\x00 at all\n";
  CHECK_THAT(loadError(file("junk.ply", junk)), Contains("not a PLY file"));
  CHECK_THAT(loadError(file("junk.obj", junk)), Contains("no faces"));
  CHECK_THAT(loadError(file("junk.off", junk)), Contains("not an OFF file"));
  CHECK_THAT(loadError(file("junk.stl", junk)), Contains("no faces"));

  SECTION("non-finite coordinates") {
    CHECK_THAT(loadError(file("nan.ply", asciiPly(4, 2, "0 0 0\n1 0 0\nnan 1 0\n0 0 1\n3 0 1 2\n3 0 2 3\n"))),
               Contains("vertex 2 has a non-finite coordinate"));
    CHECK_THAT(loadError(file("inf.ply", asciiPly(4, 2, "0 0 0\n1 0 0\n0 1 0\n0 0 -inf\n3 0 1 2\n3 0 2 3\n"))),
               Contains("vertex 3 has a non-finite coordinate"));
    std::string bin = binaryPly(false, false);
    float nan = std::nanf("");
    size_t body = bin.find("end_header\n") + 11;
    std::memcpy(&bin[body + 12 + 4], &nan, 4);  // vertex 1, y
    CHECK_THAT(loadError(file("nan_bin.ply", bin)), Contains("vertex 1 has a non-finite coordinate"));
    CHECK_THAT(loadError(file("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")),
               Contains("vertex 2 (line 3) has a non-finite coordinate"));
    CHECK_THAT(loadError(file("nan.off", "OFF\n3 1 0\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n")),
               Contains("vertex 1 has a non-finite coordinate"));
    std::string stl(80, ' ');
    put(stl, uint32_t(1));
    for (float v : {0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, nan, 0.f}) put(stl, v);
    put(stl, uint16_t(0));
    CHECK_THAT(loadError(file("nan.stl", stl)), Contains("triangle 0 has a non-finite coordinate"));
  }

  SECTION("indices out of range") {
    CHECK_THAT(loadError(file("oor.ply", asciiPly(4, 2, tetra + "3 0 1 2\n3 0 2 9\n"))),
               Contains("face 1 references vertex 9, out of range"));
    CHECK_THAT(loadError(file("neg.ply", asciiPly(4, 2, tetra + "3 0 1 2\n3 0 2 -1\n"))),
               Contains("face 1 references vertex -1, out of range"));
    std::string bin = binaryPly(false, false);
    int32_t big = 4;
    std::memcpy(&bin[bin.size() - 4], &big, 4);  // last index of the last face
    CHECK_THAT(loadError(file("oor_bin.ply", bin)), Contains("face 3 references vertex 4, out of range"));
    CHECK_THAT(loadError(file("oor.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")), Contains("out of range"));
    CHECK_THAT(loadError(file("oorneg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -9\n")), Contains("out of range"));
    CHECK_THAT(loadError(file("oor.off", "OFF\n4 2 0\n" + tetra + "3 0 1 2\n3 0 2 7\n")),
               Contains("face 1 references vertex 7, out of range"));
  }

  SECTION("no faces") {
    CHECK_THAT(loadError(file("nofaces.ply", asciiPly(4, 0, tetra))), Contains("no faces"));
    CHECK_THAT(loadError(file("noface_element.ply",
                              "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                              "property float z\nend_header\n0 0 0\n")),
               Contains("no faces"));
    CHECK_THAT(loadError(file("nofaces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")), Contains("no faces"));
    CHECK_THAT(loadError(file("nofaces.off", "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n")), Contains("no faces"));
    // Faces that are all degenerate leave nothing to bake.
    CHECK_THAT(loadError(file("alldegen.ply", asciiPly(4, 2, tetra + "3 0 0 1\n3 1 2 2\n"))), Contains("degenerate"));
  }

  SECTION("absurd declared counts are rejected before anything is allocated") {
    std::string h = "ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    CHECK_THAT(loadError(file("huge.ply", h + "0 0 0\n")), Contains("1000000000000"));
    std::string hb = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                     "property float z\nelement face 4000000000\nproperty list uchar int vertex_indices\nend_header\n";
    CHECK_THAT(loadError(file("hugefaces.ply", hb + std::string(36, '\0'))), Contains("4000000000"));
    CHECK_THAT(loadError(file("huge.off", "OFF\n1000000000000 2 0\n0 0 0\n")), Contains("1000000000000"));
    CHECK_THAT(loadError(file("badcount.ply", "ply\nformat ascii 1.0\nelement vertex -5\nend_header\n")),
               Contains("bad element count"));
  }

  SECTION("truncated files") {
    CHECK_THAT(loadError(file("trunc_face.ply", asciiPly(4, 2, tetra + "3 0 1 2\n"))), Contains("truncated"));
    CHECK_THAT(loadError(file("trunc_vert.ply", asciiPly(4, 2, "0 0 0\n1 0 0\n0 1"))), Contains("truncated"));
    CHECK_THAT(loadError(file("trunc_header.ply", "ply\nformat ascii 1.0\nelement vertex 4\n")), Contains("end_header"));
    std::string bin = binaryPly(false, false);
    for (size_t cut : {bin.size() - 1, bin.size() - 13, bin.find("end_header\n") + 11 + 20}) {
      INFO("cut at " << cut);
      CHECK_THAT(loadError(file("trunc_bin.ply", bin.substr(0, cut))), Contains("truncated"));
    }
    CHECK_THAT(loadError(file("trunc.off", "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n")), Contains("truncated"));
    CHECK_THAT(loadError(file("trunc2.off", "OFF\n4 2 0\n" + tetra + "3 0 1 2\n")), Contains("truncated"));
    CHECK_THAT(loadError(file("short_face.off", "OFF\n4 2 0\n" + tetra + "3 0 1 2\n3 0 1\n")),
               Contains("fewer indices"));
  }

  SECTION("parse failures") {
    CHECK_THAT(loadError(file("word.ply", asciiPly(4, 2, "0 0 0\n1 zero 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 2 3\n"))),
               Contains("vertex 1: cannot parse 'y' 'zero'"));
    CHECK_THAT(loadError(file("float_index.ply", asciiPly(4, 2, tetra + "3 0 1 2\n3 0 2.5 3\n"))),
               Contains("as an integer"));
    // OpenMesh's OBJ reader assert()s (aborting the process) on a corner without a vertex index.
    CHECK_THAT(loadError(file("slash.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf /1 2 3\n")), Contains("without a vertex index"));
    CHECK_THAT(loadError(file("slash2.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//1 //1 3//1\n")), Contains("without a vertex index"));
    CHECK_THAT(loadError(file("junkidx.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n")), Contains("bad vertex reference 'x'"));
    CHECK_THAT(loadError(file("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n")), Contains("vertex index 0"));
    CHECK_THAT(loadError(file("short.obj", "v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")), Contains("needs three numbers"));
    // OpenMesh's OFF reader returns garbage with success for these, so they are refused up front.
    CHECK_THAT(loadError(file("comment.off", "OFF\n# c\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")), Contains("comments"));
    CHECK_THAT(loadError(file("comment2.off", "OFF\n3 1 0\n# c\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")), Contains("comments"));
    CHECK_THAT(loadError(file("sameline.off", "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")), Contains("counts on the 'OFF' line"));
    CHECK_THAT(loadError(file("badformat.ply", "ply\nformat ebcdic 1.0\nend_header\n")), Contains("unknown format"));
  }
}

TEST_CASE("degenerate triangles are dropped and counted, never NaN normals", "[scene]") {
  // 0..3 a unit quad, 4 only in degenerate triangles (repeated index, zero area), 5 collinear.
  std::vector<float> p = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 5, 5, 5, 2, 0, 0};
  std::vector<uint32_t> t = {0, 1, 2, 0, 2, 3, 4, 4, 1, 0, 1, 5, 4, 0, 4};
  pprt::SceneData s = pprt::sceneFromArrays(p.data(), 6, t.data(), 5, nullptr);
  CHECK(s.inputTriangles == 5);
  CHECK(s.degenerateTriangles == 3);
  CHECK(s.triangleCount() == 2);
  CHECK(s.unreferencedVertices == 2);
  CHECK(s.referenced[4] == 0);
  CHECK(s.referenced[5] == 0);
  CHECK(s.source == "<arrays>");
  checkNormals(s);
  for (int v = 0; v < 4; ++v) CHECK(s.normals[3 * v + 2] == Approx(1.0f));
  for (float n : s.normals) CHECK(std::isfinite(n));

  // OBJ: OpenMesh removes repeated corners and skips faces left with fewer than 3; both are counted.
  std::string dir0 = pprt_test::tempDir();
  writeFile(dir0 + "/degen.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 # a comment\nf 1 1 2\nf 2 4 2 3\n");
  pprt::SceneData o = pprt::loadScene(dir0 + "/degen.obj");
  CHECK(o.triangleCount() == 2);
  CHECK(o.inputTriangles == 4);
  CHECK(o.degenerateTriangles == 2);
  checkNormals(o);
  writeFile(dir0 + "/alldegen.obj", "v 0 0 0\nv 1 0 0\nf 1 1 2\n");
  CHECK_THAT(loadError(dir0 + "/alldegen.obj"), Contains("degenerate"));

  // Degenerate faces in a file, including a polygon with two corners.
  std::string dir = pprt_test::tempDir();
  writeFile(dir + "/degen.ply", asciiPly(4, 4, "0 0 0\n1 0 0\n0 1 0\n2 0 0\n3 0 1 2\n3 0 1 3\n3 2 2 1\n2 0 1\n"));
  pprt::SceneData f = pprt::loadScene(dir + "/degen.ply");
  CHECK(f.triangleCount() == 1);
  CHECK(f.degenerateTriangles == 3);
  CHECK(f.inputTriangles == 4);
  CHECK(f.unreferencedVertices == 1);
  checkNormals(f);
}

TEST_CASE("sceneFromArrays validates and normalises", "[scene]") {
  pprt_test::Mesh m = pprt_test::icosphere(1);
  const size_t nv = m.positions.size() / 3, nt = m.triangles.size() / 3;

  SECTION("computed normals of a sphere point outwards") {
    pprt::SceneData s = pprt::sceneFromArrays(m.positions.data(), nv, m.triangles.data(), nt, nullptr);
    CHECK_FALSE(s.fileNormals);
    CHECK(s.unreferencedVertices == 0);
    checkNormals(s);
    for (size_t v = 0; v < nv; ++v) {
      double d = 0;
      for (int k = 0; k < 3; ++k) d += s.normals[3 * v + k] * s.positions[3 * v + k];
      CHECK(d > 0.98);
    }
    CHECK(s.diagonal() == Approx(2 * std::sqrt(3.0)).epsilon(0.1));
    CHECK(s.greyAlbedo());
    s.albedo[4] = 0.5f;
    CHECK_FALSE(s.greyAlbedo());
  }

  SECTION("given normals are normalised; zero ones recomputed") {
    std::vector<float> n(3 * nv);
    for (size_t i = 0; i < n.size(); ++i) n[i] = 3.0f * m.positions[i];
    n[0] = n[1] = n[2] = 0;
    pprt::SceneData s = pprt::sceneFromArrays(m.positions.data(), nv, m.triangles.data(), nt, n.data());
    CHECK(s.fileNormals);
    checkNormals(s);
    CHECK(s.normals[3] == Approx(m.positions[3]).margin(1e-6));
    double d = s.normals[0] * m.positions[0] + s.normals[1] * m.positions[1] + s.normals[2] * m.positions[2];
    CHECK(d > 0.98);
  }

  SECTION("errors") {
    std::vector<float> p = m.positions;
    p[3 * 17 + 1] = std::numeric_limits<float>::infinity();
    CHECK_THAT(arraysError(p, m.triangles), Contains("<arrays>: vertex 17 has a non-finite coordinate"));
    std::vector<uint32_t> t = m.triangles;
    t[3 * 5 + 2] = uint32_t(nv);
    CHECK_THAT(arraysError(m.positions, t), Contains("triangle 5 references vertex " + std::to_string(nv)));
    CHECK_THAT(arraysError(m.positions, {}), Contains("no triangles"));
    CHECK_THAT(arraysError({}, {0, 1, 2}), Contains("no vertices"));
    CHECK_THAT(arraysError({0, 0, 0, 1, 0, 0, 2, 0, 0}, {0, 1, 2}), Contains("degenerate"));
    CHECK_THROWS_AS(pprt::sceneFromArrays(nullptr, 3, m.triangles.data(), 1, nullptr), pprt::Error);
  }
}

TEST_CASE("loading is safe from several threads", "[scene]") {
  // Four formats at once (each loader's state is its own), each read by two threads.
  std::string dir = pprt_test::tempDir();
  const pprt_test::Mesh m = pprt_test::bumpy(3, true);
  const size_t want = m.triangles.size() / 3;
  std::vector<std::string> paths = {dir + "/a.ply", dir + "/b.obj", dir + "/c.off", dir + "/d.ply"};
  for (size_t i = 0; i < paths.size(); ++i) pprt_test::writeMesh(m, paths[i], i == 3);
  std::vector<size_t> counts(8, 0);
  std::vector<std::thread> threads;
  for (int i = 0; i < 8; ++i)
    threads.emplace_back([&, i] { counts[i] = pprt::loadScene(paths[i % 4]).triangleCount(); });
  for (auto& th : threads) th.join();
  for (size_t c : counts) CHECK(c == want);
}
