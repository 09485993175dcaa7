// The STL pre-scan (detail/scan.h): binary when the size matches the triangle count, else ASCII.
#include "scene/detail/scan.h"

#include <cmath>

namespace pprt {
namespace detail {

Expected scanStl(const std::string& path, const char* data, size_t size) {
  Expected ex;
  // Binary when the size matches the triangle count (OpenMesh decides the same way).
  if (size >= 84) {
    uint32_t n;
    std::memcpy(&n, data + 80, 4);
    if (84 + uint64_t(n) * 50 == size) {
      if (n == 0) ioFail(path, "no faces (binary STL with 0 triangles)");
      for (uint32_t t = 0; t < n; ++t)
        for (int k = 0; k < 9; ++k) {
          float x;
          std::memcpy(&x, data + 84 + size_t(t) * 50 + 12 + 4 * k, 4);
          if (!std::isfinite(x)) ioFail(path, "triangle " + std::to_string(t) + " has a non-finite coordinate");
        }
      ex.faces = n;
      return ex;
    }
  }
  int64_t facets = 0, vertices = 0;
  forEachLine(data, data + size, 1, [&](size_t line, const char* b, const char* e) {
    Tokens t{b, e};
    const char *tb, *te;
    if (!t.next(tb, te)) return true;
    std::string kw(tb, te);
    if (kw == "facet") ++facets;
    if (kw == "vertex") {
      for (int k = 0; k < 3; ++k) {
        double x;
        if (!t.next(tb, te) || !parseNumber(tb, te, x, true))
          ioFail(path, "line " + std::to_string(line) + ": vertex needs three numbers");
        if (!std::isfinite(x))
          ioFail(path, "triangle " + std::to_string(vertices / 3) + " (line " + std::to_string(line) +
                           ") has a non-finite coordinate");
      }
      ++vertices;
    }
    return true;
  });
  if (facets == 0) ioFail(path, "no faces (not an STL file, or one without facets)");
  ex.faces = facets;
  return ex;
}

} // namespace detail
} // namespace pprt
