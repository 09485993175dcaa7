// Internal types shared by every stage: small vector math, the library's exception type.
#pragma once
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "pprt/pprt.h"

namespace pprt {

// Errors inside the library are thrown as pprt::Error and turned into PPRTError codes
// at the C boundary (lib/api/api.cpp); nothing else crosses it.
class Error : public std::runtime_error {
public:
  Error(PPRTError code, const std::string& message) : std::runtime_error(message), code_(code) {}
  PPRTError code() const { return code_; }

private:
  PPRTError code_;
};

[[noreturn]] inline void fail(PPRTError code, const std::string& message) { throw Error(code, message); }

struct Vec3 {
  double x = 0, y = 0, z = 0;
  Vec3() = default;
  Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}
  Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  Vec3 operator/(double s) const { return {x / s, y / s, z / s}; }
  Vec3 operator-() const { return {-x, -y, -z}; }
  Vec3& operator+=(const Vec3& o) { x += o.x; y += o.y; z += o.z; return *this; }
  double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};
inline double dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double length(const Vec3& a) { return std::sqrt(dot(a, a)); }
inline Vec3 normalize(const Vec3& a) {
  double l = length(a);
  return l > 0 ? a / l : Vec3{};
}

constexpr double kPi = 3.14159265358979323846;

} // namespace pprt
