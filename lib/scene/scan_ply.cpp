// The PLY pre-scan (detail/scan.h): the header parsed, the declared counts checked against the file
// size before anything is allocated, then every record of the body walked.
#include "scene/detail/scan.h"

#include <cmath>
#include <limits>
#include <sstream>

namespace pprt {
namespace detail {

namespace {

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

}  // namespace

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

} // namespace detail
} // namespace pprt
