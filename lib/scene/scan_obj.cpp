// The OBJ pre-scan (detail/scan.h).
#include "scene/detail/scan.h"

#include <algorithm>
#include <cmath>

namespace pprt {
namespace detail {

// Mirrors OpenMesh's OBJ reader (two passes, so faces may reference later vertices; negative
// indices count back from the vertices read so far) and refuses what it mishandles: a vertex it
// cannot parse is dropped (shifting every later index), a face token without a vertex index trips
// an assert() that aborts the process (Debian builds keep asserts), junk tokens are skipped. It
// also removes repeated indices from a face and skips faces left with fewer than 3 corners; those
// are counted here as degenerate so the totals stay honest.
Expected scanObj(const std::string& path, const char* data, size_t size) {
  Expected ex;
  int64_t v = 0, f = 0;
  int64_t maxIndex = 0;
  size_t maxIndexLine = 0;
  std::vector<int64_t> face;
  forEachLine(data, data + size, 1, [&](size_t line, const char* b, const char* e) {
    Tokens t{b, e};
    const char *tb, *te;
    if (!t.next(tb, te)) return true;
    auto where = [&]() { return "line " + std::to_string(line) + ": "; };
    if (te - tb == 1 && *tb == 'v') {
      for (int k = 0; k < 3; ++k) {
        double x;
        if (!t.next(tb, te) || !parseNumber(tb, te, x, true))
          ioFail(path, where() + "vertex " + std::to_string(v) + " needs three numbers");
        if (!std::isfinite(x))
          ioFail(path, "vertex " + std::to_string(v) + " (line " + std::to_string(line) + ") has a non-finite coordinate");
        ex.xyz.push_back(float(x));
      }
      ++v;
    } else if (te - tb == 1 && *tb == 'f') {
      face.clear();
      while (t.next(tb, te) && *tb != '#') {  // OpenMesh skips an inline "# comment"
        const char* slash = static_cast<const char*>(std::memchr(tb, '/', size_t(te - tb)));
        const char* ve = slash ? slash : te;
        long long idx;
        if (ve == tb) ioFail(path, where() + "face " + std::to_string(f) + " has a corner without a vertex index " + shown(tb, te));
        if (!parseInteger(tb, ve, idx)) ioFail(path, where() + "face " + std::to_string(f) + ": bad vertex reference " + shown(tb, te));
        for (const char* q = ve; q < te; ++q)
          if (*q != '/' && *q != '-' && *q != '+' && (*q < '0' || *q > '9'))
            ioFail(path, where() + "face " + std::to_string(f) + ": bad vertex reference " + shown(tb, te));
        if (idx == 0) ioFail(path, where() + "face " + std::to_string(f) + " uses vertex index 0 (OBJ counts from 1)");
        if (idx < 0) {
          if (-idx > v)
            ioFail(path, "face " + std::to_string(f) + " (line " + std::to_string(line) + ") references vertex " +
                             std::to_string(idx) + ", out of range (only " + std::to_string(v) + " vertices before it)");
          idx = v + idx + 1;
        } else if (idx > maxIndex) {
          maxIndex = idx;
          maxIndexLine = line;
        }
        face.push_back(idx);
      }
      const int64_t n = int64_t(face.size());
      std::sort(face.begin(), face.end());
      const int64_t distinct = int64_t(std::unique(face.begin(), face.end()) - face.begin());
      if (distinct < 3) {
        ++ex.skippedFaces;  // OpenMesh will not pass it on
        ex.extraDegenerate += std::max<int64_t>(n - 2, 1);
      } else {
        ex.extraDegenerate += n - distinct;  // the triangles lost to OpenMesh's de-duplication
      }
      ++f;
    }
    return true;
  });
  if (v > int64_t(kMaxVertices)) ioFail(path, std::to_string(v) + " vertices (too many)");
  if (f == 0) ioFail(path, "no faces (no 'f' lines)");
  if (maxIndex > v)
    ioFail(path, "line " + std::to_string(maxIndexLine) + ": a face references vertex " + std::to_string(maxIndex) +
                     ", out of range (the file has " + std::to_string(v) + " vertices)");
  ex.vertices = v;
  ex.faces = f - ex.skippedFaces;
  return ex;
}

} // namespace detail
} // namespace pprt
