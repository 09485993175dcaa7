// Mesh loading (DESIGN §4). OpenMesh parses the files, but into our own BaseImporter that records
// the raw polygon soup: read_mesh into a TriMesh/PolyMesh silently duplicates vertices at complex
// edges (the dragon _res3 grows from 22,998 to 32,238 vertices), which would break "output vertex
// i = input vertex i" and lose the back-to-back twin faces. Before OpenMesh sees a file we scan it
// ourselves (cheaply, mmapped): OpenMesh allocates whatever a header declares, reads "nan" in ASCII
// files as a stream failure and then fills the rest with stale values, and returns success on
// truncated files; the scan turns all of those into specific errors, and its counts are compared
// with what OpenMesh delivered so nothing is dropped without an error.
#include "scene/scene.h"

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <mutex>
#include <sstream>

namespace pprt {

namespace {

// OpenMesh's readers are singletons with mutable per-read state, so reads are serialised.
std::mutex gOpenMeshMutex;

// Most vertices a mesh may have: OpenMesh handles are int, our indices uint32.
constexpr uint64_t kMaxVertices = uint64_t(std::numeric_limits<int32_t>::max());
// Most corners of one polygon (a list count above this is a corrupt file, not a polygon).
constexpr uint64_t kMaxPolygonCorners = 1u << 20;

[[noreturn]] void ioFail(const std::string& path, const std::string& what) {
  fail(PPRT_ERROR_IO, path + ": " + what);
}

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The whole file, mapped read-only: the scans below touch every byte once, without a copy.
class MappedFile {
public:
  explicit MappedFile(const std::string& path) {
    int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) ioFail(path, std::string("cannot open: ") + std::strerror(errno));
    struct stat st {};
    if (::fstat(fd, &st) != 0) {
      int e = errno;
      ::close(fd);
      ioFail(path, std::string("cannot stat: ") + std::strerror(e));
    }
    if (S_ISDIR(st.st_mode)) {
      ::close(fd);
      ioFail(path, "is a directory, not a mesh file");
    }
    size_ = size_t(st.st_size);
    if (size_ == 0) {
      ::close(fd);
      ioFail(path, "empty file");
    }
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
    int e = errno;
    ::close(fd);
    if (p == MAP_FAILED) ioFail(path, std::string("cannot read: ") + std::strerror(e));
    data_ = static_cast<const char*>(p);
  }
  ~MappedFile() { ::munmap(const_cast<char*>(data_), size_); }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  const char* data() const { return data_; }
  size_t size() const { return size_; }

private:
  const char* data_ = nullptr;
  size_t size_ = 0;
};

// What a scan learnt about the file; -1 = not known from the file itself.
struct Expected {
  int64_t vertices = -1;
  int64_t faces = -1;
  std::vector<float> xyz;  // PLY, OBJ, ASCII OFF: the positions as the file has them, to check OpenMesh's order
  int64_t skippedFaces = 0;     // faces the reader will drop (counted as degenerate)
  int64_t extraDegenerate = 0;  // triangles of those and of corners the reader removes
};

// ---- text helpers ------------------------------------------------------------------------------

bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f'; }

// Parses a whole token as a number (strtod accepts nan/inf, unlike the iostreams OpenMesh uses).
// Tokens are copied because the mapping is not NUL-terminated.
bool parseNumber(const char* b, const char* e, double& out, bool asFloat) {
  char buf[128];
  size_t n = size_t(e - b);
  if (n == 0 || n >= sizeof buf) return false;
  std::memcpy(buf, b, n);
  buf[n] = 0;
  char* end = nullptr;
  out = asFloat ? double(std::strtof(buf, &end)) : std::strtod(buf, &end);
  return end == buf + n;
}

bool parseInteger(const char* b, const char* e, long long& out) {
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

std::string shown(const char* b, const char* e) {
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

// ---- PLY ---------------------------------------------------------------------------------------

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64, Invalid };

PlyType plyType(const std::string& s) {
  if (s == "char" || s == "int8") return PlyType::Int8;
  if (s == "uchar" || s == "uint8") return PlyType::UInt8;
  if (s == "short" || s == "int16") return PlyType::Int16;
  if (s == "ushort" || s == "uint16") return PlyType::UInt16;
  if (s == "int" || s == "int32") return PlyType::Int32;
  if (s == "uint" || s == "uint32") return PlyType::UInt32;
  if (s == "float" || s == "float32") return PlyType::Float32;
  if (s == "double" || s == "float64") return PlyType::Float64;
  return PlyType::Invalid;
}

size_t plySize(PlyType t) {
  switch (t) {
    case PlyType::Int8: case PlyType::UInt8: return 1;
    case PlyType::Int16: case PlyType::UInt16: return 2;
    case PlyType::Int32: case PlyType::UInt32: case PlyType::Float32: return 4;
    case PlyType::Float64: return 8;
    default: return 0;
  }
}

bool plyIsFloat(PlyType t) { return t == PlyType::Float32 || t == PlyType::Float64; }

struct PlyProperty {
  std::string name;
  bool list = false;
  PlyType countType = PlyType::Invalid;
  PlyType type = PlyType::Invalid;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyFormat { Ascii, BinaryLE, BinaryBE };

struct PlyHeader {
  PlyFormat format = PlyFormat::Ascii;
  std::vector<PlyElement> elements;
  size_t bodyOffset = 0;
};

PlyHeader parsePlyHeader(const std::string& path, const char* data, size_t size) {
  PlyHeader h;
  bool sawMagic = false, sawFormat = false, done = false;
  std::string problem;
  const char* end = data + std::min<size_t>(size, size_t(1) << 20);  // headers are small
  forEachLine(data, end, 1, [&](size_t line, const char* b, const char* e) {
    std::istringstream in(std::string(b, e));
    std::string kw;
    in >> kw;
    std::string where = "PLY header line " + std::to_string(line) + ": ";
    if (!sawMagic) {
      if (kw != "ply") problem = "not a PLY file (no 'ply' magic)";
      sawMagic = true;
      return problem.empty();
    }
    if (kw.empty() || kw == "comment" || kw == "obj_info") return true;
    if (kw == "format") {
      std::string f, v;
      in >> f >> v;
      if (f == "ascii") h.format = PlyFormat::Ascii;
      else if (f == "binary_little_endian") h.format = PlyFormat::BinaryLE;
      else if (f == "binary_big_endian") h.format = PlyFormat::BinaryBE;
      else problem = where + "unknown format '" + f + "'";
      // OpenMesh's reader loops forever on a version it cannot parse as a number.
      double ver;
      if (problem.empty() && !parseNumber(v.data(), v.data() + v.size(), ver, false))
        problem = where + "bad format version '" + v + "'";
      sawFormat = true;
    } else if (kw == "element") {
      PlyElement el;
      std::string count;
      in >> el.name >> count;
      // Counts are parsed by hand: no sign, no overflow, so '1000000000000' stays what it says.
      if (count.empty() || count.size() > 18 || count.find_first_not_of("0123456789") != std::string::npos)
        problem = where + "bad element count '" + count + "'";
      else
        el.count = std::stoull(count);
      h.elements.push_back(el);
    } else if (kw == "property") {
      if (h.elements.empty()) {
        problem = where + "property before any element";
        return false;
      }
      PlyProperty p;
      std::string t;
      in >> t;
      if (t == "list") {
        std::string ct, it;
        in >> ct >> it >> p.name;
        p.list = true;
        p.countType = plyType(ct);
        p.type = plyType(it);
        if (p.countType == PlyType::Invalid || p.type == PlyType::Invalid || plyIsFloat(p.countType))
          problem = where + "bad list types '" + ct + " " + it + "'";
      } else {
        in >> p.name;
        p.type = plyType(t);
        if (p.type == PlyType::Invalid) problem = where + "unknown type '" + t + "'";
      }
      if (p.name.empty() && problem.empty()) problem = where + "property without a name";
      h.elements.back().properties.push_back(p);
    } else if (kw == "end_header") {
      // e excludes the line end; step over whatever followed.
      const char* q = e;
      if (q < data + size && *q == '\r') ++q;
      if (q < data + size && *q == '\n') ++q;
      h.bodyOffset = size_t(q - data);
      done = true;
      return false;
    } else {
      problem = where + "unknown keyword '" + kw + "'";
    }
    return problem.empty();
  });
  if (!problem.empty()) ioFail(path, problem);
  if (!sawMagic) ioFail(path, "not a PLY file (no 'ply' magic)");
  if (!done) ioFail(path, "PLY header has no end_header (truncated or not a PLY file)");
  if (!sawFormat) ioFail(path, "PLY header has no format line");
  return h;
}

double readBinary(const unsigned char* p, PlyType t, bool swap) {
  unsigned char b[8];
  size_t n = plySize(t);
  for (size_t i = 0; i < n; ++i) b[i] = swap ? p[n - 1 - i] : p[i];
  switch (t) {
    case PlyType::Int8: { int8_t v; std::memcpy(&v, b, 1); return v; }
    case PlyType::UInt8: return b[0];
    case PlyType::Int16: { int16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::UInt16: { uint16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::Int32: { int32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::UInt32: { uint32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::Float32: { float v; std::memcpy(&v, b, 4); return v; }
    case PlyType::Float64: { double v; std::memcpy(&v, b, 8); return v; }
    default: return 0;
  }
}

// Checks the declared counts against the file size (before anything is allocated), then walks the
// whole body: every record complete, coordinates finite, face indices in range.
Expected scanPly(const std::string& path, const char* data, size_t size) {
  PlyHeader h = parsePlyHeader(path, data, size);
  const PlyElement* vertex = nullptr;
  const PlyElement* face = nullptr;
  for (const auto& el : h.elements) {
    if (el.name == "vertex" && !vertex) vertex = &el;
    if (el.name == "face" && !face) face = &el;
  }
  if (!vertex) ioFail(path, "PLY has no vertex element");
  int xyz[3] = {-1, -1, -1};
  for (size_t i = 0; i < vertex->properties.size(); ++i) {
    const auto& p = vertex->properties[i];
    for (int k = 0; k < 3; ++k)
      if (!p.list && p.name == std::string(1, char('x' + k))) xyz[k] = int(i);
  }
  if (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0) ioFail(path, "PLY vertex element lacks x, y or z");
  int faceList = -1;
  if (face)
    for (size_t i = 0; i < face->properties.size(); ++i)
      if (face->properties[i].list &&
          (face->properties[i].name == "vertex_indices" || face->properties[i].name == "vertex_index"))
        faceList = int(i);
  if (!face || face->count == 0) ioFail(path, "no faces (the PLY declares no face element or 0 faces)");
  if (faceList < 0) ioFail(path, "PLY face element has no vertex_indices list");

  // Smallest bytes each element can take: binary, the fixed parts; ASCII, one character and one
  // separator per value. A declared count that cannot fit is rejected before OpenMesh reserves it.
  const bool ascii = h.format == PlyFormat::Ascii;
  uint64_t remaining = size - h.bodyOffset;
  for (const auto& el : h.elements) {
    uint64_t minRecord = 0;
    for (const auto& p : el.properties)
      minRecord += ascii ? 2 : uint64_t(plySize(p.list ? p.countType : p.type));
    if (minRecord == 0) continue;
    if (el.count > remaining / minRecord)
      ioFail(path, "header declares " + std::to_string(el.count) + " " + el.name + " elements, which need at least " +
                       std::to_string(minRecord) + " bytes each, but only " + std::to_string(remaining) +
                       " bytes follow the header (truncated or corrupt header)");
    remaining -= el.count * minRecord;
  }
  if (vertex->count > kMaxVertices)
    ioFail(path, "header declares " + std::to_string(vertex->count) + " vertices (at most " +
                     std::to_string(kMaxVertices) + " are supported)");
  if (face->count > uint64_t(std::numeric_limits<int32_t>::max()))
    ioFail(path, "header declares " + std::to_string(face->count) + " faces (too many)");

  Expected ex;
  ex.vertices = int64_t(vertex->count);
  ex.faces = int64_t(face->count);
  ex.xyz.resize(3 * vertex->count);
  const int64_t nv = ex.vertices;

  const char* p = data + h.bodyOffset;
  const char* end = data + size;
  const bool swap = (h.format == PlyFormat::BinaryBE) != (__BYTE_ORDER__ == __ORDER_BIG_ENDIAN__);
  auto truncated = [&](const PlyElement& el, uint64_t r) {
    ioFail(path, "truncated: " + el.name + " " + std::to_string(r) + " of " + std::to_string(el.count) +
                     " is incomplete");
  };
  for (const auto& el : h.elements) {
    const bool isVertex = &el == vertex, isFace = &el == face;
    for (uint64_t r = 0; r < el.count; ++r) {
      for (size_t pi = 0; pi < el.properties.size(); ++pi) {
        const PlyProperty& prop = el.properties[pi];
        const int coord = isVertex ? (int(pi) == xyz[0] ? 0 : int(pi) == xyz[1] ? 1 : int(pi) == xyz[2] ? 2 : -1) : -1;
        const bool indices = isFace && int(pi) == faceList;
        if (ascii) {
          const char *tb, *te;
          // Every value must be a finite number of its type: OpenMesh's stream would otherwise fail
          // on it and silently fill the rest of the mesh with stale values. (Messages are built only
          // on failure: this loop runs once per value of the file.)
          auto value = [&](PlyType t, bool isCount) -> double {
            while (p < end && isSpace(*p)) ++p;
            if (p >= end) truncated(el, r);
            tb = p;
            while (p < end && !isSpace(*p)) ++p;
            te = p;
            auto what = [&]() {
              return isCount ? "list count of '" + prop.name + "'" : prop.list ? std::string("index") : "'" + prop.name + "'";
            };
            double v;
            if (plyIsFloat(t)) {
              if (!parseNumber(tb, te, v, t == PlyType::Float32))
                ioFail(path, el.name + " " + std::to_string(r) + ": cannot parse " + what() + " " + shown(tb, te));
              if (!std::isfinite(v)) {
                if (coord >= 0) ioFail(path, "vertex " + std::to_string(r) + " has a non-finite coordinate");
                ioFail(path, el.name + " " + std::to_string(r) + " has a non-finite " + what());
              }
            } else {
              long long iv;
              if (!parseInteger(tb, te, iv))
                ioFail(path, el.name + " " + std::to_string(r) + ": cannot parse " + what() + " " + shown(tb, te) +
                                 " as an integer");
              v = double(iv);
            }
            return v;
          };
          if (!prop.list) {
            double v = value(prop.type, false);
            if (coord >= 0) ex.xyz[3 * r + coord] = float(v);
          } else {
            double n = value(prop.countType, true);
            if (n < 0 || n > double(kMaxPolygonCorners))
              ioFail(path, el.name + " " + std::to_string(r) + " has a bad list count " + std::to_string(int64_t(n)));
            for (int64_t k = 0; k < int64_t(n); ++k) {
              double v = value(prop.type, false);
              if (indices && (v < 0 || v >= double(nv)))
                ioFail(path, "face " + std::to_string(r) + " references vertex " + std::to_string(int64_t(v)) +
                                 ", out of range (the file has " + std::to_string(nv) + " vertices)");
            }
          }
        } else {
          auto need = [&](size_t bytes) {
            if (size_t(end - p) < bytes) truncated(el, r);
          };
          const auto* u = reinterpret_cast<const unsigned char*>(p);
          if (!prop.list) {
            size_t s = plySize(prop.type);
            need(s);
            if (coord >= 0) {
              double v = readBinary(u, prop.type, swap);
              if (!std::isfinite(v)) ioFail(path, "vertex " + std::to_string(r) + " has a non-finite coordinate");
              ex.xyz[3 * r + coord] = float(v);
            }
            p += s;
          } else {
            size_t cs = plySize(prop.countType), s = plySize(prop.type);
            need(cs);
            double n = readBinary(u, prop.countType, swap);
            p += cs;
            if (n < 0 || n > double(kMaxPolygonCorners))
              ioFail(path, el.name + " " + std::to_string(r) + " has a bad list count " + std::to_string(int64_t(n)));
            need(size_t(n) * s);
            if (indices) {
              for (int64_t k = 0; k < int64_t(n); ++k) {
                double v = readBinary(reinterpret_cast<const unsigned char*>(p) + k * s, prop.type, swap);
                if (v < 0 || v >= double(nv))
                  ioFail(path, "face " + std::to_string(r) + " references vertex " + std::to_string(int64_t(v)) +
                                   ", out of range (the file has " + std::to_string(nv) + " vertices)");
              }
            }
            p += size_t(n) * s;
          }
        }
      }
    }
  }
  return ex;
}

// ---- OBJ, OFF, STL -------------------------------------------------------------------------------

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

// ---- the importer OpenMesh reads into --------------------------------------------------------------

// Records vertices and polygons exactly as the reader delivers them: no topology, so no face is
// refused and no vertex duplicated. Problems are recorded, not thrown, so no exception unwinds
// through OpenMesh's reader (whose singletons hold per-read state).
class SoupImporter : public OpenMesh::IO::BaseImporter {
public:
  std::vector<float> positions, normals, colors;
  std::vector<uint8_t> hasNormal, hasColor;
  std::vector<size_t> faceStart{0};
  std::vector<int32_t> corners;
  int64_t badFace = -1, badIndex = 0, badVertex = -1, badColor = -1;
  bool anyNormal = false, anyColor = false;

  OpenMesh::VertexHandle add_vertex(const OpenMesh::Vec3f& p) override {
    size_t i = n_vertices();
    for (int k = 0; k < 3; ++k) positions.push_back(p[k]);
    if (badVertex < 0 && !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) badVertex = int64_t(i);
    return OpenMesh::VertexHandle(int(i));
  }
  OpenMesh::VertexHandle add_vertex(const OpenMesh::Vec3d& p) override {
    return add_vertex(OpenMesh::Vec3f(float(p[0]), float(p[1]), float(p[2])));
  }
  OpenMesh::VertexHandle add_vertex() override { return add_vertex(OpenMesh::Vec3f(0, 0, 0)); }
  OpenMesh::HalfedgeHandle add_edge(OpenMesh::VertexHandle, OpenMesh::VertexHandle) override {
    return OpenMesh::HalfedgeHandle();
  }
  OpenMesh::FaceHandle add_face(const VHandles& vs) override {
    size_t f = n_faces();
    for (const auto& v : vs) {
      if (badFace < 0 && (v.idx() < 0 || size_t(v.idx()) >= n_vertices())) {
        badFace = int64_t(f);
        badIndex = v.idx();
      }
      corners.push_back(v.idx());
    }
    faceStart.push_back(corners.size());
    return OpenMesh::FaceHandle(int(f));
  }
  OpenMesh::FaceHandle add_face(OpenMesh::HalfedgeHandle) override { return OpenMesh::FaceHandle(); }
  void set_point(OpenMesh::VertexHandle v, const OpenMesh::Vec3f& p) override {
    if (!valid(v)) return;
    for (int k = 0; k < 3; ++k) positions[3 * size_t(v.idx()) + k] = p[k];
    if (badVertex < 0 && !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) badVertex = v.idx();
  }
  void set_normal(OpenMesh::VertexHandle v, const OpenMesh::Vec3f& n) override {
    if (!valid(v)) return;
    grow(normals, hasNormal);
    for (int k = 0; k < 3; ++k) normals[3 * size_t(v.idx()) + k] = n[k];
    hasNormal[size_t(v.idx())] = 1;
    anyNormal = true;
  }
  void set_normal(OpenMesh::VertexHandle v, const OpenMesh::Vec3d& n) override {
    set_normal(v, OpenMesh::Vec3f(float(n[0]), float(n[1]), float(n[2])));
  }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec3uc& c) override {
    setColor(v, c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f);
  }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec4uc& c) override {
    setColor(v, c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f);
  }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec3f& c) override { setColor(v, c[0], c[1], c[2]); }
  void set_color(OpenMesh::VertexHandle v, const OpenMesh::Vec4f& c) override { setColor(v, c[0], c[1], c[2]); }

  // Everything else (texture coordinates, face attributes, status, edges) is not used by the bake.
  void add_face_texcoords(OpenMesh::FaceHandle, OpenMesh::VertexHandle, const std::vector<OpenMesh::Vec2f>&) override {}
  void add_face_texcoords(OpenMesh::FaceHandle, OpenMesh::VertexHandle, const std::vector<OpenMesh::Vec3f>&) override {}
  void set_face_texindex(OpenMesh::FaceHandle, int) override {}
  void set_halfedge(OpenMesh::VertexHandle, OpenMesh::HalfedgeHandle) override {}
  void set_texcoord(OpenMesh::VertexHandle, const OpenMesh::Vec2f&) override {}
  void set_status(OpenMesh::VertexHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_next(OpenMesh::HalfedgeHandle, OpenMesh::HalfedgeHandle) override {}
  void set_face(OpenMesh::HalfedgeHandle, OpenMesh::FaceHandle) override {}
  void request_face_texcoords2D() override {}
  void set_texcoord(OpenMesh::HalfedgeHandle, const OpenMesh::Vec2f&) override {}
  void set_texcoord(OpenMesh::VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_texcoord(OpenMesh::HalfedgeHandle, const OpenMesh::Vec3f&) override {}
  void set_status(OpenMesh::HalfedgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec3f&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec4f&) override {}
  void set_status(OpenMesh::EdgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_normal(OpenMesh::FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_normal(OpenMesh::FaceHandle, const OpenMesh::Vec3d&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec4f&) override {}
  void set_status(OpenMesh::FaceHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void add_texture_information(int, std::string) override {}

  size_t n_vertices() const override { return positions.size() / 3; }
  size_t n_faces() const override { return faceStart.size() - 1; }
  size_t n_edges() const override { return 0; }

private:
  bool valid(OpenMesh::VertexHandle v) const { return v.idx() >= 0 && size_t(v.idx()) < n_vertices(); }
  void grow(std::vector<float>& values, std::vector<uint8_t>& has) const {
    if (has.size() < n_vertices()) {
      values.resize(3 * n_vertices(), 0.0f);
      has.resize(n_vertices(), 0);
    }
  }
  void setColor(OpenMesh::VertexHandle v, float r, float g, float b) {
    if (!valid(v)) return;
    grow(colors, hasColor);
    if (badColor < 0 && !(std::isfinite(r) && std::isfinite(g) && std::isfinite(b))) badColor = v.idx();
    float c[3] = {r, g, b};
    for (int k = 0; k < 3; ++k) colors[3 * size_t(v.idx()) + k] = std::min(1.0f, std::max(0.0f, c[k]));
    hasColor[size_t(v.idx())] = 1;
    anyColor = true;
  }
};

// ---- building the scene ----------------------------------------------------------------------------

Vec3 position(const SceneData& s, uint32_t v) {
  return {s.positions[3 * size_t(v)], s.positions[3 * size_t(v) + 1], s.positions[3 * size_t(v) + 2]};
}

// Fan-triangulates one polygon into s.triangles, dropping degenerate triangles (repeated index or
// zero area in double precision). A polygon with fewer than 3 corners counts as one degenerate
// triangle, so every face of the input shows up in inputTriangles.
template <class Index> void addPolygon(SceneData& s, const Index* idx, size_t n) {
  if (n < 3) {
    ++s.inputTriangles;
    ++s.degenerateTriangles;
    return;
  }
  for (size_t k = 1; k + 1 < n; ++k) {
    uint32_t a = uint32_t(idx[0]), b = uint32_t(idx[k]), c = uint32_t(idx[k + 1]);
    ++s.inputTriangles;
    if (a == b || b == c || a == c) {
      ++s.degenerateTriangles;
      continue;
    }
    Vec3 pa = position(s, a);
    if (!(length(cross(position(s, b) - pa, position(s, c) - pa)) > 0)) {
      ++s.degenerateTriangles;
      continue;
    }
    s.triangles.insert(s.triangles.end(), {a, b, c});
  }
}

void checkFinite(const SceneData& s, PPRTError code) {
  for (size_t v = 0; v < s.vertexCount(); ++v)
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(s.positions[3 * v + k]))
        fail(code, s.source + ": vertex " + std::to_string(v) + " has a non-finite coordinate");
}

// Normals after the triangles are final: area-weighted, then the file's where it has a usable one.
void finishNormals(SceneData& s, const float* fileNormals, const uint8_t* has) {
  computeNormals(s);
  computeSpatialOrder(s);
  s.fileNormals = false;
  if (!fileNormals) return;
  for (size_t v = 0; v < s.vertexCount(); ++v) {
    if (!s.referenced[v] || (has && !has[v])) continue;
    Vec3 n(fileNormals[3 * v], fileNormals[3 * v + 1], fileNormals[3 * v + 2]);
    double l = length(n);
    if (!(l > 0) || !std::isfinite(l)) continue;  // zero or broken: keep the recomputed one
    n = n / l;
    for (int k = 0; k < 3; ++k) s.normals[3 * v + k] = float(n[k]);
    s.fileNormals = true;
  }
}

void requireTriangles(const SceneData& s, PPRTError code) {
  if (s.triangles.empty())
    fail(code, s.source + ": all " + std::to_string(s.inputTriangles) + " triangles are degenerate (no usable faces)");
}

}  // namespace

// ---- public ------------------------------------------------------------------------------------

double SceneData::diagonal() const {
  const bool all = referenced.size() != vertexCount();
  double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  bool any = false;
  for (size_t v = 0; v < vertexCount(); ++v) {
    if (!all && !referenced[v]) continue;
    any = true;
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], double(positions[3 * v + k]));
      hi[k] = std::max(hi[k], double(positions[3 * v + k]));
    }
  }
  if (!any) return 0.0;
  return std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                   (hi[2] - lo[2]) * (hi[2] - lo[2]));
}

bool SceneData::greyAlbedo() const {
  for (size_t i = 0; i + 2 < albedo.size(); i += 3)
    if (albedo[i] != albedo[i + 1] || albedo[i] != albedo[i + 2]) return false;
  return true;
}

// Also refreshes referenced / unreferencedVertices from the triangles, so they always agree.
void computeSpatialOrder(SceneData& s) {
  const size_t nv = s.vertexCount();
  float lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  for (size_t v = 0; v < nv; ++v)
    for (int k = 0; k < 3; ++k) {
      const float p = s.positions[3 * v + k];
      lo[k] = v == 0 ? p : std::min(lo[k], p);
      hi[k] = v == 0 ? p : std::max(hi[k], p);
    }
  // 21 bits per axis, interleaved: a 63-bit Morton code; ties keep the input order.
  auto spread = [](uint64_t x) {
    x &= 0x1fffff;
    x = (x | x << 32) & 0x1f00000000ffffull;
    x = (x | x << 16) & 0x1f0000ff0000ffull;
    x = (x | x << 8) & 0x100f00f00f00f00full;
    x = (x | x << 4) & 0x10c30c30c30c30c3ull;
    x = (x | x << 2) & 0x1249249249249249ull;
    return x;
  };
  std::vector<std::pair<uint64_t, uint32_t>> keys(nv);
  for (size_t v = 0; v < nv; ++v) {
    uint64_t code = 0;
    for (int k = 0; k < 3; ++k) {
      const double extent = double(hi[k]) - double(lo[k]);
      const double t = extent > 0 ? (double(s.positions[3 * v + k]) - lo[k]) / extent : 0.0;
      code |= spread(uint64_t(std::min(1.0, std::max(0.0, t)) * 2097151.0)) << k;
    }
    keys[v] = {code, uint32_t(v)};
  }
  std::sort(keys.begin(), keys.end());
  s.spatialOrder.resize(nv);
  for (size_t i = 0; i < nv; ++i) s.spatialOrder[i] = keys[i].second;
}

void computeNormals(SceneData& s) {
  const size_t nv = s.vertexCount();
  std::vector<Vec3> sum(nv);
  std::vector<double> largest(nv, 0.0);  // the largest adjacent face, the fallback where faces cancel
  std::vector<Vec3> largestNormal(nv);
  s.referenced.assign(nv, 0);
  for (size_t t = 0; t < s.triangleCount(); ++t) {
    const uint32_t* tri = &s.triangles[3 * t];
    Vec3 pa = position(s, tri[0]);
    Vec3 c = cross(position(s, tri[1]) - pa, position(s, tri[2]) - pa);  // length = 2 * area
    double l = length(c);
    for (int k = 0; k < 3; ++k) {
      uint32_t v = tri[k];
      s.referenced[v] = 1;
      sum[v] += c;
      if (l > largest[v]) {
        largest[v] = l;
        largestNormal[v] = c / l;
      }
    }
  }
  s.normals.assign(3 * nv, 0.0f);
  s.unreferencedVertices = 0;
  for (size_t v = 0; v < nv; ++v) {
    if (!s.referenced[v]) {
      ++s.unreferencedVertices;
      continue;
    }
    double l = length(sum[v]);
    // "Undefined" includes a sum that is tiny against the faces it came from (near-cancelling).
    Vec3 n = l > 1e-12 * largest[v] && std::isfinite(l) ? sum[v] / l : largestNormal[v];
    for (int k = 0; k < 3; ++k) s.normals[3 * v + k] = float(n[k]);
  }
}

SceneData sceneFromArrays(const float* positions, size_t vertexCount, const uint32_t* triangles,
                          size_t triangleCount, const float* normals, const std::string& source) {
  const PPRTError code = PPRT_ERROR_INVALID_ARGUMENT;
  if (vertexCount == 0) fail(code, source + ": no vertices");
  if (triangleCount == 0) fail(code, source + ": no triangles");
  if (!positions) fail(code, source + ": positions is null");
  if (!triangles) fail(code, source + ": triangles is null");
  if (vertexCount > kMaxVertices) fail(code, source + ": too many vertices (" + std::to_string(vertexCount) + ")");
  SceneData s;
  s.source = source;
  s.positions.assign(positions, positions + 3 * vertexCount);
  checkFinite(s, code);
  for (size_t t = 0; t < triangleCount; ++t)
    for (int k = 0; k < 3; ++k)
      if (triangles[3 * t + k] >= vertexCount)
        fail(code, source + ": triangle " + std::to_string(t) + " references vertex " +
                       std::to_string(triangles[3 * t + k]) + ", out of range (" + std::to_string(vertexCount) +
                       " vertices)");
  s.triangles.reserve(3 * triangleCount);
  for (size_t t = 0; t < triangleCount; ++t) addPolygon(s, triangles + 3 * t, 3);
  requireTriangles(s, code);
  finishNormals(s, normals, nullptr);
  s.albedo.assign(3 * vertexCount, 0.8f);
  return s;
}

SceneData loadScene(const std::string& path) {
  std::string ext;
  size_t dot = path.find_last_of('.');
  size_t slash = path.find_last_of('/');
  if (dot != std::string::npos && (slash == std::string::npos || dot > slash)) ext = lower(path.substr(dot + 1));
  if (ext != "ply" && ext != "obj" && ext != "off" && ext != "stl")
    ioFail(path, ext.empty() ? "no file extension (expected .ply, .obj, .off or .stl)"
                             : "unknown extension '." + ext + "' (expected .ply, .obj, .off or .stl)");

  Expected ex;
  {
    MappedFile file(path);  // also the missing / unreadable / empty checks
    if (ext == "ply") ex = scanPly(path, file.data(), file.size());
    else if (ext == "obj") ex = scanObj(path, file.data(), file.size());
    else if (ext == "off") ex = scanOff(path, file.data(), file.size());
    else ex = scanStl(path, file.data(), file.size());
  }

  SoupImporter im;
  bool ok;
  {
    std::lock_guard<std::mutex> lock(gOpenMeshMutex);
    OpenMesh::IO::Options opt;
    opt += OpenMesh::IO::Options::VertexNormal;
    opt += OpenMesh::IO::Options::VertexColor;
    try {
      ok = OpenMesh::IO::IOManager().read(path, im, opt);
    } catch (const std::exception& e) {
      ioFail(path, std::string("OpenMesh failed: ") + e.what());
    }
  }
  if (!ok) ioFail(path, "parse failure (OpenMesh could not read the file)");

  // What OpenMesh delivered must be what the file holds.
  const int64_t nv = int64_t(im.n_vertices()), nf = int64_t(im.n_faces());
  if (ext == "stl" && ex.faces >= 0 && nf < ex.faces) {
    // OpenMesh's STL reader merges equal corners and drops the triangles left with a repeated
    // vertex (the scan has checked the file is complete): those are degenerate, not lost.
    ex.skippedFaces += ex.faces - nf;
    ex.extraDegenerate += ex.faces - nf;
    ex.faces = nf;
  }
  if (ex.vertices >= 0 && nv != ex.vertices)
    ioFail(path, "OpenMesh read " + std::to_string(nv) + " vertices but the file has " + std::to_string(ex.vertices));
  if (ex.faces >= 0 && nf != ex.faces)
    ioFail(path, "OpenMesh read " + std::to_string(nf) + " faces but the file has " + std::to_string(ex.faces));
  for (size_t i = 0; i < ex.xyz.size(); ++i) {
    float a = ex.xyz[i], b = im.positions[i];
    if (a != b && std::fabs(a - b) > 1e-6f * std::max(std::fabs(a), std::fabs(b)))
      ioFail(path, "OpenMesh changed vertex " + std::to_string(i / 3) + " (order or value differs from the file)");
  }
  if (nv == 0) ioFail(path, "no vertices");
  if (nf == 0)
    ioFail(path, ex.skippedFaces ? "all " + std::to_string(ex.skippedFaces) + " faces are degenerate (no usable faces)"
                                 : std::string("no faces"));
  if (nv > int64_t(kMaxVertices)) ioFail(path, "too many vertices (" + std::to_string(nv) + ")");
  if (im.badVertex >= 0) ioFail(path, "vertex " + std::to_string(im.badVertex) + " has a non-finite coordinate");
  if (im.badFace >= 0)
    ioFail(path, "face " + std::to_string(im.badFace) + " references vertex " + std::to_string(im.badIndex) +
                     ", out of range (the file has " + std::to_string(nv) + " vertices)");
  if (im.badColor >= 0) ioFail(path, "vertex " + std::to_string(im.badColor) + " has a non-finite colour");

  SceneData s;
  s.source = path;
  s.positions = std::move(im.positions);
  s.triangles.reserve(3 * size_t(nf));
  for (int64_t f = 0; f < nf; ++f)
    addPolygon(s, im.corners.data() + im.faceStart[size_t(f)], im.faceStart[size_t(f) + 1] - im.faceStart[size_t(f)]);
  s.inputTriangles += ex.extraDegenerate;
  s.degenerateTriangles += ex.extraDegenerate;
  requireTriangles(s, PPRT_ERROR_IO);
  im.hasNormal.resize(size_t(nv), 0);
  im.normals.resize(3 * size_t(nv), 0.0f);
  finishNormals(s, im.anyNormal ? im.normals.data() : nullptr, im.hasNormal.data());
  s.albedo.assign(3 * size_t(nv), 0.8f);
  if (im.anyColor) {
    im.hasColor.resize(size_t(nv), 0);
    for (size_t v = 0; v < size_t(nv); ++v)
      if (im.hasColor[v])
        for (int k = 0; k < 3; ++k) s.albedo[3 * v + k] = im.colors[3 * v + k];
    s.fileColors = true;
  }
  return s;
}

}  // namespace pprt
