// Layout geometry (SOURCES.md §2, docs/design.md, "Environment maps"): lat-long and cube as OpenEXR's ImfEnvmap.h (written
// out in double here, and checked against ImfEnvmap.h by tests/test_envmap.cpp), HDR Shop's vertical
// cross, Debevec's angular probe. Also the bilinear lookup and the public pixel mappings.
#include "envmap/layout.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "sphere/cells.h"

namespace pprt {
namespace envmap_detail {

namespace {

// Solid angle of the face-plane rectangle [0, a] x [0, b] (signed), seen from the cube's centre.
double rectCorner(double a, double b) { return std::atan2(a * b, std::sqrt(1.0 + a * a + b * b)); }
double rectSolidAngle(double a0, double a1, double b0, double b1) {
  return rectCorner(a1, b1) - rectCorner(a0, b1) - rectCorner(a1, b0) + rectCorner(a0, b0);
}

// Cross cells (column, row) of the faces +X, -X, +Y, -Y, +Z, -Z.
constexpr int kCrossCell[6][2] = {{2, 1}, {0, 1}, {1, 0}, {1, 2}, {1, 3}, {1, 1}};

double sinc(double t) { return std::fabs(t) < 1e-8 ? 1.0 : std::sin(t) / t; }

[[noreturn]] void badSize(const char* layout, int w, int h, const char* want) {
  fail(PPRT_ERROR_INVALID_ARGUMENT, std::string("a ") + layout + " map must be " + want + "; this image is " +
                                        std::to_string(w) + "x" + std::to_string(h));
}

} // namespace

Rotation::Rotation(double degrees) {
  // Exact for multiples of 90 degrees, so a quarter turn moves texels without rounding noise.
  double q = degrees / 90.0;
  if (q == std::floor(q)) {
    const int k = int(std::fmod(std::fmod(q, 4.0) + 4.0, 4.0));
    const double cs[4] = {1, 0, -1, 0}, sn[4] = {0, 1, 0, -1};
    c = cs[k];
    s = sn[k];
  } else {
    c = std::cos(degrees * kPi / 180.0);
    s = std::sin(degrees * kPi / 180.0);
  }
}

Geometry::Geometry(const EnvironmentMap& env) : layout_(env.layout), width_(env.width), height_(env.height) {
  const int w = width_, h = height_;
  if (layout_ != EnvLayout::Constant && (w <= 0 || h <= 0 || env.rgb.size() != size_t(w) * size_t(h) * 3))
    fail(PPRT_ERROR_INVALID_ARGUMENT, "environment map " + env.path + ": pixel data does not match its size");
  switch (layout_) {
    case EnvLayout::Constant: break;
    case EnvLayout::LatLong: {
      if (w < 2 || h < 2) badSize("lat-long", w, h, "at least 2x2");
      Patch p;
      p.nx = w;
      p.ny = h;
      p.lo = 0;
      p.hi = w - 1;
      p.loY = 0;
      p.hiY = h - 1;
      patches_[size_t(count_++)] = p;
      break;
    }
    case EnvLayout::Cube: {
      if (h != 6 * w || w < 2) badSize("cube", w, h, "s x 6s (faces stacked +X, -X, +Y, -Y, +Z, -Z), s >= 2");
      size_ = w;
      for (int f = 0; f < 6; ++f) {
        Patch p;
        p.y0 = f * w;
        p.nx = p.ny = w;
        p.face = f;
        p.lo = p.loY = 0;
        p.hi = p.hiY = w - 1;
        patches_[size_t(count_++)] = p;
      }
      break;
    }
    case EnvLayout::Cross: {
      if (w % 3 != 0 || h * 3 != w * 4) badSize("vertical cross", w, h, "3s x 4s");
      size_ = w / 3;
      for (int f = 0; f < 6; ++f) {
        Patch p;
        p.x0 = kCrossCell[f][0] * size_;
        p.y0 = kCrossCell[f][1] * size_;
        p.nx = p.ny = size_;
        p.face = f;
        p.lo = p.loY = -0.5;
        p.hi = p.hiY = size_ - 0.5;
        patches_[size_t(count_++)] = p;
      }
      break;
    }
    case EnvLayout::Probe: {
      if (w != h) badSize("light probe (angular)", w, h, "square");
      size_ = w;
      Patch p;
      p.nx = p.ny = w;
      p.lo = p.loY = -0.5;
      p.hi = p.hiY = w - 0.5;
      patches_[size_t(count_++)] = p;
      break;
    }
  }
}

Vec3 Geometry::direction(int p, double x, double y) const {
  switch (layout_) {
    case EnvLayout::LatLong: {
      // ImfEnvmap.h LatLongMap::latLong / direction.
      const double lat = -kPi * (y / (height_ - 1) - 0.5), lon = -2 * kPi * (x / (width_ - 1) - 0.5);
      return {std::sin(lon) * std::cos(lat), std::sin(lat), std::cos(lon) * std::cos(lat)};
    }
    case EnvLayout::Cube: {
      const double a = 2 * x / (size_ - 1) - 1, b = 2 * y / (size_ - 1) - 1;
      return normalize(faceDirection(patches_[size_t(p)].face, a, b));
    }
    case EnvLayout::Cross: {
      const double a = 2 * (x + 0.5) / size_ - 1, b = 2 * (y + 0.5) / size_ - 1;
      const int f = patches_[size_t(p)].face;
      // HDR Shop stores the back face (+Z) rotated by 180 degrees: (a, b, 1) = faceDirection(+Z, -a, -b).
      return normalize(f == 4 ? faceDirection(4, -a, -b) : faceDirection(f, a, b));
    }
    case EnvLayout::Probe: {
      const double u = 2 * (x + 0.5) / size_ - 1, v = 1 - 2 * (y + 0.5) / size_;
      const double r = std::sqrt(u * u + v * v);
      if (r == 0) return {0, 0, -1};
      const double theta = kPi * std::min(r, 1.0), st = std::sin(theta);
      return normalize(Vec3{u / r * st, v / r * st, -std::cos(theta)});
    }
    case EnvLayout::Constant: break;
  }
  return {0, 0, 1};
}

double Geometry::solidAngle(int p, double x0, double x1, double y0, double y1) const {
  switch (layout_) {
    case EnvLayout::LatLong: {
      // A band of longitude times a band of latitude: dlon * (sin lat_top - sin lat_bottom).
      const double dlon = 2 * kPi * (x1 - x0) / (width_ - 1);
      const double lat0 = kPi * (0.5 - y0 / (height_ - 1)), lat1 = kPi * (0.5 - y1 / (height_ - 1));
      return dlon * (std::sin(lat0) - std::sin(lat1));
    }
    case EnvLayout::Cube: {
      const double k = 2.0 / (size_ - 1);
      return rectSolidAngle(k * x0 - 1, k * x1 - 1, k * y0 - 1, k * y1 - 1);
    }
    case EnvLayout::Cross: {
      const double k = 2.0 / size_;
      return rectSolidAngle(k * (x0 + 0.5) - 1, k * (x1 + 0.5) - 1, k * (y0 + 0.5) - 1, k * (y1 + 0.5) - 1);
    }
    case EnvLayout::Probe: {
      // d(omega) = pi^2 sin(theta)/theta du dv, theta = pi r; (u, v) spans 2/N per pixel.
      const double xc = 0.5 * (x0 + x1), yc = 0.5 * (y0 + y1);
      const double u = 2 * (xc + 0.5) / size_ - 1, v = 1 - 2 * (yc + 0.5) / size_;
      const double r = std::sqrt(u * u + v * v);
      const double k = 2.0 / size_;
      return (x1 - x0) * (y1 - y0) * k * k * kPi * kPi * sinc(kPi * std::min(r, 1.0));
    }
    case EnvLayout::Constant: break;
  }
  return 0;
}

bool Geometry::inside(double x, double y) const {
  if (layout_ != EnvLayout::Probe) return true;
  const double u = 2 * (x + 0.5) / size_ - 1, v = 1 - 2 * (y + 0.5) / size_;
  return u * u + v * v <= 1.0;
}

void Geometry::toPixel(const Vec3& mapDir, int* p, double* x, double* y) const {
  const Vec3 d = normalize(mapDir);
  switch (layout_) {
    case EnvLayout::LatLong: {
      // ImfEnvmap.h LatLongMap::latLong(direction) / pixelPosition.
      const double lat = std::asin(std::clamp(d.y, -1.0, 1.0));
      const double lon = (d.x == 0 && d.z == 0) ? 0.0 : std::atan2(d.x, d.z);
      *p = 0;
      *x = (0.5 - lon / (2 * kPi)) * (width_ - 1);
      *y = (0.5 - lat / kPi) * (height_ - 1);
      return;
    }
    case EnvLayout::Cube:
    case EnvLayout::Cross: {
      int face;
      double a, b;
      directionToFace(d, &face, &a, &b);
      *p = face;  // patches are in face order
      if (layout_ == EnvLayout::Cube) {
        *x = (a + 1) * 0.5 * (size_ - 1);
        *y = (b + 1) * 0.5 * (size_ - 1);
      } else {
        if (face == 4) {
          a = -a;
          b = -b;
        }
        *x = (a + 1) * 0.5 * size_ - 0.5;
        *y = (b + 1) * 0.5 * size_ - 0.5;
      }
      return;
    }
    case EnvLayout::Probe: {
      // theta from the front (-Z); r = theta / pi; (u, v) along (dx, dy). The back pole (+Z) is the
      // whole rim: any rim point will do.
      const double s = std::sqrt(d.x * d.x + d.y * d.y);
      const double r = std::atan2(s, -d.z) / kPi;
      const double u = s > 0 ? d.x / s * r : r, v = s > 0 ? d.y / s * r : 0.0;
      *p = 0;
      *x = (u + 1) * 0.5 * size_ - 0.5;
      *y = (1 - v) * 0.5 * size_ - 0.5;
      return;
    }
    case EnvLayout::Constant: break;
  }
  fail(PPRT_ERROR_INVALID_ARGUMENT, "a constant environment has no pixels");
}

double Geometry::maxTexelSolidAngle() const {
  switch (layout_) {
    case EnvLayout::LatLong:
      return 2 * kPi / (width_ - 1) * 2 * std::sin(0.5 * kPi / (height_ - 1));  // the equator's texel
    case EnvLayout::Cube: return rectSolidAngle(-1.0 / (size_ - 1), 1.0 / (size_ - 1), -1.0 / (size_ - 1), 1.0 / (size_ - 1));
    case EnvLayout::Cross: return rectSolidAngle(-1.0 / size_, 1.0 / size_, -1.0 / size_, 1.0 / size_);
    case EnvLayout::Probe: return (2 * kPi / size_) * (2 * kPi / size_);
    case EnvLayout::Constant: break;
  }
  return 4 * kPi;
}

bool Geometry::texelUsed(int x, int y) const {
  switch (layout_) {
    case EnvLayout::Cross: {
      const int cx = x / size_, cy = y / size_;
      for (const auto& c : kCrossCell)
        if (c[0] == cx && c[1] == cy) return true;
      return false;
    }
    case EnvLayout::Probe: {
      // Any texel whose footprint reaches into the disc (half-diagonal sqrt(2)/N in r).
      const double u = 2 * (x + 0.5) / size_ - 1, v = 1 - 2 * (y + 0.5) / size_;
      return std::sqrt(u * u + v * v) <= 1 + 1.5 / size_;
    }
    default: return true;
  }
}

std::array<double, 3> lookupMap(const EnvironmentMap& env, const Geometry& g, const Vec3& mapDir) {
  if (env.layout == EnvLayout::Constant) return {env.constant[0], env.constant[1], env.constant[2]};
  int p;
  double x, y;
  g.toPixel(mapDir, &p, &x, &y);
  const Patch& pt = g.patch(p);
  // Bilinear between texel centres, clamped to the patch: never reads across a face into a cross's
  // unused cells. The probe also skips taps outside its disc (the caption lives there).
  x = std::clamp(x, 0.0, double(pt.nx - 1));
  y = std::clamp(y, 0.0, double(pt.ny - 1));
  const int i0 = std::min(int(std::floor(x)), pt.nx - 1), j0 = std::min(int(std::floor(y)), pt.ny - 1);
  const int i1 = std::min(i0 + 1, pt.nx - 1), j1 = std::min(j0 + 1, pt.ny - 1);
  const double fx = x - i0, fy = y - j0;
  const int ti[4] = {i0, i1, i0, i1}, tj[4] = {j0, j0, j1, j1};
  const double tw[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  std::array<double, 3> out{0, 0, 0};
  double wsum = 0;
  for (int k = 0; k < 4; ++k) {
    if (tw[k] <= 0 || !g.inside(ti[k], tj[k])) continue;
    const float* t = &env.rgb[3 * (size_t(pt.y0 + tj[k]) * size_t(env.width) + size_t(pt.x0 + ti[k]))];
    for (int c = 0; c < 3; ++c) out[size_t(c)] += tw[k] * t[c];
    wsum += tw[k];
  }
  if (wsum > 0) {
    for (double& v : out) v /= wsum;
    return out;
  }
  // Only on the probe's rim: the nearest texel inside the disc, towards the centre.
  const double n = pt.nx, cx = 0.5 * (n - 1), cy = 0.5 * (n - 1);
  double dx = x - cx, dy = y - cy;
  const double rr = std::sqrt(dx * dx + dy * dy);
  const double rin = 0.5 * n - 1.0;  // pixel centres within this radius are inside
  if (rr > rin && rr > 0) {
    dx *= rin / rr;
    dy *= rin / rr;
  }
  const int i = std::clamp(int(std::lround(cx + dx)), 0, pt.nx - 1), j = std::clamp(int(std::lround(cy + dy)), 0, pt.ny - 1);
  const float* t = &env.rgb[3 * (size_t(pt.y0 + j) * size_t(env.width) + size_t(pt.x0 + i))];
  return {t[0], t[1], t[2]};
}

} // namespace envmap_detail

std::array<float, 3> lookupEnvironment(const EnvironmentMap& env, const Vec3& d) {
  envmap_detail::Geometry g(env);
  const envmap_detail::Rotation rot(env.rotateDegrees);
  const auto v = envmap_detail::lookupMap(env, g, rot.toMap(d));
  return {float(v[0] * env.scale), float(v[1] * env.scale), float(v[2] * env.scale)};
}

Vec3 environmentPixelDirection(const EnvironmentMap& env, double x, double y) {
  envmap_detail::Geometry g(env);
  if (env.layout == EnvLayout::Constant) fail(PPRT_ERROR_INVALID_ARGUMENT, "a constant environment has no pixels");
  // The patch holding (x, y): the one whose texel rectangle contains the nearest texel.
  const int ix = std::clamp(int(std::lround(x)), 0, env.width - 1), iy = std::clamp(int(std::lround(y)), 0, env.height - 1);
  for (int p = 0; p < g.patchCount(); ++p) {
    const envmap_detail::Patch& pt = g.patch(p);
    if (ix >= pt.x0 && ix < pt.x0 + pt.nx && iy >= pt.y0 && iy < pt.y0 + pt.ny)
      return envmap_detail::Rotation(env.rotateDegrees).toWorld(g.direction(p, x - pt.x0, y - pt.y0));
  }
  fail(PPRT_ERROR_INVALID_ARGUMENT, "pixel (" + std::to_string(x) + ", " + std::to_string(y) + ") of " + env.path +
                                        " is not on the map (an unused cell of the cross)");
}

void environmentDirectionPixel(const EnvironmentMap& env, const Vec3& d, double* x, double* y) {
  envmap_detail::Geometry g(env);
  int p;
  g.toPixel(envmap_detail::Rotation(env.rotateDegrees).toMap(d), &p, x, y);
  *x += g.patch(p).x0;
  *y += g.patch(p).y0;
}

} // namespace pprt
