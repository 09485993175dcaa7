// Internal to lib/scene: the pre-scans loadScene runs over a mapped file before OpenMesh reads it
// (scan_ply.cpp, scan_obj.cpp, scan_off.cpp, scan_stl.cpp), and the text helpers they share.
// OpenMesh allocates whatever a header declares, reads "nan" in ASCII files as a stream failure
// and then fills the rest with stale values, and returns success on truncated files; a scan turns
// all of those into specific errors (PPRT_ERROR_IO naming the file), and its counts are compared
// with what OpenMesh delivered so nothing is dropped without an error.
#pragma once
#include <algorithm>
#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "scene/detail/build.h"

namespace pprt {
namespace detail {

// What a scan learnt about the file; -1 = not known from the file itself.
struct Expected {
  int64_t vertices = -1;
  int64_t faces = -1;
  std::vector<float> xyz;  // PLY, OBJ, ASCII OFF: the positions as the file has them, to check OpenMesh's order
  int64_t skippedFaces = 0;     // faces the reader will drop (counted as degenerate)
  int64_t extraDegenerate = 0;  // triangles of those and of corners the reader removes
};

// Each scans a whole file (data, size: the mapping of path) and throws on what OpenMesh would
// mishandle.
Expected scanPly(const std::string& path, const char* data, size_t size);
Expected scanObj(const std::string& path, const char* data, size_t size);
Expected scanOff(const std::string& path, const char* data, size_t size);
Expected scanStl(const std::string& path, const char* data, size_t size);

// Text helpers.

inline bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f'; }

// Parses a whole token as a number (strtod accepts nan/inf, unlike the iostreams OpenMesh uses).
// Tokens are copied because the mapping is not NUL-terminated.
inline bool parseNumber(const char* b, const char* e, double& out, bool asFloat) {
  char buf[128];
  size_t n = size_t(e - b);
  if (n == 0 || n >= sizeof buf) return false;
  std::memcpy(buf, b, n);
  buf[n] = 0;
  char* end = nullptr;
  out = asFloat ? double(std::strtof(buf, &end)) : std::strtod(buf, &end);
  return end == buf + n;
}

inline bool parseInteger(const char* b, const char* e, long long& out) {
  char buf[64];
  size_t n = size_t(e - b);
  if (n == 0 || n >= sizeof buf) return false;
  std::memcpy(buf, b, n);
  buf[n] = 0;
  char* end = nullptr;
  errno = 0;
  out = std::strtoll(buf, &end, 10);
  return end == buf + n && errno == 0;
}

inline std::string shown(const char* b, const char* e) {
  std::string s(b, size_t(std::min<ptrdiff_t>(e - b, 40)));
  return "'" + s + (e - b > 40 ? "...'" : "'");
}

// Splits [b, e) into lines (without '\r\n') and calls f(lineNumber, begin, end) until it returns false.
template <class F> void forEachLine(const char* b, const char* e, size_t firstLine, F&& f) {
  size_t line = firstLine;
  while (b < e) {
    const char* nl = static_cast<const char*>(std::memchr(b, '\n', size_t(e - b)));
    const char* le = nl ? nl : e;
    const char* te = le;
    if (te > b && te[-1] == '\r') --te;
    if (!f(line, b, te)) return;
    ++line;
    b = nl ? nl + 1 : e;
  }
}

// Whitespace-separated tokens of one line.
struct Tokens {
  const char* p;
  const char* e;
  bool next(const char*& tb, const char*& te) {
    while (p < e && isSpace(*p)) ++p;
    if (p >= e) return false;
    tb = p;
    while (p < e && !isSpace(*p)) ++p;
    te = p;
    return true;
  }
};


} // namespace detail
} // namespace pprt
