// loadScene (scene.h), mesh loading (docs/design.md, "Meshes"). OpenMesh parses the files, but into
// our own BaseImporter that records the raw polygon soup: read_mesh into a TriMesh/PolyMesh silently
// duplicates vertices at complex edges (the dragon _res3 grows from 22,998 to 32,238 vertices),
// which would break "output vertex i = input vertex i" and lose the back-to-back twin faces. Before
// OpenMesh sees a file we scan it ourselves (cheaply, mmapped; detail/scan.h), and compare the
// scan's counts with what OpenMesh delivered so nothing is dropped without an error.
#include "scene/scene.h"

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <mutex>

#include "scene/detail/build.h"
#include "scene/detail/mapped_file.h"
#include "scene/detail/scan.h"

namespace pprt {

using namespace detail;

namespace {

// OpenMesh's readers are singletons with mutable per-read state, so reads are serialised.
std::mutex gOpenMeshMutex;

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Records vertices and polygons exactly as the reader delivers them: no topology, so no face is
// refused and no vertex duplicated. Problems are recorded, not thrown, so no exception unwinds
// through OpenMesh's reader (whose singletons hold per-read state).
class SoupImporter : public OpenMesh::IO::BaseImporter {
public:
  std::vector<float> positions, normals, colors;
  std::vector<uint8_t> hasNormal, hasColor;
  std::vector<size_t> faceStart{0};
  std::vector<int32_t> corners;
  int64_t badFace = -1, badIndex = 0, badVertex = -1, badColor = -1;
  bool anyNormal = false, anyColor = false;

  OpenMesh::VertexHandle add_vertex(const OpenMesh::Vec3f& p) override {
    size_t i = n_vertices();
    for (int k = 0; k < 3; ++k) positions.push_back(p[k]);
    if (badVertex < 0 && !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) badVertex = int64_t(i);
    return OpenMesh::VertexHandle(int(i));
  }
  OpenMesh::VertexHandle add_vertex(const OpenMesh::Vec3d& p) override {
    return add_vertex(OpenMesh::Vec3f(float(p[0]), float(p[1]), float(p[2])));
  }
  OpenMesh::VertexHandle add_vertex() override { return add_vertex(OpenMesh::Vec3f(0, 0, 0)); }
  OpenMesh::HalfedgeHandle add_edge(OpenMesh::VertexHandle, OpenMesh::VertexHandle) override {
    return OpenMesh::HalfedgeHandle();
  }
  OpenMesh::FaceHandle add_face(const VHandles& vs) override {
    size_t f = n_faces();
    for (const auto& v : vs) {
      if (badFace < 0 && (v.idx() < 0 || size_t(v.idx()) >= n_vertices())) {
        badFace = int64_t(f);
        badIndex = v.idx();
      }
      corners.push_back(v.idx());
    }
    faceStart.push_back(corners.size());
    return OpenMesh::FaceHandle(int(f));
  }
  OpenMesh::FaceHandle add_face(OpenMesh::HalfedgeHandle) override { return OpenMesh::FaceHandle(); }
  void set_point(OpenMesh::VertexHandle v, const OpenMesh::Vec3f& p) override {
    if (!valid(v)) return;
    for (int k = 0; k < 3; ++k) positions[3 * size_t(v.idx()) + k] = p[k];
    if (badVertex < 0 && !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) badVertex = v.idx();
  }
  void set_normal(OpenMesh::VertexHandle v, const OpenMesh::Vec3f& n) override {
    if (!valid(v)) return;
    grow(normals, hasNormal);
    for (int k = 0; k < 3; ++k) normals[3 * size_t(v.idx()) + k] = n[k];
    hasNormal[size_t(v.idx())] = 1;
    anyNormal = true;
  }
  void set_normal(OpenMesh::VertexHandle v, const OpenMesh::Vec3d& n) override {
    set_normal(v, OpenMesh::Vec3f(float(n[0]), float(n[1]), float(n[2])));
  }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec3uc& c) override {
    setColor(v, c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f);
  }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec4uc& c) override {
    setColor(v, c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f);
  }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec3f& c) override { setColor(v, c[0], c[1], c[2]); }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec4f& c) override { setColor(v, c[0], c[1], c[2]); }

  // Everything else (texture coordinates, face attributes, status, edges) is not used by the bake.
  void add_face_texcoords(OpenMesh::FaceHandle, OpenMesh::VertexHandle, const std::vector<OpenMesh::Vec2f>&) override {}
  void add_face_texcoords(OpenMesh::FaceHandle, OpenMesh::VertexHandle, const std::vector<OpenMesh::Vec3f>&) override {}
  void set_face_texindex(OpenMesh::FaceHandle, int) override {}
  void set_halfedge(OpenMesh::VertexHandle, OpenMesh::HalfedgeHandle) override {}
  void set_texcoord(OpenMesh::VertexHandle, const OpenMesh::Vec2f&) override {}
  void set_status(OpenMesh::VertexHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_next(OpenMesh::HalfedgeHandle, OpenMesh::HalfedgeHandle) override {}
  void set_face(OpenMesh::HalfedgeHandle, OpenMesh::FaceHandle) override {}
  void request_face_texcoords2D() override {}
  void set_texcoord(OpenMesh::HalfedgeHandle, const OpenMesh::Vec2f&) override {}
  void set_texcoord(OpenMesh::VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_texcoord(OpenMesh::HalfedgeHandle, const OpenMesh::Vec3f&) override {}
  void set_status(OpenMesh::HalfedgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec3f&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec4f&) override {}
  void set_status(OpenMesh::EdgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_normal(OpenMesh::FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_normal(OpenMesh::FaceHandle, const OpenMesh::Vec3d&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec4f&) override {}
  void set_status(OpenMesh::FaceHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void add_texture_information(int, std::string) override {}

  size_t n_vertices() const override { return positions.size() / 3; }
  size_t n_faces() const override { return faceStart.size() - 1; }
  size_t n_edges() const override { return 0; }

private:
  bool valid(OpenMesh::VertexHandle v) const { return v.idx() >= 0 && size_t(v.idx()) < n_vertices(); }
  void grow(std::vector<float>& values, std::vector<uint8_t>& has) const {
    if (has.size() < n_vertices()) {
      values.resize(3 * n_vertices(), 0.0f);
      has.resize(n_vertices(), 0);
    }
  }
  void setColor(OpenMesh::VertexHandle v, float r, float g, float b) {
    if (!valid(v)) return;
    grow(colors, hasColor);
    if (badColor < 0 && !(std::isfinite(r) && std::isfinite(g) && std::isfinite(b))) badColor = v.idx();
    float c[3] = {r, g, b};
    for (int k = 0; k < 3; ++k) colors[3 * size_t(v.idx()) + k] = std::min(1.0f, std::max(0.0f, c[k]));
    hasColor[size_t(v.idx())] = 1;
    anyColor = true;
  }
};

}  // namespace

SceneData loadScene(const std::string& path) {
  std::string ext;
  size_t dot = path.find_last_of('.');
  size_t slash = path.find_last_of('/');
  if (dot != std::string::npos && (slash == std::string::npos || dot > slash)) ext = lower(path.substr(dot + 1));
  if (ext != "ply" && ext != "obj" && ext != "off" && ext != "stl")
    ioFail(path, ext.empty() ? "no file extension (expected .ply, .obj, .off or .stl)"
                             : "unknown extension '." + ext + "' (expected .ply, .obj, .off or .stl)");

  Expected ex;
  {
    MappedFile file(path);  // also the missing / unreadable / empty checks
    if (ext == "ply") ex = scanPly(path, file.data(), file.size());
    else if (ext == "obj") ex = scanObj(path, file.data(), file.size());
    else if (ext == "off") ex = scanOff(path, file.data(), file.size());
    else ex = scanStl(path, file.data(), file.size());
  }

  SoupImporter im;
  bool ok;
  {
    std::lock_guard<std::mutex> lock(gOpenMeshMutex);
    OpenMesh::IO::Options opt;
    opt += OpenMesh::IO::Options::VertexNormal;
    opt += OpenMesh::IO::Options::VertexColor;
    try {
      ok = OpenMesh::IO::IOManager().read(path, im, opt);
    } catch (const std::exception& e) {
      ioFail(path, std::string("OpenMesh failed: ") + e.what());
    }
  }
  if (!ok) ioFail(path, "parse failure (OpenMesh could not read the file)");

  // What OpenMesh delivered must be what the file holds.
  const int64_t nv = int64_t(im.n_vertices()), nf = int64_t(im.n_faces());
  if (ext == "stl" && ex.faces >= 0 && nf < ex.faces) {
    // OpenMesh's STL reader merges equal corners and drops the triangles left with a repeated
    // vertex (the scan has checked the file is complete): those are degenerate, not lost.
    ex.skippedFaces += ex.faces - nf;
    ex.extraDegenerate += ex.faces - nf;
    ex.faces = nf;
  }
  if (ex.vertices >= 0 && nv != ex.vertices)
    ioFail(path, "OpenMesh read " + std::to_string(nv) + " vertices but the file has " + std::to_string(ex.vertices));
  if (ex.faces >= 0 && nf != ex.faces)
    ioFail(path, "OpenMesh read " + std::to_string(nf) + " faces but the file has " + std::to_string(ex.faces));
  for (size_t i = 0; i < ex.xyz.size(); ++i) {
    float a = ex.xyz[i], b = im.positions[i];
    if (a != b && std::fabs(a - b) > 1e-6f * std::max(std::fabs(a), std::fabs(b)))
      ioFail(path, "OpenMesh changed vertex " + std::to_string(i / 3) + " (order or value differs from the file)");
  }
  if (nv == 0) ioFail(path, "no vertices");
  if (nf == 0)
    ioFail(path, ex.skippedFaces ? "all " + std::to_string(ex.skippedFaces) + " faces are degenerate (no usable faces)"
                                 : std::string("no faces"));
  if (nv > int64_t(kMaxVertices)) ioFail(path, "too many vertices (" + std::to_string(nv) + ")");
  if (im.badVertex >= 0) ioFail(path, "vertex " + std::to_string(im.badVertex) + " has a non-finite coordinate");
  if (im.badFace >= 0)
    ioFail(path, "face " + std::to_string(im.badFace) + " references vertex " + std::to_string(im.badIndex) +
                     ", out of range (the file has " + std::to_string(nv) + " vertices)");
  if (im.badColor >= 0) ioFail(path, "vertex " + std::to_string(im.badColor) + " has a non-finite colour");

  SceneData s;
  s.source = path;
  s.positions = std::move(im.positions);
  s.triangles.reserve(3 * size_t(nf));
  for (int64_t f = 0; f < nf; ++f)
    addPolygon(s, im.corners.data() + im.faceStart[size_t(f)], im.faceStart[size_t(f) + 1] - im.faceStart[size_t(f)]);
  s.inputTriangles += ex.extraDegenerate;
  s.degenerateTriangles += ex.extraDegenerate;
  requireTriangles(s, PPRT_ERROR_IO);
  im.hasNormal.resize(size_t(nv), 0);
  im.normals.resize(3 * size_t(nv), 0.0f);
  finishNormals(s, im.anyNormal ? im.normals.data() : nullptr, im.hasNormal.data());
  s.albedo.assign(3 * size_t(nv), 0.8f);
  if (im.anyColor) {
    im.hasColor.resize(size_t(nv), 0);
    for (size_t v = 0; v < size_t(nv); ++v)
      if (im.hasColor[v])
        for (int k = 0; k < 3; ++k) s.albedo[3 * v + k] = im.colors[3 * v + k];
    s.fileColors = true;
  }
  return s;
}

}  // namespace pprt
