#include "shapes.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <random>
#include <stdexcept>

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

namespace pprt_test {

Mesh icosphere(int subdivisions, double radius) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<std::array<double, 3>> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                          {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                          {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<uint32_t, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                            {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                            {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                            {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  auto norm = [](std::array<double, 3> a) {
    double l = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    return std::array<double, 3>{a[0] / l, a[1] / l, a[2] / l};
  };
  for (auto& p : v) p = norm(p);
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
    auto midpoint = [&](uint32_t a, uint32_t b) {
      auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      std::array<double, 3> m{(v[a][0] + v[b][0]) / 2, (v[a][1] + v[b][1]) / 2, (v[a][2] + v[b][2]) / 2};
      v.push_back(norm(m));
      uint32_t id = uint32_t(v.size() - 1);
      mid[key] = id;
      return id;
    };
    std::vector<std::array<uint32_t, 3>> g;
    for (auto& tri : f) {
      uint32_t a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      g.push_back({tri[0], a, c});
      g.push_back({tri[1], b, a});
      g.push_back({tri[2], c, b});
      g.push_back({a, b, c});
    }
    f = g;
  }
  Mesh m;
  for (auto& p : v)
    for (int k = 0; k < 3; ++k) m.positions.push_back(float(p[k] * radius));
  for (auto& tri : f)
    for (int k = 0; k < 3; ++k) m.triangles.push_back(tri[k]);
  return m;
}

// One face of a box: an n x n grid on the plane axis = sign*h, wound so its normal is +sign*axis.
static void addGrid(Mesh& m, int axis, double sign, double h, int n, bool flip) {
  uint32_t base = uint32_t(m.positions.size() / 3);
  int u = (axis + 1) % 3, w = (axis + 2) % 3;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) {
      double p[3];
      p[axis] = sign * h;
      p[u] = -h + 2 * h * i / n;
      p[w] = -h + 2 * h * j / n;
      for (int k = 0; k < 3; ++k) m.positions.push_back(float(p[k]));
    }
  // (u, w, axis) is right-handed, so (i, j) counter-clockwise has normal +axis.
  bool ccw = (sign > 0) != flip;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      uint32_t a = base + i * (n + 1) + j, b = a + (n + 1), c = b + 1, d = a + 1;
      if (ccw) {
        m.triangles.insert(m.triangles.end(), {a, b, c, a, c, d});
      } else {
        m.triangles.insert(m.triangles.end(), {a, c, b, a, d, c});
      }
    }
}

Mesh box(double size, int n, bool inward) {
  Mesh m;
  for (int axis = 0; axis < 3; ++axis) {
    addGrid(m, axis, +1, size / 2, n, inward);
    addGrid(m, axis, -1, size / 2, n, inward);
  }
  return m;
}

Mesh plane(double halfSize, int n) {
  Mesh m;
  addGrid(m, 1, +1, halfSize, n, false);
  for (size_t i = 1; i < m.positions.size(); i += 3) m.positions[i] = 0.0f;
  return m;
}

Mesh torus(double R, double r, int nu, int nv, double jitter) {
  Mesh m;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * M_PI * (i + jitter * uni(rng)) / nu, v = 2 * M_PI * (j + jitter * uni(rng)) / nv;
      const double w = R + r * std::cos(v);
      m.positions.insert(m.positions.end(), {float(w * std::cos(u)), float(r * std::sin(v)), float(w * std::sin(u))});
    }
  auto id = [&](int i, int j) { return uint32_t((i % nu) * nv + (j % nv)); };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const uint32_t a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      m.triangles.insert(m.triangles.end(), {a, c, b, a, d, c});
    }
  // Outward: the signed volume (the sum of p0 . (p1 x p2) / 6) is positive.
  auto P = [&](uint32_t k) { return std::array<double, 3>{m.positions[3 * k], m.positions[3 * k + 1], m.positions[3 * k + 2]}; };
  double volume = 0;
  for (size_t t = 0; t < m.triangles.size(); t += 3) {
    const auto p0 = P(m.triangles[t]), p1 = P(m.triangles[t + 1]), p2 = P(m.triangles[t + 2]);
    volume += p0[0] * (p1[1] * p2[2] - p1[2] * p2[1]) + p0[1] * (p1[2] * p2[0] - p1[0] * p2[2]) +
              p0[2] * (p1[0] * p2[1] - p1[1] * p2[0]);
  }
  if (volume < 0)
    for (size_t t = 0; t < m.triangles.size(); t += 3) std::swap(m.triangles[t + 1], m.triangles[t + 2]);
  return m;
}

Mesh openBox(double size, int n, double hole, bool inward) {
  Mesh b = box(size, n, inward), out;
  out.positions = b.positions;
  for (size_t t = 0; t < b.triangles.size(); t += 3) {
    double c[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) c[a] += b.positions[3 * b.triangles[t + k] + a] / 3.0;
    const bool top = c[1] > size / 2 - 1e-6;
    if (top && std::fabs(c[0]) < hole && std::fabs(c[2]) < hole) continue;
    out.triangles.insert(out.triangles.end(), {b.triangles[t], b.triangles[t + 1], b.triangles[t + 2]});
  }
  return out;
}

Mesh bumpy(int subdivisions, bool ground) {
  Mesh m = icosphere(subdivisions, 1.0);
  for (size_t i = 0; i < m.positions.size(); i += 3) {
    const double x = m.positions[i], y = m.positions[i + 1], z = m.positions[i + 2];
    const double r = 1 + 0.18 * std::sin(5 * x + 1) * std::sin(4 * y + 2) * std::sin(3 * z + 0.5) +
                     0.08 * std::cos(9 * x - 7 * z) * std::sin(6 * y);
    m.positions[i] = float(x * r), m.positions[i + 1] = float(y * r), m.positions[i + 2] = float(z * r);
  }
  if (!ground) return m;
  float lowest = 0;
  for (size_t i = 1; i < m.positions.size(); i += 3) lowest = std::min(lowest, m.positions[i]);
  return merge(translate(plane(3.0, 24), 0, lowest - 0.01, 0), m);
}

Mesh merge(const Mesh& a, const Mesh& b) {
  Mesh m = a;
  uint32_t base = uint32_t(a.positions.size() / 3);
  m.positions.insert(m.positions.end(), b.positions.begin(), b.positions.end());
  for (uint32_t t : b.triangles) m.triangles.push_back(t + base);
  return m;
}

Mesh translate(Mesh m, double dx, double dy, double dz) {
  for (size_t i = 0; i < m.positions.size(); i += 3) {
    m.positions[i] = float(m.positions[i] + dx);
    m.positions[i + 1] = float(m.positions[i + 1] + dy);
    m.positions[i + 2] = float(m.positions[i + 2] + dz);
  }
  return m;
}

Mesh scale(Mesh m, double s) {
  for (float& p : m.positions) p = float(p * s);
  return m;
}

pprt::SceneData toScene(const Mesh& m, float albedo) {
  pprt::SceneData s = pprt::sceneFromArrays(m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                            m.triangles.size() / 3, nullptr);
  for (float& a : s.albedo) a = albedo;
  return s;
}

void writeMesh(const Mesh& m, const std::string& path, bool binary) {
  using TriMesh = OpenMesh::TriMesh_ArrayKernelT<>;
  TriMesh mesh;
  std::vector<TriMesh::VertexHandle> v;
  v.reserve(m.positions.size() / 3);
  for (size_t i = 0; i < m.positions.size(); i += 3)
    v.push_back(mesh.add_vertex(TriMesh::Point(m.positions[i], m.positions[i + 1], m.positions[i + 2])));
  for (size_t t = 0; t < m.triangles.size(); t += 3) {
    auto f = mesh.add_face(v[m.triangles[t]], v[m.triangles[t + 1]], v[m.triangles[t + 2]]);
    if (!f.is_valid()) throw std::runtime_error("writeMesh: OpenMesh rejected triangle " + std::to_string(t / 3));
  }
  omlog().disable();  // the writers announce every file on the log stream
  OpenMesh::IO::Options o;
  if (binary) o += OpenMesh::IO::Options::Binary;
  if (!OpenMesh::IO::write_mesh(mesh, path, o)) throw std::runtime_error("writeMesh: cannot write " + path);
}

}  // namespace pprt_test
