// Loading environment maps (docs/design.md, "Environment maps"): "constant:R,G,B", OpenEXR (scanline or tiled, level 0),
// Radiance .hdr (decoded by stb_image after our own header and scanline checks), .pfm. Files are
// recognised by their magic number, not their extension. Layout: the caller's, else the file's
// envmap attribute, else the aspect ratio.
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <sys/stat.h>

#include <ImfArray.h>
#include <ImfRgbaFile.h>
#include <ImfStandardAttributes.h>
#include <stb/stb_image.h>

#include "envmap/envmap.h"
#include "envmap/layout.h"

namespace pprt {

namespace {

// Upper bound on texels (2^28: 3 GiB as float RGB): a header declaring more is taken as corrupt.
constexpr uint64_t kMaxTexels = uint64_t(1) << 28;

[[noreturn]] void ioError(const std::string& path, const std::string& what) { fail(PPRT_ERROR_IO, path + ": " + what); }

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

uint64_t fileSize(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) ioError(path, std::string("cannot open (") + std::strerror(errno) + ")");
  if (!S_ISREG(st.st_mode)) ioError(path, "not a regular file");
  return uint64_t(st.st_size);
}

std::vector<unsigned char> readAll(const std::string& path) {
  const uint64_t size = fileSize(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) ioError(path, std::string("cannot open (") + std::strerror(errno) + ")");
  std::vector<unsigned char> bytes(static_cast<size_t>(size));
  if (size && !in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(size))) ioError(path, "read failed");
  return bytes;
}

void checkDimensions(const std::string& path, int64_t w, int64_t h) {
  if (w <= 0 || h <= 0)
    ioError(path, "image has zero size (" + std::to_string(w) + "x" + std::to_string(h) + ")");
  if (uint64_t(w) > kMaxTexels || uint64_t(h) > kMaxTexels || uint64_t(w) * uint64_t(h) > kMaxTexels)
    ioError(path, "header declares " + std::to_string(w) + "x" + std::to_string(h) + " texels, more than this reader accepts (corrupt header?)");
}

EnvironmentMap parseConstant(const std::string& spec) {
  const std::string body = spec.substr(9);
  EnvironmentMap env;
  env.layout = EnvLayout::Constant;
  env.path = spec;
  const std::string usage = "\"" + spec + "\": expected constant:R,G,B with three finite non-negative numbers";
  const char* s = body.c_str();
  for (int c = 0; c < 3; ++c) {
    if (c > 0) {
      if (*s != ',') fail(PPRT_ERROR_INVALID_ARGUMENT, usage);
      ++s;
    }
    while (*s == ' ') ++s;
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s, &end);
    if (end == s || errno == ERANGE || !std::isfinite(v) || v < 0 || v > std::numeric_limits<float>::max())
      fail(PPRT_ERROR_INVALID_ARGUMENT, usage);
    env.constant[size_t(c)] = float(v);
    s = end;
    while (*s == ' ') ++s;
  }
  if (*s != '\0') fail(PPRT_ERROR_INVALID_ARGUMENT, usage);
  return env;
}

// ---- OpenEXR -------------------------------------------------------------------------------------

void loadExr(const std::string& path, EnvironmentMap& env, bool* isCube, bool* isLatLong) {
  const uint64_t size = fileSize(path);
  try {
    Imf::RgbaInputFile file(path.c_str());
    const Imath::Box2i dw = file.dataWindow();
    const int64_t w = int64_t(dw.max.x) - dw.min.x + 1, h = int64_t(dw.max.y) - dw.min.y + 1;
    checkDimensions(path, w, h);
    // Even a constant image compresses to more than a byte per 4096 texels in every OpenEXR
    // compression, so a header declaring more than that is corrupt: refuse before allocating.
    if (uint64_t(w) * uint64_t(h) > size * 4096)
      ioError(path, "header declares " + std::to_string(w) + "x" + std::to_string(h) + " texels but the file has only " +
                        std::to_string(size) + " bytes (corrupt or truncated)");
    if (Imf::hasEnvmap(file.header())) {
      *isLatLong = Imf::envmap(file.header()) == Imf::ENVMAP_LATLONG;
      *isCube = Imf::envmap(file.header()) == Imf::ENVMAP_CUBE;
    }
    Imf::Array2D<Imf::Rgba> px;
    px.resizeErase(long(h), long(w));
    file.setFrameBuffer(&px[0][0] - dw.min.x - int64_t(dw.min.y) * w, 1, size_t(w));
    // Level 0 of a tiled, mip-mapped file, like a scanline file's only level.
    file.readPixels(dw.min.y, dw.max.y);
    env.width = int(w);
    env.height = int(h);
    env.rgb.resize(size_t(w * h * 3));
    for (int64_t y = 0; y < h; ++y)
      for (int64_t x = 0; x < w; ++x) {
        const Imf::Rgba& p = px[long(y)][long(x)];
        float* o = &env.rgb[size_t(3 * (y * w + x))];
        o[0] = p.r;
        o[1] = p.g;
        o[2] = p.b;
      }
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    ioError(path, std::string("cannot read OpenEXR file: ") + e.what());
  }
}

// ---- Radiance .hdr ------------------------------------------------------------------------------

// stb_image reads only "-Y N +X M" and silently turns a truncated flat file into black texels, so
// the header is parsed and every scanline's structure walked here first; the resolution line is
// then rewritten to "-Y N +X M" (same length) and the image flipped back afterwards.
void loadHdr(const std::string& path, EnvironmentMap& env) {
  std::vector<unsigned char> bytes = readAll(path);
  size_t pos = 0;
  auto line = [&](std::string* out) {
    out->clear();
    while (pos < bytes.size() && bytes[pos] != '\n') out->push_back(char(bytes[pos++]));
    if (pos >= bytes.size()) return false;
    ++pos;
    return true;
  };
  std::string l;
  if (!line(&l) || (l != "#?RADIANCE" && l != "#?RGBE"))
    ioError(path, "not a Radiance HDR file (no #?RADIANCE signature)");
  double exposure = 1;
  bool rgbe = false;
  for (;;) {
    if (!line(&l)) ioError(path, "truncated Radiance header");
    if (l.empty()) break;
    if (l.rfind("FORMAT=", 0) == 0) {
      if (l != "FORMAT=32-bit_rle_rgbe") ioError(path, "unsupported Radiance format " + l.substr(7) + " (only 32-bit_rle_rgbe)");
      rgbe = true;
    } else if (l.rfind("EXPOSURE=", 0) == 0) {
      // Radiance: pixel values were multiplied by every EXPOSURE in the header.
      const double e = std::strtod(l.c_str() + 9, nullptr);
      if (!(e > 0) || !std::isfinite(e)) ioError(path, "bad " + l);
      exposure *= e;
    }
  }
  if (!rgbe) ioError(path, "no FORMAT=32-bit_rle_rgbe line in the Radiance header");
  const size_t resPos = pos;
  if (!line(&l)) ioError(path, "truncated Radiance header (no resolution line)");
  char s1 = 0, a1 = 0, s2 = 0, a2 = 0;
  long n1 = -1, n2 = -1;
  char extra = 0;
  if (std::sscanf(l.c_str(), "%c%c %ld %c%c %ld %c", &s1, &a1, &n1, &s2, &a2, &n2, &extra) != 6 ||
      (s1 != '-' && s1 != '+') || (s2 != '-' && s2 != '+') || a1 == a2 || (a1 != 'X' && a1 != 'Y') ||
      (a2 != 'X' && a2 != 'Y'))
    ioError(path, "bad Radiance resolution line \"" + l + "\"");
  if (a1 != 'Y') ioError(path, "Radiance resolution \"" + l + "\" (column-major) is not supported");
  const bool flipY = s1 == '+', flipX = s2 == '-';
  checkDimensions(path, n2, n1);
  const int64_t w = n2, h = n1;
  // Walk the scanlines: the flat layout needs 4 bytes a texel; the RLE one a 4-byte header and runs
  // per channel. stb_image decides by the first scanline, as here.
  {
    size_t p = pos;
    const size_t end = bytes.size();
    const bool rleWidth = w >= 8 && w < 32768;
    const bool rle = rleWidth && end - p >= 4 && bytes[p] == 2 && bytes[p + 1] == 2 && !(bytes[p + 2] & 0x80);
    const std::string trunc = "truncated or corrupt pixel data (" + std::to_string(w) + "x" + std::to_string(h) + " declared)";
    if (!rle) {
      if (uint64_t(end - p) < uint64_t(w) * uint64_t(h) * 4) ioError(path, trunc);
    } else {
      // A scanline takes at least 4 + 8 ceil(w / 127) bytes: refuse absurd sizes before walking.
      if (uint64_t(end - p) < uint64_t(h) * uint64_t(4 + 8 * ((w + 126) / 127))) ioError(path, trunc);
      for (int64_t y = 0; y < h; ++y) {
        if (end - p < 4 || bytes[p] != 2 || bytes[p + 1] != 2 || ((int64_t(bytes[p + 2]) << 8) | bytes[p + 3]) != w)
          ioError(path, "corrupt RLE scanline " + std::to_string(y) + " (" + trunc + ")");
        p += 4;
        for (int c = 0; c < 4; ++c) {
          for (int64_t x = 0; x < w;) {
            if (p >= end) ioError(path, trunc);
            int count = bytes[p++];
            if (count > 128) {
              count -= 128;
              if (p >= end) ioError(path, trunc);
              ++p;
            } else {
              if (uint64_t(end - p) < uint64_t(count)) ioError(path, trunc);
              p += size_t(count);
            }
            if (count == 0 || count > w - x) ioError(path, "corrupt RLE data in scanline " + std::to_string(y));
            x += count;
          }
        }
      }
    }
  }
  // "-Y N +X M" for stb_image: same length, so the pixel data does not move.
  bytes[resPos] = '-';
  bytes[resPos + l.find('X', 2) - 1] = '+';  // the second axis is X; its sign precedes it
  stbi_set_flip_vertically_on_load_thread(0);
  int iw = 0, ih = 0, comp = 0;
  float* data = stbi_loadf_from_memory(bytes.data(), int(std::min<size_t>(bytes.size(), size_t(INT32_MAX))), &iw, &ih, &comp, 3);
  if (!data) ioError(path, std::string("cannot decode Radiance HDR: ") + stbi_failure_reason());
  if (iw != w || ih != h) {
    stbi_image_free(data);
    ioError(path, "decoded size differs from the header");
  }
  env.width = int(w);
  env.height = int(h);
  env.rgb.resize(size_t(w * h * 3));
  const float inv = float(1.0 / exposure);
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x) {
      const int64_t sx = flipX ? w - 1 - x : x, sy = flipY ? h - 1 - y : y;
      for (int c = 0; c < 3; ++c)
        env.rgb[size_t(3 * (y * w + x) + c)] = data[3 * (sy * w + sx) + c] * (exposure == 1 ? 1.0f : inv);
    }
  stbi_image_free(data);
}

// ---- PFM ----------------------------------------------------------------------------------------

void loadPfm(const std::string& path, EnvironmentMap& env) {
  std::vector<unsigned char> bytes = readAll(path);
  size_t pos = 0;
  auto token = [&](const char* what) {
    while (pos < bytes.size() && std::isspace(bytes[pos])) ++pos;
    std::string t;
    while (pos < bytes.size() && !std::isspace(bytes[pos]) && t.size() < 64) t.push_back(char(bytes[pos++]));
    if (t.empty()) ioError(path, std::string("truncated PFM header (no ") + what + ")");
    return t;
  };
  if (bytes.size() < 3 || bytes[0] != 'P' || (bytes[1] != 'F' && bytes[1] != 'f') || !std::isspace(bytes[2]))
    ioError(path, "not a PFM file (magic is not PF or Pf)");
  const int channels = bytes[1] == 'F' ? 3 : 1;
  pos = 2;
  auto integer = [&](const char* what) {
    const std::string t = token(what);
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(t.c_str(), &end, 10);
    if (*end != '\0' || errno == ERANGE || v < 0) ioError(path, std::string("bad PFM ") + what + " \"" + t + "\"");
    return int64_t(v);
  };
  const int64_t w = integer("width"), h = integer("height");
  const std::string st = token("scale");
  char* end = nullptr;
  const double scale = std::strtod(st.c_str(), &end);
  if (*end != '\0' || !std::isfinite(scale) || scale == 0) ioError(path, "bad PFM scale \"" + st + "\"");
  // Exactly one whitespace character ends the header.
  if (pos >= bytes.size() || !std::isspace(bytes[pos])) ioError(path, "truncated PFM header");
  ++pos;
  if (w <= 0 || h <= 0) ioError(path, "image has zero size (" + std::to_string(w) + "x" + std::to_string(h) + ")");
  // In 128 bits: a corrupt header may declare anything.
  const unsigned __int128 need = (unsigned __int128)uint64_t(w) * uint64_t(h) * uint64_t(channels) * 4;
  if (need > bytes.size() - pos)
    ioError(path, "header declares " + std::to_string(w) + "x" + std::to_string(h) + " texels (" +
                      (need >> 64 ? std::string("over 2^64") : std::to_string(uint64_t(need))) +
                      " bytes) but the file holds " + std::to_string(bytes.size() - pos) + " (truncated or corrupt)");
  checkDimensions(path, w, h);
  const bool little = scale < 0;
  const uint16_t probe = 1;
  unsigned char hostLittle;
  std::memcpy(&hostLittle, &probe, 1);
  const bool swap = little != bool(hostLittle);
  env.width = int(w);
  env.height = int(h);
  env.rgb.resize(size_t(w * h * 3));
  // Rows are stored bottom to top.
  for (int64_t row = 0; row < h; ++row) {
    const int64_t y = h - 1 - row;
    for (int64_t x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        const int sc = channels == 3 ? c : 0;
        unsigned char b[4];
        std::memcpy(b, &bytes[pos + size_t(4 * ((row * w + x) * channels + sc))], 4);
        if (swap) {
          std::swap(b[0], b[3]);
          std::swap(b[1], b[2]);
        }
        float v;
        std::memcpy(&v, b, 4);
        env.rgb[size_t(3 * (y * w + x) + c)] = v;
      }
  }
}

// ---- layout and texel checks --------------------------------------------------------------------

EnvLayout layoutFromAspect(const std::string& path, int w, int h) {
  if (w == 2 * h) return EnvLayout::LatLong;
  if (h == 6 * w) return EnvLayout::Cube;
  if (4 * w == 3 * h) return EnvLayout::Cross;
  if (w == h) return EnvLayout::Probe;
  fail(PPRT_ERROR_INVALID_ARGUMENT, path + ": cannot tell the layout of a " + std::to_string(w) + "x" + std::to_string(h) +
                                        " image (2:1 lat-long, 1:6 cube, 3:4 cross, 1:1 probe); name one");
}

void checkTexels(EnvironmentMap& env, bool clamp) {
  envmap_detail::Geometry g(env);
  float maxFinite = 0;
  bool anyInf = false;
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      if (!g.texelUsed(x, y)) continue;
      float* t = &env.rgb[3 * (size_t(y) * size_t(env.width) + size_t(x))];
      for (int c = 0; c < 3; ++c) {
        const float v = t[c];
        if (std::isfinite(v) && v >= 0) {
          maxFinite = std::max(maxFinite, v);
          continue;
        }
        if (!clamp) {
          std::ostringstream m;
          m << "texel (" << x << ", " << y << ") is ";
          if (std::isnan(v)) m << "NaN";
          else if (std::isinf(v)) m << (v > 0 ? "+Inf" : "-Inf");
          else m << "negative (" << v << ")";
          ioError(env.path, m.str());
        }
        if (v == std::numeric_limits<float>::infinity()) anyInf = true;
        else t[c] = 0;
      }
    }
  if (anyInf)
    for (float& v : env.rgb)
      if (v == std::numeric_limits<float>::infinity()) v = maxFinite;
}

} // namespace

const char* envLayoutName(EnvLayout layout) {
  switch (layout) {
    case EnvLayout::Constant: return "constant";
    case EnvLayout::LatLong: return "latlong";
    case EnvLayout::Cube: return "cube";
    case EnvLayout::Cross: return "cross";
    case EnvLayout::Probe: return "probe";
  }
  return "unknown";
}

bool parseEnvLayout(const std::string& name, EnvLayout* layout) {
  const std::string n = lower(name);
  if (n == "auto" || n.empty()) return false;
  if (n == "constant") *layout = EnvLayout::Constant;
  else if (n == "latlong" || n == "lat-long" || n == "equirect" || n == "equirectangular") *layout = EnvLayout::LatLong;
  else if (n == "cube" || n == "cubemap") *layout = EnvLayout::Cube;
  else if (n == "cross" || n == "vcross" || n == "vertical-cross") *layout = EnvLayout::Cross;
  else if (n == "probe" || n == "angular" || n == "lightprobe") *layout = EnvLayout::Probe;
  else
    fail(PPRT_ERROR_INVALID_ARGUMENT,
         "unknown environment layout \"" + name + "\" (auto, latlong, cube, cross, probe, constant)");
  return true;
}

EnvironmentMap loadEnvironment(const std::string& spec, const std::string& layout) {
  return loadEnvironment(spec, layout, false);
}

EnvironmentMap loadEnvironment(const std::string& spec, const std::string& layoutName, bool clampInvalid) {
  EnvLayout chosen = EnvLayout::Constant;
  const bool given = parseEnvLayout(layoutName, &chosen);
  if (lower(spec.substr(0, 9)) == "constant:") {
    if (given && chosen != EnvLayout::Constant)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "\"" + spec + "\" is a constant environment; layout " + layoutName + " does not apply");
    return parseConstant(spec);
  }
  if (lower(spec) == "sky" || lower(spec) == "sky:default") {
    if (given && chosen != EnvLayout::LatLong)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "the embedded sky is a lat-long map; layout " + layoutName + " does not apply");
    return defaultSky();
  }
  if (given && chosen == EnvLayout::Constant)
    fail(PPRT_ERROR_INVALID_ARGUMENT, spec + ": layout constant needs a \"constant:R,G,B\" spec, not a file");
  if (spec.empty()) fail(PPRT_ERROR_INVALID_ARGUMENT, "empty environment spec (a file or constant:R,G,B)");

  EnvironmentMap env;
  env.path = spec;
  unsigned char magic[4] = {0, 0, 0, 0};
  {
    if (fileSize(spec) == 0) ioError(spec, "empty file");
    std::ifstream in(spec, std::ios::binary);
    if (!in) ioError(spec, std::string("cannot open (") + std::strerror(errno) + ")");
    in.read(reinterpret_cast<char*>(magic), 4);
  }
  bool exrCube = false, exrLatLong = false;
  if (magic[0] == 0x76 && magic[1] == 0x2f && magic[2] == 0x31 && magic[3] == 0x01) {
    loadExr(spec, env, &exrCube, &exrLatLong);
  } else if (magic[0] == '#' && magic[1] == '?') {
    loadHdr(spec, env);
  } else if (magic[0] == 'P' && (magic[1] == 'F' || magic[1] == 'f')) {
    loadPfm(spec, env);
  } else {
    ioError(spec, "not a supported image (expected OpenEXR, Radiance .hdr or .pfm; the magic number matches none)");
  }
  if (given) env.layout = chosen;
  else if (exrCube) env.layout = EnvLayout::Cube;
  else if (exrLatLong) env.layout = EnvLayout::LatLong;
  else env.layout = layoutFromAspect(spec, env.width, env.height);
  try {
    envmap_detail::Geometry check(env);  // the size fits the layout
  } catch (const Error& e) {
    fail(e.code(), spec + ": " + e.what());
  }
  checkTexels(env, clampInvalid);
  return env;
}

} // namespace pprt
