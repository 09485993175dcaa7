#include "tools/render.h"

#include <embree3/rtcore.h>

#include <ImathBox.h>
#include <ImfEnvmap.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#include "api/entry.h"
#include "sphere/cells.h"
#include "tools/image.h"
#include "tools/pprt_tools.h"

namespace pprt {

namespace {

// Bounding box of the vertices the triangles reference (unreferenced ones carry no surface).
void referencedBox(const std::vector<float>& positions, const std::vector<uint32_t>& triangles, Vec3* lo, Vec3* hi) {
  const size_t nv = positions.size() / 3;
  std::vector<char> used(nv, 0);
  for (uint32_t i : triangles)
    if (i < nv) used[i] = 1;
  Vec3 a(1e300, 1e300, 1e300), b(-1e300, -1e300, -1e300);
  for (size_t v = 0; v < nv; ++v) {
    if (!used[v]) continue;
    Vec3 p(positions[3 * v], positions[3 * v + 1], positions[3 * v + 2]);
    a = Vec3(std::min(a.x, p.x), std::min(a.y, p.y), std::min(a.z, p.z));
    b = Vec3(std::max(b.x, p.x), std::max(b.y, p.y), std::max(b.z, p.z));
  }
  if (a.x > b.x) fail(PPRT_ERROR_INVALID_ARGUMENT, "the mesh has no triangles to frame");
  *lo = a;
  *hi = b;
}

struct Basis {
  Vec3 forward, right, up;
};

Basis cameraBasis(const Camera& c) {
  Vec3 f = normalize(c.target - c.position);
  if (length(f) == 0) fail(PPRT_ERROR_INVALID_ARGUMENT, "camera position equals its target");
  Vec3 r = cross(f, c.up);
  if (length(r) < 1e-9 * std::max(1.0, length(c.up))) {
    // Looking along up: any perpendicular will do; pick one deterministically.
    r = cross(f, std::fabs(f.y) < 0.9 ? Vec3(0, 1, 0) : Vec3(0, 0, -1));
  }
  r = normalize(r);
  return {f, r, cross(r, f)};
}

struct EmbreeScene {
  RTCScene scene = nullptr;
  ~EmbreeScene() {
    if (scene) rtcReleaseScene(scene);
  }
};

}  // namespace

Camera defaultCamera(const std::vector<float>& positions, const std::vector<uint32_t>& triangles, double azimuthDeg,
                     double elevationDeg, double distance, double fovDeg, double aspect) {
  if (!(fovDeg > 0 && fovDeg < 180)) fail(PPRT_ERROR_INVALID_ARGUMENT, "field of view must be in (0, 180) degrees");
  if (!(aspect > 0) || !std::isfinite(aspect)) fail(PPRT_ERROR_INVALID_ARGUMENT, "aspect ratio must be > 0");
  if (!std::isfinite(azimuthDeg) || !std::isfinite(elevationDeg) || !std::isfinite(distance))
    fail(PPRT_ERROR_INVALID_ARGUMENT, "camera angles and distance must be finite");
  Vec3 lo, hi;
  referencedBox(positions, triangles, &lo, &hi);
  Camera cam;
  cam.target = (lo + hi) * 0.5;
  cam.fovDegrees = fovDeg;
  const double az = azimuthDeg * kPi / 180, el = elevationDeg * kPi / 180;
  const Vec3 back(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));  // target -> eye
  cam.up = Vec3(0, 1, 0);
  if (distance <= 0) {
    // Smallest distance with every box corner inside the frustum, shrunk by a margin of ~8%.
    const double tanV = std::tan(0.5 * fovDeg * kPi / 180) * 0.92, tanH = tanV * aspect;
    Camera probe = cam;
    probe.position = cam.target + back;
    Basis b = cameraBasis(probe);
    const double radius = 0.5 * length(hi - lo);
    distance = 0;
    for (int k = 0; k < 8; ++k) {
      Vec3 c(k & 1 ? hi.x : lo.x, k & 2 ? hi.y : lo.y, k & 4 ? hi.z : lo.z);
      c = c - cam.target;
      const double cx = dot(c, b.right), cy = dot(c, b.up), cz = -dot(c, b.forward);  // cz: toward the eye
      distance = std::max({distance, cz + std::fabs(cx) / tanH, cz + std::fabs(cy) / tanV});
    }
    distance = std::max(distance, 1e-3 * radius + 1e-30);
  }
  cam.position = cam.target + back * distance;
  return cam;
}

void renderTransport(const Transport& t, const float* vertexRgb, const EnvironmentMap* background, const Camera& cam,
                     int width, int height, int samples, float* rgb, float* coverage) {
  checkImageSize(width, height);
  if (samples < 1 || samples > 8) fail(PPRT_ERROR_INVALID_ARGUMENT, "samples must be in 1..8 (per axis)");
  if (!(cam.fovDegrees > 0 && cam.fovDegrees < 180)) fail(PPRT_ERROR_INVALID_ARGUMENT, "field of view must be in (0, 180) degrees");
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(cam.position[k]) || !std::isfinite(cam.target[k]) || !std::isfinite(cam.up[k]))
      fail(PPRT_ERROR_INVALID_ARGUMENT, "camera vectors must be finite");
  const size_t nv = t.positions.size() / 3, nt = t.triangles.size() / 3;
  if (nv != t.vertices) fail(PPRT_ERROR_INVALID_OPERATION, "the transport holds no geometry to render");
  for (uint32_t i : t.triangles)
    if (i >= nv) fail(PPRT_ERROR_INVALID_ARGUMENT, "triangle index " + std::to_string(i) + " is out of range");
  for (size_t i = 0; i < 3 * nv; ++i)
    if (!std::isfinite(vertexRgb[i]))
      fail(PPRT_ERROR_INVALID_ARGUMENT, "radiance of vertex " + std::to_string(i / 3) + " is not finite");
  const Basis basis = cameraBasis(cam);

  // Centre the geometry on its box in double, as the bake's BVH does, so float keeps its precision.
  Vec3 lo(0, 0, 0), hi(0, 0, 0);
  if (nt) referencedBox(t.positions, t.triangles, &lo, &hi);
  const Vec3 centre = (lo + hi) * 0.5;
  std::vector<float> verts(3 * nv + 1, 0.0f);  // Embree reads 16 bytes at a time: one spare float
  for (size_t v = 0; v < nv; ++v)
    for (int k = 0; k < 3; ++k) verts[3 * v + k] = float(double(t.positions[3 * v + k]) - centre[k]);
  std::vector<uint32_t> tris(t.triangles);
  tris.push_back(0);
  // Face normals oriented to agree with the vertex normals: a hit on the other side is a back face
  // (surfaces are one-sided, docs/design.md, "What is computed") and reflects nothing. The geometric side, not the shading
  // normal's, decides here: at silhouettes shading normals tilt away from the eye on front faces.
  std::vector<float> faceN(3 * nt);
  const bool haveNormals = t.normals.size() == 3 * nv;
  for (size_t f = 0; f < nt; ++f) {
    const uint32_t* tri = &t.triangles[3 * f];
    Vec3 p[3], ns;
    for (int i = 0; i < 3; ++i) {
      p[i] = Vec3(t.positions[3 * tri[i]], t.positions[3 * tri[i] + 1], t.positions[3 * tri[i] + 2]);
      if (haveNormals) ns += Vec3(t.normals[3 * tri[i]], t.normals[3 * tri[i] + 1], t.normals[3 * tri[i] + 2]);
    }
    Vec3 n = cross(p[1] - p[0], p[2] - p[0]);
    if (haveNormals && dot(n, ns) < 0) n = -n;
    for (int k = 0; k < 3; ++k) faceN[3 * f + k] = float(n[k]);
  }

  RTCDevice device = t.device->embree();
  EmbreeScene es;
  if (nt) {
    es.scene = rtcNewScene(device);
    if (!es.scene) fail(PPRT_ERROR_EMBREE, "rtcNewScene failed: " + t.device->takeEmbreeError());
    RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, verts.data(), 0, 3 * sizeof(float), nv);
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, tris.data(), 0, 3 * sizeof(uint32_t), nt);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(es.scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(es.scene);
    std::string err = t.device->takeEmbreeError();
    if (rtcGetDeviceError(device) != RTC_ERROR_NONE || !err.empty())
      fail(PPRT_ERROR_EMBREE, "Embree scene build for rendering failed" + (err.empty() ? std::string() : ": " + err));
  }

  const double tanV = std::tan(0.5 * cam.fovDegrees * kPi / 180), tanH = tanV * double(width) / height;
  const Vec3 org = cam.position - centre;
  const double inv = 1.0 / (double(samples) * samples);
  auto shadeRow = [&](int y) {
    RTCIntersectContext ctx;
    for (int x = 0; x < width; ++x) {
      double sum[3] = {0, 0, 0};
      int hits = 0;
      for (int sy = 0; sy < samples; ++sy)
        for (int sx = 0; sx < samples; ++sx) {
          const double px = x + (sx + 0.5) / samples, py = y + (sy + 0.5) / samples;
          const double a = (2.0 * px / width - 1.0) * tanH, b = (1.0 - 2.0 * py / height) * tanV;
          const Vec3 d = normalize(basis.forward + basis.right * a + basis.up * b);
          bool hit = false;
          if (es.scene) {
            RTCRayHit rh;
            rh.ray.org_x = float(org.x);
            rh.ray.org_y = float(org.y);
            rh.ray.org_z = float(org.z);
            rh.ray.dir_x = float(d.x);
            rh.ray.dir_y = float(d.y);
            rh.ray.dir_z = float(d.z);
            rh.ray.tnear = 0.0f;
            rh.ray.tfar = std::numeric_limits<float>::infinity();
            rh.ray.time = 0.0f;
            rh.ray.mask = 0xFFFFFFFFu;
            rh.ray.id = 0;
            rh.ray.flags = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
            rtcInitIntersectContext(&ctx);
            rtcIntersect1(es.scene, &ctx, &rh);
            if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
              hit = true;
              ++hits;
              const size_t f = rh.hit.primID;
              const double fd = faceN[3 * f] * d.x + faceN[3 * f + 1] * d.y + faceN[3 * f + 2] * d.z;
              if (fd <= 0) {
                // Embree's (u, v) weigh vertices 1 and 2 of the triangle.
                const double w[3] = {1.0 - double(rh.hit.u) - double(rh.hit.v), double(rh.hit.u), double(rh.hit.v)};
                const uint32_t* tri = &t.triangles[3 * f];
                for (int c = 0; c < 3; ++c)
                  sum[c] += w[0] * vertexRgb[3 * tri[0] + c] + w[1] * vertexRgb[3 * tri[1] + c] + w[2] * vertexRgb[3 * tri[2] + c];
              }
            }
          }
          if (!hit && background) {
            const auto L = lookupEnvironment(*background, d);
            for (int c = 0; c < 3; ++c) sum[c] += L[c];
          }
        }
      float* o = &rgb[3 * (size_t(y) * width + x)];
      for (int c = 0; c < 3; ++c) o[c] = float(sum[c] * inv);  // inv = 1 exactly for one sample
      if (coverage) coverage[size_t(y) * width + x] = float(hits * inv);
    }
  };

  // Rows handed out on demand; each pixel depends only on its own rays, so any order gives the same bits.
  const int threads = std::max(1, std::min(t.device->threads(), height));
  std::atomic<int> nextRow{0};
  auto worker = [&] {
    for (int y = nextRow++; y < height; y = nextRow++) shadeRow(y);
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
  std::string err = t.device->takeEmbreeError();
  if (!err.empty()) fail(PPRT_ERROR_EMBREE, "Embree error while rendering: " + err);
}

Vec3 latLongPixelDirection(int width, int height, double x, double y) {
  const Imath::Box2i window(Imath::V2i(0, 0), Imath::V2i(width - 1, height - 1));
  const Imath::V3f d = Imf::LatLongMap::direction(window, Imath::V2f(float(x), float(y)));
  return normalize(Vec3(d.x, d.y, d.z));
}

void renderEnvironmentPreview(const EnvironmentMap& env, int level, int width, int height, float* rgb) {
  checkImageSize(width, height);
  if (level > kMaxLevel) fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be at most " + std::to_string(kMaxLevel));
  std::vector<float> cells;
  if (level >= 0) cells = projectEnvironment(env, level);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const Vec3 d = latLongPixelDirection(width, height, x, y);
      float* o = &rgb[3 * (size_t(y) * width + x)];
      if (level < 0) {
        const auto L = lookupEnvironment(env, d);
        for (int c = 0; c < 3; ++c) o[c] = L[c];
      } else {
        const float* L = &cells[3 * size_t(directionToCell(level, d))];
        for (int c = 0; c < 3; ++c) o[c] = L[c];
      }
    }
}

}  // namespace pprt

using namespace pprt;
using pprt::api::committedMap;
using pprt::api::guard;
using pprt::api::requireNonNull;

extern "C" {

PPRTError pprtRenderDefaultCamera(PPRTTransport transport, double azimuthDegrees, double elevationDegrees,
                                  double distance, double fovDegrees, double aspect, PPRTCamera* camera) {
  return guard(transport ? transport->device : nullptr, [&] {
    requireNonNull(transport, "transport");
    requireNonNull(camera, "camera (out)");
    const Transport& t = *transport->transport;
    Camera c = defaultCamera(t.positions, t.triangles, azimuthDegrees, elevationDegrees, distance, fovDegrees, aspect);
    for (int k = 0; k < 3; ++k) {
      camera->position[k] = c.position[k];
      camera->target[k] = c.target[k];
      camera->up[k] = c.up[k];
    }
    camera->fovDegrees = c.fovDegrees;
  });
}

PPRTError pprtRenderImage(PPRTTransport transport, const float* vertexRgb, size_t count, PPRTEnvironment background,
                          const PPRTCamera* camera, int width, int height, int samples, float* rgb, float* coverage) {
  return guard(transport ? transport->device : nullptr, [&] {
    requireNonNull(transport, "transport");
    requireNonNull(vertexRgb, "vertexRgb");
    requireNonNull(camera, "camera");
    checkImageBuffer(rgb, width, height, "rgb (out)");
    const Transport& t = *transport->transport;
    if (count != size_t(3) * t.vertices)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected 3 * vertices = " +
                                            std::to_string(size_t(3) * t.vertices));
    std::shared_ptr<const EnvironmentMap> bg;
    if (background) {
      if (background->device != transport->device)
        fail(PPRT_ERROR_INVALID_ARGUMENT, "environment and transport belong to different devices");
      bg = committedMap(background);
    }
    Camera c;
    c.position = Vec3(camera->position[0], camera->position[1], camera->position[2]);
    c.target = Vec3(camera->target[0], camera->target[1], camera->target[2]);
    c.up = Vec3(camera->up[0], camera->up[1], camera->up[2]);
    c.fovDegrees = camera->fovDegrees;
    // Render into scratch buffers so a failure leaves the caller's arrays untouched (API contract).
    std::vector<float> img(size_t(3) * width * height), cov(coverage ? size_t(width) * height : 0);
    renderTransport(t, vertexRgb, bg.get(), c, width, height, samples, img.data(), coverage ? cov.data() : nullptr);
    std::memcpy(rgb, img.data(), img.size() * sizeof(float));
    if (coverage) std::memcpy(coverage, cov.data(), cov.size() * sizeof(float));
  });
}

PPRTError pprtRenderEnvironmentImage(PPRTEnvironment env, int level, int width, int height, float* rgb) {
  return guard(env ? env->device : nullptr, [&] {
    requireNonNull(env, "environment");
    checkImageBuffer(rgb, width, height, "rgb (out)");
    if (level > kMaxLevel) fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be < 0 (the map) or in 0.." + std::to_string(kMaxLevel));
    std::vector<float> img(size_t(3) * width * height);
    renderEnvironmentPreview(*committedMap(env), level, width, height, img.data());
    std::memcpy(rgb, img.data(), img.size() * sizeof(float));
  });
}

}  // extern "C"
