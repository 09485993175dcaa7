// Procedural meshes for the tests, and a writer that stores them through OpenMesh, so the core suite
// makes every mesh it reads. No Catch2 here: tests/make_mesh.cpp (pprt-test-mesh) uses it too.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "scene/scene.h"

namespace pprt_test {

struct Mesh {
  std::vector<float> positions;
  std::vector<uint32_t> triangles;
};
Mesh icosphere(int subdivisions, double radius = 1.0);
// Axis-aligned box with outward faces (or inward when inward = true), split into n x n quads a side.
Mesh box(double size, int n, bool inward);
// A plane (y = 0, normal +Y) of half-size s with n x n quads.
Mesh plane(double halfSize, int n);
// A torus about the y axis (major radius R, minor r), nu x nv quads, outward, closed and consistently
// wound: concave and of genus 1. jitter > 0 moves each grid point's angles by up to that fraction
// of a grid step (seeded, deterministic); on the regular grid every 1-ring is point-symmetric.
Mesh torus(double R, double r, int nu, int nv, double jitter = 0);
// An open box: box(size, n, inward) without the triangles of its top (+Y) face whose centres lie
// within |x|, |z| < hole of the middle (hole >= size / 2 removes the whole top).
Mesh openBox(double size, int n, double hole, bool inward);
// A bunny-sized stand-in where size matters: an icosphere of radius ~1 displaced radially by a few
// smooth bumps (concave folds, self-shadowing), 10 * 4^s + 2 vertices (s = 6: 40,962, the bunny has
// 35,947; s = 5: 10,242; s = 3: 642), optionally resting on a ground plane.
Mesh bumpy(int subdivisions, bool ground);
Mesh merge(const Mesh& a, const Mesh& b);
Mesh translate(Mesh m, double dx, double dy, double dz);
Mesh scale(Mesh m, double s);
pprt::SceneData toScene(const Mesh& m, float albedo = 0.8f);
// Writes m through OpenMesh's writer, the format from path's extension (.ply, .obj, .off, .stl);
// binary where the format has it and binary is set. Throws std::runtime_error on failure.
void writeMesh(const Mesh& m, const std::string& path, bool binary = false);

}  // namespace pprt_test
