// pprtServeView: a progressive bake on its own thread, and an HTTP server (cpp-httplib, its thread
// pool) bound to 127.0.0.1 that serves the embedded page, three.js and a small JSON + binary API:
//   GET /                         the page (lib/view/page, embedded at build time)
//   GET /view.js, /view.css       its script and style
//   GET /three.min.js, /OrbitControls.js   from Debian's libjs-three
//   GET /api/state                JSON: levels published (cells, time, rays), the bake's progress, envs
//   GET /api/mesh                 binary: "PPRTMESH", uint32 vertices, uint32 triangles, float32
//                                 positions[3V], float32 normals[3V], uint32 triangles[3T] (little endian)
//   GET /api/radiance?level=R&env=K&rotate=DEG   float32 RGB[3V], relit on the OpenCL device
//                                 (pprtRelightArray) from the transport kept for level R under
//                                 light K turned by DEG about +Y (turnedLight below);
//                                 headers X-PPRT-Relight-Ms (all of it), X-PPRT-Light-Ms (the turn)
//   GET /api/envmap?env=K         "PPRTENVM", uint32 width, uint32 height, float32 RGB[3 W H]: a lat-long
//                                 preview (OpenEXR's LatLongMap) of the map's cell means at the fine level
// Anything malformed is a 4xx with {"error": "..."}; handlers never let an exception escape.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "pprt/pprt_view.h"
#include "view_common.h"

namespace pprt_view {

const char* embeddedPageFile(const std::string& name);  // generated from lib/view/page

namespace {

// The calling thread's first error since its last pprtGetViewError, as pprtGetDeviceError keeps them.
struct PendingError {
  PPRTError code = PPRT_ERROR_NONE;
  std::string message, taken;  // taken: the text handed out by the last query, valid until the next
};
thread_local PendingError tError;

struct Failure : std::runtime_error {
  PPRTError code;
  Failure(PPRTError c, const std::string& m) : std::runtime_error(m), code(c) {}
};

void check(PPRTError e, PPRTDevice dev) {
  if (e != PPRT_ERROR_NONE) throw Failure(e, deviceMessage(dev));
}

// A client error: answered with this status and {"error": message}.
struct BadRequest : std::runtime_error {
  int status;
  BadRequest(int s, const std::string& m) : std::runtime_error(m), status(s) {}
};

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// "T.pprt" + 3 -> "T.L3.pprt", as `pprt bake --progressive` names its level files.
std::string levelPath(const std::string& path, int level) {
  const size_t slash = path.find_last_of('/'), dot = path.find_last_of('.');
  const std::string tag = ".L" + std::to_string(level);
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return path + tag;
  return path.substr(0, dot) + tag + path.substr(dot);
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {};
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// ---- cell geometry ------------------------------------------------------------------------------
// The direction cells of docs/design.md "Direction cells" (OpenEXR cube faces, 2^r x 2^r squares per
// face in Morton order), as far as the viewer needs them: which cell holds a direction, and each
// cell's centre and solid angle. pprt.h has no call for these; this mirrors lib/sphere/cells.cpp.
uint32_t spread(uint32_t x) {
  x &= 0xffff;
  x = (x | (x << 8)) & 0x00ff00ff;
  x = (x | (x << 4)) & 0x0f0f0f0f;
  x = (x | (x << 2)) & 0x33333333;
  x = (x | (x << 1)) & 0x55555555;
  return x;
}
uint32_t compact(uint32_t x) {
  x &= 0x55555555;
  x = (x | (x >> 1)) & 0x33333333;
  x = (x | (x >> 2)) & 0x0f0f0f0f;
  x = (x | (x >> 4)) & 0x00ff00ff;
  x = (x | (x >> 8)) & 0x0000ffff;
  return x;
}
uint32_t faceCell(double a, uint32_t n) {
  double f = std::floor((a + 1.0) * 0.5 * double(n));
  if (!(f >= 0)) f = 0;
  if (f > double(n - 1)) f = double(n - 1);
  return uint32_t(f);
}
int64_t directionToCell(int level, double x, double y, double z) {
  const double ax = std::fabs(x), ay = std::fabs(y), az = std::fabs(z);
  int face;
  double a, b;
  if (ax >= ay && ax >= az) {
    face = x > 0 ? 0 : 1;
    a = (x > 0 ? z : -z) / ax;
    b = -y / ax;
  } else if (ay >= az) {
    face = y > 0 ? 2 : 3;
    a = x / ay;
    b = (y > 0 ? -z : z) / ay;
  } else {
    face = z > 0 ? 4 : 5;
    a = (z > 0 ? -x : x) / az;
    b = -y / az;
  }
  const uint32_t n = 1u << level;
  return int64_t(face) * n * n + (spread(faceCell(a, n)) | (spread(faceCell(b, n)) << 1));
}
void faceDirection(int face, double a, double b, double* d) {
  const double v[6][3] = {{1, -b, a}, {-1, -b, -a}, {a, 1, -b}, {a, -1, b}, {-a, -b, 1}, {a, -b, -1}};
  const double l = std::sqrt(v[face][0] * v[face][0] + v[face][1] * v[face][1] + v[face][2] * v[face][2]);
  for (int i = 0; i < 3; ++i) d[i] = v[face][i] / l;
}

// Centres (unit, 3 per cell) and solid angles of one level's cells.
struct CellTable {
  int level = 0;
  std::vector<double> centre, omega;
};
CellTable cellTable(int level) {
  CellTable t;
  t.level = level;
  const uint32_t n = 1u << level;
  const int64_t count = int64_t(6) * n * n;
  t.centre.resize(size_t(3 * count));
  t.omega.resize(size_t(count));
  // Solid angle of the face rectangle [0, a] x [0, b] seen from the cube's centre (signed).
  auto S = [](double a, double b) { return std::atan(a * b / std::sqrt(1.0 + a * a + b * b)); };
  for (int64_t c = 0; c < count; ++c) {
    const int face = int(c / (int64_t(n) * n));
    const uint32_t m = uint32_t(c % (int64_t(n) * n)), iu = compact(m), iv = compact(m >> 1);
    const double a0 = -1 + 2.0 * iu / n, a1 = -1 + 2.0 * (iu + 1) / n, b0 = -1 + 2.0 * iv / n, b1 = -1 + 2.0 * (iv + 1) / n;
    faceDirection(face, 0.5 * (a0 + a1), 0.5 * (b0 + b1), &t.centre[size_t(3 * c)]);
    t.omega[size_t(c)] = S(a1, b1) - S(a0, b1) - S(a1, b0) + S(a0, b0);
  }
  return t;
}
// Cached per level (built on first use, kept for the process: a few MB at most).
const CellTable& cells(int level) {
  static std::mutex m;
  static std::map<int, std::unique_ptr<CellTable>> tables;
  std::lock_guard<std::mutex> g(m);
  auto& t = tables[level];
  if (!t) t = std::make_unique<CellTable>(cellTable(level));
  return *t;
}

constexpr int kPreviewWidth = 256, kPreviewHeight = 128;

struct Env {
  PPRTEnvironment env = nullptr;  // retained, never changed
  std::string name;
  std::vector<float> fine;  // its projection at the fine level (rotation 0)
  std::string preview;      // the /api/envmap body
};

struct LevelRecord {
  PPRTTransport transport = nullptr;  // retained
  PPRTLevelInfo info{};
};

struct State {
  PPRTDevice device = nullptr;
  std::vector<std::unique_ptr<Env>> envs;
  std::string three, orbit;
  std::string output;
  int targetLevel = 4;
  int fineLevel = 6;  // level of the environments' projections the lights are turned from
  Clock::time_point start = Clock::now();

  std::mutex mutex;  // guards everything below
  std::vector<LevelRecord> levels;
  std::string mesh;  // /api/mesh body, made from level 0's transport
  int64_t vertices = 0, triangles = 0;
  std::string stage;
  int stageLevel = -1;
  double done = 0, total = 0;
  bool running = true;
  std::string bakeError;
  double bakeMs = 0;
  // Cell radiance per (env, level, rotation in 1/100 degree), so a repeated light costs no projection.
  std::map<std::tuple<size_t, int, long long>, std::shared_ptr<const std::vector<float>>> lights;

  std::atomic<bool> stopping{false};
  PPRTBake bake = nullptr;

  ~State() {
    for (auto& l : levels) pprtReleaseTransport(l.transport);
    for (auto& e : envs)
      if (e->env) pprtReleaseEnvironment(e->env);
  }
};

// ---- bake -------------------------------------------------------------------------------------

int onProgress(void* user, int level, const char* stage, double done, double total) {
  auto* s = static_cast<State*>(user);
  std::lock_guard<std::mutex> g(s->mutex);
  s->stage = stage;
  s->stageLevel = level;
  s->done = done;
  s->total = total;
  return s->stopping ? 0 : 1;
}

std::string meshBody(PPRTTransport t, PPRTDevice dev, int64_t* nv, int64_t* nt) {
  check(pprtGetTransportInt(t, "vertices", nv), dev);
  check(pprtGetTransportInt(t, "triangles", nt), dev);
  std::vector<float> pos(size_t(3 * *nv)), nrm(pos.size());
  std::vector<uint32_t> tri(size_t(3 * *nt));
  check(pprtGetTransportFloats(t, "positions", pos.data(), pos.size()), dev);
  check(pprtGetTransportFloats(t, "normals", nrm.data(), nrm.size()), dev);
  check(pprtGetTransportTriangles(t, tri.data(), tri.size()), dev);
  std::string body = "PPRTMESH";
  const uint32_t counts[2] = {uint32_t(*nv), uint32_t(*nt)};
  body.append(reinterpret_cast<const char*>(counts), sizeof counts);
  body.append(reinterpret_cast<const char*>(pos.data()), pos.size() * 4);
  body.append(reinterpret_cast<const char*>(nrm.data()), nrm.size() * 4);
  body.append(reinterpret_cast<const char*>(tri.data()), tri.size() * 4);
  return body;
}

int onLevel(void* user, PPRTTransport t, const PPRTLevelInfo* info) {
  auto* s = static_cast<State*>(user);
  try {
    if (!s->output.empty()) check(pprtSaveTransport(t, levelPath(s->output, info->level).c_str()), s->device);
    std::string mesh;
    int64_t nv = 0, nt = 0;
    {
      std::lock_guard<std::mutex> g(s->mutex);
      if (s->mesh.empty()) {
        mesh = meshBody(t, s->device, &nv, &nt);
        s->mesh = std::move(mesh);
        s->vertices = nv;
        s->triangles = nt;
      }
      check(pprtRetainTransport(t), s->device);
      s->levels.push_back({t, *info});
    }
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> g(s->mutex);
    s->bakeError = e.what();
    return 0;  // no exception may cross back into the library
  }
  return s->stopping ? 0 : 1;
}

void runBake(State* s) {
  PPRTTransport last = nullptr;
  const Clock::time_point t0 = Clock::now();
  const PPRTError e = pprtExecuteBake(s->bake, &last);
  std::string error;
  if (e == PPRT_ERROR_NONE && !s->output.empty()) {
    // The whole bake under OUTPUT too, with its report, as `pprt bake --progressive -o OUTPUT` leaves it.
    if (pprtSaveTransport(last, s->output.c_str()) != PPRT_ERROR_NONE) error = deviceMessage(s->device);
  } else if (e != PPRT_ERROR_NONE && !(e == PPRT_ERROR_CANCELLED && s->stopping)) {
    error = std::string(pprtGetErrorString(e)) + ": " + deviceMessage(s->device);
  }
  if (last) pprtReleaseTransport(last);
  std::lock_guard<std::mutex> g(s->mutex);
  s->running = false;
  s->bakeMs = msSince(t0);
  if (s->bakeError.empty()) s->bakeError = error;
}

// ---- lights -------------------------------------------------------------------------------------

// The cell radiance of env turned by rotate degrees about +Y, at a level, from the map's projection
// at a finer level: each fine cell's mean lands in the coarse cell holding its turned centre,
// weighted by its solid angle. Unturned this is the exact projection (fine cells nest in coarse
// ones, as pprtProjectEnvironment's levels do); turned, cell edges are off by up to a fine cell.
// Re-projecting the map (commit + pprtProjectEnvironment) for every angle would cost a pass over
// every pixel of the map per input, far more than re-binning the fine cells.
std::vector<float> turnedLight(const Env& env, int fineLevel, int level, double rotate) {
  const CellTable& f = cells(fineLevel);
  const int64_t count = int64_t(6) << (2 * level);
  std::vector<double> sum(size_t(3 * count), 0.0), weight(size_t(count), 0.0);
  const double th = rotate * M_PI / 180, c = std::cos(th), sn = std::sin(th);  // +90 takes +Z to +X
  for (size_t i = 0; i < f.omega.size(); ++i) {
    const double* d = &f.centre[3 * i];
    const int64_t k = directionToCell(level, c * d[0] + sn * d[2], d[1], -sn * d[0] + c * d[2]);
    for (int ch = 0; ch < 3; ++ch) sum[size_t(3 * k + ch)] += f.omega[i] * env.fine[3 * i + size_t(ch)];
    weight[size_t(k)] += f.omega[i];
  }
  const CellTable& coarse = cells(level);
  std::vector<float> out(size_t(3 * count));
  for (int64_t k = 0; k < count; ++k) {
    if (weight[size_t(k)] > 0) {
      for (int ch = 0; ch < 3; ++ch) out[size_t(3 * k + ch)] = float(sum[size_t(3 * k + ch)] / weight[size_t(k)]);
    } else {
      // A coarse cell no fine centre fell in (level == fine level): the fine cell at its centre, turned back.
      const double* d = &coarse.centre[size_t(3 * k)];
      const int64_t j = directionToCell(fineLevel, c * d[0] - sn * d[2], d[1], sn * d[0] + c * d[2]);
      for (int ch = 0; ch < 3; ++ch) out[size_t(3 * k + ch)] = env.fine[size_t(3 * j + ch)];
    }
  }
  return out;
}

std::shared_ptr<const std::vector<float>> light(State* s, size_t envIndex, int level, double rotate) {
  const auto key = std::make_tuple(envIndex, level, std::llround(rotate * 100.0));
  {
    std::lock_guard<std::mutex> g(s->mutex);
    auto it = s->lights.find(key);
    if (it != s->lights.end()) return it->second;
  }
  auto rgb = std::make_shared<const std::vector<float>>(turnedLight(*s->envs[envIndex], s->fineLevel, level, rotate));
  std::lock_guard<std::mutex> g(s->mutex);
  if (s->lights.size() > 1024) s->lights.clear();  // a bound; a turning light revisits few angles
  s->lights[key] = rgb;
  return rgb;
}

// The fine projection, and the lat-long preview (OpenEXR's LatLongMap::direction per pixel) from it.
void prepareEnv(Env& env, int fineLevel, PPRTDevice dev) {
  env.fine.resize(size_t(3 * (int64_t(6) << (2 * fineLevel))));
  check(pprtProjectEnvironment(env.env, fineLevel, env.fine.data(), env.fine.size()), dev);
  std::vector<float> img(size_t(3 * kPreviewWidth * kPreviewHeight));
  for (int y = 0; y < kPreviewHeight; ++y) {
    const double lat = -M_PI * (double(y) / (kPreviewHeight - 1) - 0.5);
    for (int x = 0; x < kPreviewWidth; ++x) {
      const double lon = -2 * M_PI * (double(x) / (kPreviewWidth - 1) - 0.5);
      const int64_t c = directionToCell(fineLevel, std::sin(lon) * std::cos(lat), std::sin(lat), std::cos(lon) * std::cos(lat));
      std::copy_n(&env.fine[size_t(3 * c)], 3, &img[size_t(3 * (y * kPreviewWidth + x))]);
    }
  }
  std::string body = "PPRTENVM";
  const uint32_t size[2] = {uint32_t(kPreviewWidth), uint32_t(kPreviewHeight)};
  body.append(reinterpret_cast<const char*>(size), sizeof size);
  body.append(reinterpret_cast<const char*>(img.data()), img.size() * 4);
  env.preview = std::move(body);
}

// ---- requests -----------------------------------------------------------------------------------

void allowOnly(const httplib::Request& req, std::initializer_list<const char*> names) {
  for (const auto& p : req.params) {
    bool known = false;
    for (const char* n : names) known = known || p.first == n;
    if (!known) throw BadRequest(400, "unknown parameter '" + p.first + "'");
    if (req.get_param_value_count(p.first) > 1) throw BadRequest(400, "parameter '" + p.first + "' given twice");
  }
}

const std::string& param(const httplib::Request& req, const char* name) {
  auto it = req.params.find(name);
  if (it == req.params.end()) throw BadRequest(400, std::string("missing parameter '") + name + "'");
  return it->second;
}

long long intParam(const httplib::Request& req, const char* name, long long lo, long long hi) {
  const std::string& v = param(req, name);
  char* end = nullptr;
  errno = 0;
  const long long x = v.empty() ? 0 : std::strtoll(v.c_str(), &end, 10);
  if (v.empty() || *end || errno) throw BadRequest(400, std::string(name) + " '" + v + "' is not an integer");
  if (x < lo || x > hi)
    throw BadRequest(400, std::string(name) + " " + v + " is out of range " + std::to_string(lo) + ".." + std::to_string(hi));
  return x;
}

double floatParam(const httplib::Request& req, const char* name, double lo, double hi) {
  const std::string& v = param(req, name);
  char* end = nullptr;
  const double x = v.empty() ? 0 : std::strtod(v.c_str(), &end);
  if (v.empty() || *end || !std::isfinite(x)) throw BadRequest(400, std::string(name) + " '" + v + "' is not a finite number");
  if (x < lo || x > hi) throw BadRequest(400, std::string(name) + " " + v + " is out of range");
  return x;
}

void jsonError(httplib::Response& res, int status, const std::string& message) {
  res.status = status;
  res.set_content(nlohmann::json{{"error", message}}.dump(), "application/json");
}

// Wraps a handler: client errors become their 4xx, anything else a 500; nothing escapes.
template <typename F>
httplib::Server::Handler guarded(F f) {
  return [f](const httplib::Request& req, httplib::Response& res) {
    try {
      res.set_header("Cache-Control", "no-store");
      f(req, res);
    } catch (const BadRequest& e) {
      jsonError(res, e.status, e.what());
    } catch (const std::exception& e) {
      jsonError(res, 500, e.what());
    } catch (...) {
      jsonError(res, 500, "unknown error");
    }
  };
}

nlohmann::json stateJson(State* s) {
  std::lock_guard<std::mutex> g(s->mutex);
  nlohmann::json levels = nlohmann::json::array();
  for (const auto& l : s->levels)
    levels.push_back({{"level", l.info.level},
                      {"cells", l.info.cells},
                      {"bounces", l.info.bounces},
                      {"rays_traced", l.info.raysTraced},
                      {"rays_reused", l.info.raysReused},
                      {"published_ms", l.info.publishedMs}});
  nlohmann::json envs = nlohmann::json::array();
  for (const auto& e : s->envs) envs.push_back({{"name", e->name}});
  PPRTBakeProgress live{};
  pprtGetBakeProgress(s->bake, &live);
  return {{"levels", levels},
          {"target_level", s->targetLevel},
          {"vertices", s->vertices},
          {"triangles", s->triangles},
          {"envs", envs},
          {"bake",
           {{"running", s->running},
            {"stage", s->stage},
            {"level", s->stageLevel},
            {"done", s->done},
            {"total", s->total},
            {"rays_traced", live.raysTraced},
            {"bounce", live.bounce},
            {"bounce_cap", live.bounceCap},
            {"elapsed_ms", s->running ? msSince(s->start) : s->bakeMs},
            {"error", s->bakeError}}}};
}

void routes(httplib::Server& svr, State* s) {
  auto page = [](const char* name, const char* type) {
    return guarded([name, type](const httplib::Request& req, httplib::Response& res) {
      allowOnly(req, {});
      const char* body = embeddedPageFile(name);
      if (!body) throw std::runtime_error(std::string("page file ") + name + " was not embedded");
      res.set_content(body, type);
    });
  };
  svr.Get("/", page("index.html", "text/html; charset=utf-8"));
  svr.Get("/view.js", page("view.js", "text/javascript"));
  svr.Get("/view.css", page("view.css", "text/css"));
  svr.Get("/three.min.js", guarded([s](const httplib::Request&, httplib::Response& res) {
            res.set_content(s->three, "text/javascript");
          }));
  svr.Get("/OrbitControls.js", guarded([s](const httplib::Request&, httplib::Response& res) {
            res.set_content(s->orbit, "text/javascript");
          }));
  svr.Get("/api/state", guarded([s](const httplib::Request& req, httplib::Response& res) {
            allowOnly(req, {});
            res.set_content(stateJson(s).dump(), "application/json");
          }));
  svr.Get("/api/mesh", guarded([s](const httplib::Request& req, httplib::Response& res) {
            allowOnly(req, {});
            std::lock_guard<std::mutex> g(s->mutex);
            if (s->mesh.empty()) throw BadRequest(404, "no level published yet");
            res.set_content(s->mesh, "application/octet-stream");
          }));
  svr.Get("/api/envmap", guarded([s](const httplib::Request& req, httplib::Response& res) {
            allowOnly(req, {"env"});
            const size_t k = size_t(intParam(req, "env", 0, (long long)s->envs.size() - 1));
            res.set_content(s->envs[k]->preview, "application/octet-stream");
          }));
  svr.Get("/api/radiance", guarded([s](const httplib::Request& req, httplib::Response& res) {
            allowOnly(req, {"level", "env", "rotate"});
            const int level = int(intParam(req, "level", 0, 7));
            const size_t k = size_t(intParam(req, "env", 0, (long long)s->envs.size() - 1));
            const double rotate = floatParam(req, "rotate", -3600, 3600);
            PPRTTransport t = nullptr;
            {
              std::lock_guard<std::mutex> g(s->mutex);
              for (const auto& l : s->levels)
                if (l.info.level == level) t = l.transport;
              if (!t) throw BadRequest(404, "level " + std::to_string(level) + " is not published (yet)");
            }
            // Published transports stay until the server ends, so t outlives this request.
            const Clock::time_point t0 = Clock::now();
            auto L = light(s, k, level, rotate);
            const double lightMs = msSince(t0);
            int64_t nv = 0;
            check(pprtGetTransportInt(t, "vertices", &nv), s->device);
            std::string body(size_t(12 * nv), '\0');
            check(pprtRelightArray(t, L->data(), L->size(), reinterpret_cast<float*>(&body[0]), size_t(3 * nv)),
                  s->device);
            char ms[64];
            std::snprintf(ms, sizeof ms, "%.3f", msSince(t0));
            res.set_header("X-PPRT-Relight-Ms", ms);
            std::snprintf(ms, sizeof ms, "%.3f", lightMs);
            res.set_header("X-PPRT-Light-Ms", ms);
            res.set_content(std::move(body), "application/octet-stream");
          }));
  svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (res.body.empty()) {
      const int status = res.status;
      jsonError(res, status, status == 404 ? "no such resource: " + req.path : "bad request");
    }
  });
}

void serve(PPRTDevice device, PPRTScene scene, const PPRTViewOptions& o) {
  if (!device) throw Failure(PPRT_ERROR_INVALID_ARGUMENT, "device is NULL");
  if (!scene) throw Failure(PPRT_ERROR_INVALID_ARGUMENT, "scene is NULL");
  if (o.level < 0 || o.level > 7) throw Failure(PPRT_ERROR_INVALID_ARGUMENT, "level " + std::to_string(o.level) + " is not in 0..7");
  if (o.bounces < 0) throw Failure(PPRT_ERROR_INVALID_ARGUMENT, "bounces must be >= 0");
  if (o.port < 0 || o.port > 65535) throw Failure(PPRT_ERROR_INVALID_ARGUMENT, "port " + std::to_string(o.port) + " is not in 0..65535");
  if (o.numEnvs && !o.envs) throw Failure(PPRT_ERROR_INVALID_ARGUMENT, "envs is NULL but numEnvs > 0");
  State s;
  s.device = device;
  s.targetLevel = o.level;
  s.output = o.output ? o.output : "";
  for (size_t i = 0; i < o.numEnvs; ++i) {
    if (!o.envs[i]) throw Failure(PPRT_ERROR_INVALID_ARGUMENT, "envs[" + std::to_string(i) + "] is NULL");
    auto e = std::make_unique<Env>();
    check(pprtRetainEnvironment(o.envs[i]), device);
    e->env = o.envs[i];
    const char* path = nullptr;
    check(pprtGetEnvironmentString(e->env, "path", &path), device);
    e->name = (o.envNames && o.envNames[i]) ? o.envNames[i] : path;
    s.envs.push_back(std::move(e));
  }
  // The embedded sky is always among the choices.
  bool haveSky = false;
  for (const auto& e : s.envs) {
    const char* path = nullptr;
    haveSky = haveSky || (pprtGetEnvironmentString(e->env, "path", &path) == PPRT_ERROR_NONE && std::string(path) == "sky");
  }
  if (!haveSky) {
    auto e = std::make_unique<Env>();
    check(pprtNewEnvironment(device, "sky", &e->env), device);
    check(pprtCommitEnvironment(e->env), device);
    e->name = "sky";
    s.envs.push_back(std::move(e));
  }

  // three.js: Debian's files, read once (a clear error when the package is missing).
  const char* envDir = std::getenv("PPRT_THREE_DIR");
  const std::string threeDir = o.threeDir ? o.threeDir : (envDir && *envDir ? envDir : "/usr/share/javascript/three");
  s.three = readFile(threeDir + "/three.min.js");
  s.orbit = readFile(threeDir + "/examples/js/controls/OrbitControls.js");
  if (s.three.empty() || s.orbit.empty())
    throw Failure(PPRT_ERROR_IO, "three.js not found: " + threeDir +
                                     "/three.min.js and examples/js/controls/OrbitControls.js are needed "
                                     "(install Debian's libjs-three, or set $PPRT_THREE_DIR)");
  // Fine enough that turned cells of the last level are off by at most a quarter of their size.
  s.fineLevel = std::min(7, std::max(6, o.level + 2));
  for (auto& e : s.envs) prepareEnv(*e, s.fineLevel, device);

  check(pprtNewBake(scene, &s.bake), device);
  struct BakeGuard {
    PPRTBake b;
    ~BakeGuard() { pprtReleaseBake(b); }
  } bakeGuard{s.bake};
  check(pprtSetBakeInt(s.bake, "level", o.level), device);
  check(pprtSetBakeInt(s.bake, "bounces", o.bounces), device);
  check(pprtSetBakeInt(s.bake, "progressive", 1), device);
  if (!s.output.empty()) {
    // Checkpoints as `pprt bake --progressive` keeps them, so an interrupted bake can be resumed.
    check(pprtSetBakeString(s.bake, "checkpoint", s.output.c_str()), device);
  }
  check(pprtSetBakeLevelCallback(s.bake, &onLevel, &s), device);
  check(pprtSetBakeProgressCallback(s.bake, &onProgress, &s), device);
  check(pprtCommitBake(s.bake), device);

  // Bound before the bake starts, so a port in use is reported at once.
  httplib::Server svr;
  // A browser keeps up to 6 connections alive, each holding a worker until it times out: room for
  // a few browsers at once, and idle connections let go soon.
  svr.new_task_queue = [] { return new httplib::ThreadPool(24); };
  svr.set_keep_alive_timeout(2);
  routes(svr, &s);
  int port = o.port;
  if (port == 0) port = svr.bind_to_any_port("127.0.0.1");
  else if (!svr.bind_to_port("127.0.0.1", port)) port = -1;
  if (port <= 0)
    throw Failure(PPRT_ERROR_IO, "cannot listen on 127.0.0.1:" + std::to_string(o.port) +
                                     ": the port is in use (choose another with --port, or 0 for any free port)");

  s.start = Clock::now();
  std::thread baker(runBake, &s);
  std::atomic<bool> listenEnded{false};
  std::thread listener([&svr, &listenEnded] {
    svr.listen_after_bind();
    listenEnded = true;
  });
  // httplib's stop() does nothing before the listener runs: wait for it, so a stop cannot be lost.
  while (!svr.is_running() && !listenEnded) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const std::string url = "http://127.0.0.1:" + std::to_string(port) + "/";
  if (o.onUrl) o.onUrl(o.user, url.c_str());
  while (!listenEnded && !(o.shouldStop && o.shouldStop(o.user)))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const bool listenFailed = listenEnded;
  // Stop: no new requests, then cancel the level in progress (the bake returns at its next
  // progress check); the published levels' files are already written.
  s.stopping = true;
  svr.stop();
  listener.join();
  baker.join();
  if (listenFailed)
    throw Failure(PPRT_ERROR_IO, "the server on 127.0.0.1:" + std::to_string(port) + " stopped accepting connections");
}

}  // namespace

PPRTError fail(PPRTError code, const std::string& message) {
  if (tError.code == PPRT_ERROR_NONE) {
    tError.code = code;
    tError.message = message;
  }
  return code;
}

std::string deviceMessage(PPRTDevice device) {
  const char* m = nullptr;
  pprtGetDeviceError(device, &m);  // takes the message: the device's next query sees later errors only
  return m && *m ? m : "(no message)";
}

PPRTError failFromDevice(PPRTError code, PPRTDevice device) { return fail(code, deviceMessage(device)); }

}  // namespace pprt_view

extern "C" {

void pprtViewOptionsDefaults(PPRTViewOptions* o) {
  if (!o) return;
  std::memset(o, 0, sizeof *o);
  o->level = 4;
  o->bounces = 8;
  o->port = 8000;
}

PPRTError pprtServeView(PPRTDevice device, PPRTScene scene, const PPRTViewOptions* options) {
  using namespace pprt_view;
  try {
    PPRTViewOptions defaults;
    pprtViewOptionsDefaults(&defaults);
    serve(device, scene, options ? *options : defaults);
    return PPRT_ERROR_NONE;
  } catch (const Failure& e) {
    return fail(e.code, e.what());
  } catch (const std::bad_alloc&) {
    return fail(PPRT_ERROR_OUT_OF_MEMORY, "out of memory");
  } catch (const std::exception& e) {
    return fail(PPRT_ERROR_UNKNOWN, e.what());
  }
}

PPRTError pprtNewViewDefaultScene(PPRTDevice device, PPRTScene* scene) {
  if (!device) return pprt_view::fail(PPRT_ERROR_INVALID_ARGUMENT, "device is NULL");
  if (!scene) return pprt_view::fail(PPRT_ERROR_INVALID_ARGUMENT, "scene (out) is NULL");
  try {
    return pprt_view::newDefaultScene(device, scene);
  } catch (const std::exception& e) {
    return pprt_view::fail(PPRT_ERROR_OUT_OF_MEMORY, e.what());
  }
}

PPRTError pprtGetViewError(const char** message) {
  pprt_view::PendingError& e = pprt_view::tError;
  const PPRTError code = e.code;
  e.taken = std::move(e.message);
  e.message.clear();
  e.code = PPRT_ERROR_NONE;
  if (message) *message = code == PPRT_ERROR_NONE ? nullptr : e.taken.c_str();
  return code;
}

}  // extern "C"
