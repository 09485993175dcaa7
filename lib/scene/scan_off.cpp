// The OFF pre-scan (detail/scan.h): ASCII and binary headers, the ASCII body line by line.
#include "scene/detail/scan.h"

#include <cmath>

namespace pprt {
namespace detail {

Expected scanOff(const std::string& path, const char* data, size_t size) {
  Expected ex;
  // Header: [ST][C][N][4][n]OFF [BINARY], then the three counts (possibly on the same line).
  size_t line = 1;
  const char* p = data;
  const char* end = data + size;
  // OpenMesh's OFF reader does not know comments: one before the data makes it return garbage
  // (uninitialised counts) with success, so they are refused here.
  const std::string noComments = "comments ('#') before the end of the OFF data are not supported (OpenMesh misreads them)";
  auto skipSpaceAndComments = [&]() {
    while (p < end) {
      if (*p == '#') {
        ioFail(path, "line " + std::to_string(line) + ": " + noComments);
      } else if (isSpace(*p)) {
        if (*p == '\n') ++line;
        ++p;
      } else {
        break;
      }
    }
  };
  auto token = [&]() {
    skipSpaceAndComments();
    const char* b = p;
    while (p < end && !isSpace(*p) && *p != '#') ++p;
    return std::string(b, p);
  };
  std::string magic = token();
  if (magic.size() < 3 || magic.compare(magic.size() - 3, 3, "OFF") != 0)
    ioFail(path, "not an OFF file (no 'OFF' magic)");
  if (magic.find('4') != std::string::npos || magic.find('n') != std::string::npos)
    ioFail(path, "unsupported OFF variant '" + magic + "' (only 3-D vertices)");
  const char* save = p;
  bool binary = token() == "BINARY";
  if (!binary) p = save;
  for (const char* q = p; q < end && *q != '\n'; ++q)
    if (!isSpace(*q))
      ioFail(path, "counts on the '" + magic + "' line are not supported (OpenMesh expects them on the next line)");
  uint64_t counts[3] = {0, 0, 0};
  if (binary) {
    while (p < end && *p != '\n') ++p;
    if (p < end) ++p;
    if (size_t(end - p) < 12) ioFail(path, "truncated OFF header");
    for (int k = 0; k < 3; ++k) {
      unsigned char b[4];
      std::memcpy(b, p + 4 * k, 4);
      // Binary OFF is big-endian.
      counts[k] = (uint64_t(b[0]) << 24) | (uint64_t(b[1]) << 16) | (uint64_t(b[2]) << 8) | b[3];
    }
    p += 12;
  } else {
    for (int k = 0; k < 3; ++k) {
      std::string c = token();
      if (c.empty() || c.size() > 18 || c.find_first_not_of("0123456789") != std::string::npos)
        ioFail(path, "OFF header: bad count '" + c + "'");
      counts[k] = std::stoull(c);
    }
  }
  uint64_t nv = counts[0], nf = counts[1], remaining = uint64_t(end - p);
  // Smallest possible records: ASCII "0 0 0\n" per vertex, "3 0 1 2"-ish per face; binary 12 and 16.
  uint64_t minV = binary ? 12 : 6, minF = binary ? 16 : 2;
  if (nv > remaining / minV || nf > (remaining - nv * minV) / minF)
    ioFail(path, "header declares " + std::to_string(nv) + " vertices and " + std::to_string(nf) + " faces, more than the " +
                     std::to_string(remaining) + " bytes of data can hold (truncated or corrupt header)");
  if (nv > kMaxVertices) ioFail(path, "header declares " + std::to_string(nv) + " vertices (too many)");
  if (nf == 0) ioFail(path, "no faces (the OFF header declares 0 faces)");
  ex.vertices = int64_t(nv);
  ex.faces = int64_t(nf);
  if (binary) return ex;  // sizes checked; OpenMesh parses the rest
  ex.xyz.reserve(3 * nv);  // bounded by the file size above

  // ASCII body: one vertex or face per non-empty, non-comment line, as OpenMesh reads it.
  while (p < end && *p != '\n') ++p;  // rest of the counts line
  uint64_t seenV = 0, seenF = 0;
  forEachLine(p < end ? p + 1 : end, end, line + 1, [&](size_t ln, const char* b, const char* e) {
    Tokens t{b, e};
    const char *tb, *te;
    if (!t.next(tb, te)) return true;
    if (*tb == '#') {
      if (seenV < nv || seenF < nf) ioFail(path, "line " + std::to_string(ln) + ": " + noComments);
      return true;
    }
    if (seenV < nv) {
      for (int k = 0; k < 3; ++k) {
        double x;
        if (k > 0 && !t.next(tb, te)) tb = te = e;
        if (!parseNumber(tb, te, x, true))
          ioFail(path, "line " + std::to_string(ln) + ": vertex " + std::to_string(seenV) + " needs three numbers");
        if (!std::isfinite(x)) ioFail(path, "vertex " + std::to_string(seenV) + " has a non-finite coordinate");
        ex.xyz.push_back(float(x));
      }
      ++seenV;
    } else if (seenF < nf) {
      long long n;
      if (!parseInteger(tb, te, n) || n < 0 || uint64_t(n) > kMaxPolygonCorners)
        ioFail(path, "line " + std::to_string(ln) + ": face " + std::to_string(seenF) + " has a bad corner count");
      for (long long k = 0; k < n; ++k) {
        long long v;
        if (!t.next(tb, te) || !parseInteger(tb, te, v))
          ioFail(path, "line " + std::to_string(ln) + ": face " + std::to_string(seenF) + " has fewer indices than it declares");
        if (v < 0 || uint64_t(v) >= nv)
          ioFail(path, "face " + std::to_string(seenF) + " references vertex " + std::to_string(v) +
                           ", out of range (the file has " + std::to_string(nv) + " vertices)");
      }
      ++seenF;
    } else {
      return false;
    }
    return true;
  });
  if (seenV < nv || seenF < nf)
    ioFail(path, "truncated: " + std::to_string(seenV) + " of " + std::to_string(nv) + " vertices and " +
                     std::to_string(seenF) + " of " + std::to_string(nf) + " faces present");
  return ex;
}

} // namespace detail
} // namespace pprt
