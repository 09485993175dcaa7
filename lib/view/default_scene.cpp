// The embedded scene: a red ball, a blue block and a small yellow ball on a light floor before an
// off-white backdrop, under the embedded sky (its sun is 35 degrees up, from +Z and +X, so shadows
// fall toward -Z, onto the floor and the backdrop). Transport is per vertex, so a shadow edge is only
// as sharp as the receiving surface's vertex spacing: the floor and the backdrop are graded grids,
// fine where the shadows and the colour bleeding fall and coarse further out.
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "pprt/pprt_view.h"
#include "view_common.h"

namespace pprt_view {

namespace {

struct Geometry {
  std::vector<float> positions, albedo;
  std::vector<uint32_t> triangles;
  void add(const Geometry& g) {
    const uint32_t base = uint32_t(positions.size() / 3);
    positions.insert(positions.end(), g.positions.begin(), g.positions.end());
    albedo.insert(albedo.end(), g.albedo.begin(), g.albedo.end());
    for (uint32_t t : g.triangles) triangles.push_back(base + t);
  }
  void paint(float r, float g, float b) {
    albedo.clear();
    for (size_t i = 0; i < positions.size() / 3; ++i) albedo.insert(albedo.end(), {r, g, b});
  }
};

// Coordinates from lo to hi: spacing h on [fineLo, fineHi], growing by 1.35x per step outside it
// (the last step outside is 0.5..1.5 of its size, so no sliver rows).
std::vector<float> graded(float lo, float hi, float fineLo, float fineHi, float h) {
  std::vector<float> out;
  if (lo < fineLo) {
    std::vector<float> left{lo};
    float x = fineLo, step = h * 1.35f;
    while (x - step > lo + 0.5f * step) {
      x -= step;
      left.push_back(x);
      step *= 1.35f;
    }
    std::sort(left.begin(), left.end());
    out = left;
  }
  const int n = std::max(1, int(std::lround((fineHi - fineLo) / h)));
  for (int i = 0; i <= n; ++i) out.push_back(fineLo + (fineHi - fineLo) * float(i) / float(n));
  if (hi > fineHi) {
    float x = fineHi, step = h * 1.35f;
    while (x + step < hi - 0.5f * step) {
      x += step;
      out.push_back(x);
      step *= 1.35f;
    }
    out.push_back(hi);
  }
  return out;
}

// A tensor grid over coordinates u x v; point(u, v) gives the position. Wound so that the normal
// (from the winding) is cross(dP/du, dP/dv) (flip = false) or its opposite.
template <typename F>
Geometry grid(const std::vector<float>& us, const std::vector<float>& vs, bool flip, F point) {
  Geometry g;
  for (float v : vs)
    for (float u : us) {
      const auto p = point(u, v);
      g.positions.insert(g.positions.end(), {p[0], p[1], p[2]});
    }
  const uint32_t nu = uint32_t(us.size());
  for (uint32_t j = 0; j + 1 < vs.size(); ++j)
    for (uint32_t i = 0; i + 1 < nu; ++i) {
      const uint32_t a = j * nu + i, b = a + 1, c = a + nu, d = c + 1;
      if (flip) g.triangles.insert(g.triangles.end(), {a, c, b, b, c, d});
      else g.triangles.insert(g.triangles.end(), {a, b, c, b, d, c});
    }
  return g;
}

// Latitude-longitude sphere (outward winding).
Geometry sphere(float cx, float cy, float cz, float r, int rings, int segments) {
  Geometry g;
  for (int i = 0; i <= rings; ++i) {
    const double th = M_PI * i / rings;
    for (int k = 0; k < segments; ++k) {
      const double ph = 2 * M_PI * k / segments;
      g.positions.insert(g.positions.end(), {float(cx + r * std::sin(th) * std::cos(ph)), float(cy + r * std::cos(th)),
                                             float(cz + r * std::sin(th) * std::sin(ph))});
    }
  }
  for (int i = 0; i < rings; ++i)
    for (int k = 0; k < segments; ++k) {
      const uint32_t a = uint32_t(i * segments + k), b = uint32_t(i * segments + (k + 1) % segments);
      const uint32_t c = a + uint32_t(segments), d = b + uint32_t(segments);
      if (i > 0) g.triangles.insert(g.triangles.end(), {a, b, c});
      if (i < rings - 1) g.triangles.insert(g.triangles.end(), {b, d, c});
    }
  return g;
}

// Axis-aligned box resting on the floor, each face an n x n grid with its own vertices (sharp edges).
Geometry box(float cx, float cz, float half, float height, int n) {
  Geometry g;
  auto face = [&](int axis, float sign) {
    const uint32_t base = uint32_t(g.positions.size() / 3);
    const int u = (axis + 1) % 3, w = (axis + 2) % 3;
    const float lo[3] = {cx - half, 0.0f, cz - half}, hi[3] = {cx + half, height, cz + half};
    for (int i = 0; i <= n; ++i)
      for (int k = 0; k <= n; ++k) {
        float p[3];
        p[axis] = sign > 0 ? hi[axis] : lo[axis];
        p[u] = lo[u] + (hi[u] - lo[u]) * float(i) / float(n);
        p[w] = lo[w] + (hi[w] - lo[w]) * float(k) / float(n);
        g.positions.insert(g.positions.end(), {p[0], p[1], p[2]});
      }
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < n; ++k) {
        const uint32_t a = base + uint32_t(i * (n + 1) + k), b = a + uint32_t(n + 1), c = b + 1, d = a + 1;
        if (sign > 0) g.triangles.insert(g.triangles.end(), {a, b, c, a, c, d});
        else g.triangles.insert(g.triangles.end(), {a, c, b, a, d, c});
      }
  };
  for (int axis = 0; axis < 3; ++axis) {
    face(axis, 1.0f);
    if (axis != 1) face(axis, -1.0f);  // no bottom face: it lies on the floor
  }
  return g;
}

}  // namespace

PPRTError newDefaultScene(PPRTDevice device, PPRTScene* out) {
  constexpr float kWallZ = -1.3f, kFine = 0.045f;
  // Floor (normal +Y): fine under the objects and their shadows (toward -X, -Z), coarse in front.
  Geometry scene = grid(graded(-2.4f, 2.4f, -1.8f, 1.1f, kFine), graded(kWallZ, 2.2f, kWallZ, 0.6f, kFine), true,
                        [](float x, float z) { return std::array<float, 3>{x, 0.0f, z}; });
  scene.paint(0.72f, 0.72f, 0.70f);
  // Backdrop (normal +Z), meeting the floor: fine low down where the shadows reach it.
  Geometry wall = grid(graded(-2.4f, 2.4f, -1.8f, 1.1f, kFine), graded(0.0f, 2.0f, 0.0f, 0.9f, kFine), false,
                       [](float x, float y) { return std::array<float, 3>{x, y, kWallZ}; });
  wall.paint(0.80f, 0.79f, 0.75f);
  scene.add(wall);
  Geometry ball = sphere(-0.55f, 0.45f, -0.6f, 0.45f, 30, 60);
  ball.paint(0.85f, 0.18f, 0.12f);
  scene.add(ball);
  Geometry block = box(0.55f, -0.55f, 0.28f, 0.85f, 10);
  block.paint(0.15f, 0.35f, 0.85f);
  scene.add(block);
  Geometry small = sphere(0.3f, 0.2f, 0.35f, 0.2f, 20, 40);
  small.paint(0.95f, 0.8f, 0.15f);
  scene.add(small);

  PPRTScene s = nullptr;
  PPRTError e = pprtNewSceneFromArrays(device, scene.positions.data(), scene.positions.size() / 3,
                                       scene.triangles.data(), scene.triangles.size() / 3, nullptr, &s);
  if (e != PPRT_ERROR_NONE) return failFromDevice(e, device);
  e = pprtSetSceneVertexAlbedo(s, scene.albedo.data());
  if (e != PPRT_ERROR_NONE) {
    failFromDevice(e, device);
    pprtReleaseScene(s);
    return e;
  }
  *out = s;
  return PPRT_ERROR_NONE;
}

}  // namespace pprt_view
