// Helpers shared by the tests: procedural scenes, data paths, temporary files.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "scene/scene.h"

namespace pprt_test {

// PPRT_DATA_DIR, else the build-time default ../shared/data. Empty if it does not exist.
std::string dataDir();
std::string dataFile(const std::string& relative);  // fails the test (REQUIRE) if missing
// A fresh empty temporary directory for this test process.
std::string tempDir();

struct Mesh {
  std::vector<float> positions;
  std::vector<uint32_t> triangles;
};
Mesh icosphere(int subdivisions, double radius = 1.0);
// Axis-aligned box with outward faces (or inward when inward = true), split into n x n quads a side.
Mesh box(double size, int n, bool inward);
// A plane (y = 0, normal +Y) of half-size s with n x n quads.
Mesh plane(double halfSize, int n);
Mesh merge(const Mesh& a, const Mesh& b);
Mesh translate(Mesh m, double dx, double dy, double dz);
Mesh scale(Mesh m, double s);
pprt::SceneData toScene(const Mesh& m, float albedo = 0.8f);

}  // namespace pprt_test
