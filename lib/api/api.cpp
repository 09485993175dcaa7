// Every C entry point. Each body runs inside PPRT_TRY/PPRT_CATCH: no C++ exception crosses the C
// boundary; errors become a PPRTError plus a per-thread message (and the device's error callback).
#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <sstream>

#include "api/entry.h"
#include "api/handles.h"
#include "io/pprt_file.h"
#include "pprt/pprt.h"
#include "sphere/cells.h"

using namespace pprt;

namespace {

thread_local std::map<const void*, std::string> tlsMessages;

void setMessage(PPRTDevice device, PPRTError code, const std::string& message) {
  tlsMessages[device] = message;
  if (device && device->errorCallback) device->errorCallback(device->errorUser, code, message.c_str());
}

template <typename T>
void retainHandle(T* h) {
  h->refs.fetch_add(1);
}
template <typename T>
void releaseHandle(T* h) {
  if (h->refs.fetch_sub(1) == 1) delete h;
}

std::map<std::string, std::string> parseConfig(const char* config) {
  std::map<std::string, std::string> out;
  if (!config) return out;
  std::stringstream ss(config);
  std::string item;
  static const char* known[] = {"device", "threads", "verbose", "cache"};
  while (std::getline(ss, item, ',')) {
    if (item.empty()) continue;
    size_t eq = item.find('=');
    std::string key = item.substr(0, eq), value = eq == std::string::npos ? "1" : item.substr(eq + 1);
    if (std::find(std::begin(known), std::end(known), key) == std::end(known))
      fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown device option '" + key + "' (known: device, threads, verbose)");
    out[key] = value;
  }
  return out;
}

#define PPRT_CHECK_NULL(ptr, what) \
  if (!(ptr)) fail(PPRT_ERROR_INVALID_ARGUMENT, std::string(what) + " is NULL")

#define PPRT_TRY(dev) \
  PPRTDevice pprtErrorDevice_ = (dev); \
  try {
#define PPRT_CATCH                                                                \
  return PPRT_ERROR_NONE;                                                         \
  }                                                                               \
  catch (const pprt::Error& e) {                                                  \
    setMessage(pprtErrorDevice_, e.code(), e.what());                             \
    return e.code();                                                              \
  }                                                                               \
  catch (const std::bad_alloc&) {                                                 \
    setMessage(pprtErrorDevice_, PPRT_ERROR_OUT_OF_MEMORY, "out of memory");      \
    return PPRT_ERROR_OUT_OF_MEMORY;                                              \
  }                                                                               \
  catch (const std::exception& e) {                                               \
    setMessage(pprtErrorDevice_, PPRT_ERROR_UNKNOWN, e.what());                   \
    return PPRT_ERROR_UNKNOWN;                                                    \
  }                                                                               \
  catch (...) {                                                                   \
    setMessage(pprtErrorDevice_, PPRT_ERROR_UNKNOWN, "unknown error");            \
    return PPRT_ERROR_UNKNOWN;                                                    \
  }

PPRTDevice deviceOf(PPRTScene s) { return s ? s->device : nullptr; }
PPRTDevice deviceOf(PPRTBake b) { return b && b->scene ? b->scene->device : nullptr; }
PPRTDevice deviceOf(PPRTTransport t) { return t ? t->device : nullptr; }
PPRTDevice deviceOf(PPRTEnvironment e) { return e ? e->device : nullptr; }

void copyOut(const std::vector<float>& src, float* dst, size_t count, const char* what) {
  if (!dst) fail(PPRT_ERROR_INVALID_ARGUMENT, std::string(what) + ": output pointer is NULL");
  if (count != src.size())
    fail(PPRT_ERROR_INVALID_ARGUMENT, std::string(what) + ": count is " + std::to_string(count) + ", expected " +
                                          std::to_string(src.size()));
  std::memcpy(dst, src.data(), src.size() * sizeof(float));
}

PPRTTransport wrapTransport(PPRTDevice device, std::shared_ptr<Transport> t) {
  auto* h = new PPRTTransportImpl;
  h->device = device;
  retainHandle(device);
  h->transport = std::move(t);
  return h;
}

}  // namespace

// lib/api/entry.h: shared with the entry points of the tools library.
PPRTError pprt::api::recordCurrentException(PPRTDevice device) {
  PPRT_TRY(device)
  throw;  // the exception the caller is handling, through the same handlers as every entry point
  PPRT_CATCH
}

const EnvironmentMap& pprt::api::committedMap(PPRTEnvironment env) {
  if (!env->committed || !env->map) fail(PPRT_ERROR_INVALID_OPERATION, "environment used before pprtCommitEnvironment");
  return *env->map;
}
using pprt::api::committedMap;

PPRTSceneImpl::~PPRTSceneImpl() {
  if (device) releaseHandle(device);
}
PPRTEnvironmentImpl::~PPRTEnvironmentImpl() {
  if (device) releaseHandle(device);
}
PPRTBakeImpl::~PPRTBakeImpl() {
  if (scene) releaseHandle(scene);
}
PPRTTransportImpl::~PPRTTransportImpl() {
  transport.reset();
  if (device) releaseHandle(device);
}

extern "C" {

uint32_t pprtGetVersion(void) { return PPRT_VERSION_MAJOR * 10000 + PPRT_VERSION_MINOR * 100 + PPRT_VERSION_PATCH; }

const char* pprtGetErrorString(PPRTError code) {
  switch (code) {
    case PPRT_ERROR_NONE: return "PPRT_ERROR_NONE";
    case PPRT_ERROR_UNKNOWN: return "PPRT_ERROR_UNKNOWN";
    case PPRT_ERROR_INVALID_ARGUMENT: return "PPRT_ERROR_INVALID_ARGUMENT";
    case PPRT_ERROR_INVALID_OPERATION: return "PPRT_ERROR_INVALID_OPERATION";
    case PPRT_ERROR_OUT_OF_MEMORY: return "PPRT_ERROR_OUT_OF_MEMORY";
    case PPRT_ERROR_UNSUPPORTED_DEVICE: return "PPRT_ERROR_UNSUPPORTED_DEVICE";
    case PPRT_ERROR_CANCELLED: return "PPRT_ERROR_CANCELLED";
    case PPRT_ERROR_IO: return "PPRT_ERROR_IO";
    case PPRT_ERROR_OPENCL: return "PPRT_ERROR_OPENCL";
    case PPRT_ERROR_KERNEL_BUILD: return "PPRT_ERROR_KERNEL_BUILD";
    case PPRT_ERROR_EMBREE: return "PPRT_ERROR_EMBREE";
  }
  return "PPRT_ERROR_(unknown code)";
}

const char* pprtGetLastErrorMessage(PPRTDevice device) {
  auto it = tlsMessages.find(device);
  return it == tlsMessages.end() ? nullptr : it->second.c_str();
}

PPRTError pprtSetDeviceErrorCallback(PPRTDevice device, PPRTErrorCallback callback, void* user) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(device, "device");
  device->errorCallback = callback;
  device->errorUser = user;
  PPRT_CATCH
}

// ---- device --------------------------------------------------------------------------------

PPRTError pprtNewDevice(const char* config, PPRTDevice* device) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(device, "device (out)");
  auto cfg = parseConfig(config);
  auto* h = new PPRTDeviceImpl;
  try {
    h->device = std::make_shared<ClDevice>(cfg, nullptr);
  } catch (...) {
    delete h;
    throw;
  }
  *device = h;
  PPRT_CATCH
}

PPRTError pprtNewDeviceFromCLQueue(struct _cl_command_queue* queue, const char* config, PPRTDevice* device) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(queue, "queue");
  PPRT_CHECK_NULL(device, "device (out)");
  auto cfg = parseConfig(config);
  auto* h = new PPRTDeviceImpl;
  try {
    h->device = std::make_shared<ClDevice>(cfg, queue);
  } catch (...) {
    delete h;
    throw;
  }
  *device = h;
  PPRT_CATCH
}

PPRTError pprtRetainDevice(PPRTDevice device) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(device, "device");
  retainHandle(device);
  PPRT_CATCH
}

PPRTError pprtReleaseDevice(PPRTDevice device) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(device, "device");
  releaseHandle(device);
  PPRT_CATCH
}

PPRTError pprtGetDeviceString(PPRTDevice device, const char* name, const char** value) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  if (n == "name") *value = device->device->name().c_str();
  else if (n == "platform") *value = device->device->platformName().c_str();
  else if (n == "version") *value = device->device->version().c_str();
  else if (n == "program") {
    device->programOrigin = device->device->programOrigin();
    *value = device->programOrigin.c_str();
  } else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown device string '" + n + "' (known: name, platform, version, program)");
  PPRT_CATCH
}

PPRTError pprtGetDeviceCLQueue(PPRTDevice device, struct _cl_command_queue** queue) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(queue, "queue (out)");
  *queue = device->device->queue();
  PPRT_CATCH
}

// ---- scene ---------------------------------------------------------------------------------

static PPRTScene wrapScene(PPRTDevice device, SceneData&& data) {
  auto* h = new PPRTSceneImpl;
  h->device = device;
  retainHandle(device);
  h->scene = std::make_shared<SceneData>(std::move(data));
  return h;
}

PPRTError pprtNewSceneFromFile(PPRTDevice device, const char* path, PPRTScene* scene) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(path, "path");
  PPRT_CHECK_NULL(scene, "scene (out)");
  *scene = wrapScene(device, loadScene(path));
  PPRT_CATCH
}

PPRTError pprtNewSceneFromArrays(PPRTDevice device, const float* positions, size_t numVertices,
                                 const uint32_t* triangles, size_t numTriangles, const float* normals,
                                 PPRTScene* scene) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(positions, "positions");
  PPRT_CHECK_NULL(triangles, "triangles");
  PPRT_CHECK_NULL(scene, "scene (out)");
  *scene = wrapScene(device, sceneFromArrays(positions, numVertices, triangles, numTriangles, normals));
  PPRT_CATCH
}

PPRTError pprtRetainScene(PPRTScene scene) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  retainHandle(scene);
  PPRT_CATCH
}

PPRTError pprtReleaseScene(PPRTScene scene) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(scene, "scene");
  releaseHandle(scene);
  PPRT_CATCH
}

static void checkAlbedo(float v, const char* what) {
  if (!(v >= 0.0f && v <= 1.0f))
    fail(PPRT_ERROR_INVALID_ARGUMENT, std::string(what) + " must be in [0, 1], got " + std::to_string(v));
}

PPRTError pprtSetSceneAlbedo(PPRTScene scene, float r, float g, float b) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  checkAlbedo(r, "albedo red");
  checkAlbedo(g, "albedo green");
  checkAlbedo(b, "albedo blue");
  auto copy = std::make_shared<SceneData>(*scene->scene);  // scenes in use by a bake stay unchanged
  for (size_t i = 0; i < copy->vertexCount(); ++i) {
    copy->albedo[3 * i] = r;
    copy->albedo[3 * i + 1] = g;
    copy->albedo[3 * i + 2] = b;
  }
  scene->scene = copy;
  PPRT_CATCH
}

PPRTError pprtSetSceneVertexAlbedo(PPRTScene scene, const float* rgb) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  PPRT_CHECK_NULL(rgb, "rgb");
  auto copy = std::make_shared<SceneData>(*scene->scene);
  for (size_t i = 0; i < copy->albedo.size(); ++i) {
    checkAlbedo(rgb[i], "vertex albedo");
    copy->albedo[i] = rgb[i];
  }
  scene->scene = copy;
  PPRT_CATCH
}

PPRTError pprtGetSceneInt(PPRTScene scene, const char* name, int64_t* value) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  const SceneData& s = *scene->scene;
  std::string n = name;
  if (n == "vertices") *value = int64_t(s.vertexCount());
  else if (n == "triangles") *value = int64_t(s.triangleCount());
  else if (n == "unreferenced_vertices") *value = s.unreferencedVertices;
  else if (n == "degenerate_triangles") *value = s.degenerateTriangles;
  else
    fail(PPRT_ERROR_INVALID_ARGUMENT,
         "unknown scene value '" + n + "' (known: vertices, triangles, unreferenced_vertices, degenerate_triangles)");
  PPRT_CATCH
}

PPRTError pprtGetSceneFloats(PPRTScene scene, const char* name, float* values, size_t count) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  PPRT_CHECK_NULL(name, "name");
  const SceneData& s = *scene->scene;
  std::string n = name;
  if (n == "positions") copyOut(s.positions, values, count, "positions");
  else if (n == "normals") copyOut(s.normals, values, count, "normals");
  else if (n == "albedo") copyOut(s.albedo, values, count, "albedo");
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown scene array '" + n + "' (known: positions, normals, albedo)");
  PPRT_CATCH
}

// ---- bake ----------------------------------------------------------------------------------

PPRTError pprtNewBake(PPRTScene scene, PPRTBake* bake) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  PPRT_CHECK_NULL(bake, "bake (out)");
  auto* h = new PPRTBakeImpl;
  h->scene = scene;
  retainHandle(scene);
  *bake = h;
  PPRT_CATCH
}

PPRTError pprtRetainBake(PPRTBake bake) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  retainHandle(bake);
  PPRT_CATCH
}

PPRTError pprtReleaseBake(PPRTBake bake) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(bake, "bake");
  releaseHandle(bake);
  PPRT_CATCH
}

PPRTError pprtSetBakeInt(PPRTBake bake, const char* name, int64_t value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  BakeOptions& o = bake->options;
  std::string n = name;
  auto boolean = [&](bool& dst) {
    if (value != 0 && value != 1) fail(PPRT_ERROR_INVALID_ARGUMENT, "bake option '" + n + "' takes 0 or 1");
    dst = value != 0;
  };
  if (n == "level") {
    if (value < 0 || value > kMaxLevel)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel) + ", got " + std::to_string(value));
    o.level = int(value);
  } else if (n == "bounces") {
    if (value < 0 || value > 1000) fail(PPRT_ERROR_INVALID_ARGUMENT, "bounces must be in 0..1000");
    o.bounces = int(value);
  } else if (n == "threads") {
    if (value < 0 || value > 1024) fail(PPRT_ERROR_INVALID_ARGUMENT, "threads must be in 0..1024");
    o.threads = int(value);
  } else if (n == "progressive") boolean(o.progressive);
  else if (n == "overlap") {
    if (value < -1 || value > 1) fail(PPRT_ERROR_INVALID_ARGUMENT, "overlap must be -1 (auto), 0 or 1");
    o.overlap = int(value);
  }
  else if (n == "resume") boolean(o.resume);
  else
    fail(PPRT_ERROR_INVALID_ARGUMENT,
         "unknown bake option '" + n + "' (known: level, bounces, threads, progressive, overlap, resume)");
  bake->committed = false;
  PPRT_CATCH
}

PPRTError pprtSetBakeFloat(PPRTBake bake, const char* name, double value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  std::string n = name;
  if (!std::isfinite(value) || value < 0) fail(PPRT_ERROR_INVALID_ARGUMENT, "bake option '" + n + "' must be finite and >= 0");
  if (n == "threshold") bake->options.threshold = value;
  else if (n == "max_memory") bake->options.maxMemory = value;
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown bake option '" + n + "' (known: threshold, max_memory)");
  bake->committed = false;
  PPRT_CATCH
}

PPRTError pprtSetBakeString(PPRTBake bake, const char* name, const char* value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value");
  std::string n = name;
  if (n == "checkpoint") bake->options.checkpoint = value;
  else if (n == "back_faces") {
    if (!parseBackFaceRule(value, &bake->options.backFaces))
      fail(PPRT_ERROR_INVALID_ARGUMENT, "bake option 'back_faces' must be 'shading' or 'winding', got '" + std::string(value) + "'");
  } else
    fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown bake string option '" + n + "' (known: checkpoint, back_faces)");
  bake->committed = false;
  PPRT_CATCH
}

PPRTError pprtSetBakeLevelCallback(PPRTBake bake, PPRTLevelCallback callback, void* user) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  bake->levelCallback = callback;
  bake->levelUser = user;
  PPRT_CATCH
}

PPRTError pprtSetBakeProgressCallback(PPRTBake bake, PPRTProgressCallback callback, void* user) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  bake->progressCallback = callback;
  bake->progressUser = user;
  PPRT_CATCH
}

PPRTError pprtCommitBake(PPRTBake bake) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  bake->committed = true;
  PPRT_CATCH
}

PPRTError pprtExecuteBake(PPRTBake bake, PPRTTransport* transport) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(transport, "transport (out)");
  if (!bake->committed) fail(PPRT_ERROR_INVALID_OPERATION, "pprtExecuteBake before pprtCommitBake");
  PPRTDevice device = bake->scene->device;
  BakeCallbacks cb;
  if (bake->levelCallback) {
    cb.onLevel = [bake, device](const std::shared_ptr<Transport>& t, const LevelReport& r) {
      PPRTLevelInfo info{};
      info.level = r.level;
      info.cells = int(r.cells);
      info.bounces = r.bouncesRun;
      info.raysTraced = r.raysTraced;
      info.raysReused = r.raysReused;
      info.publishedMs = r.publishedMs;
      info.traceMs = r.traceMs;
      info.dsMs = r.dsMs;
      info.irMs = r.irMs;
      PPRTTransport h = wrapTransport(device, t);
      int keepGoing = bake->levelCallback(bake->levelUser, h, &info);
      releaseHandle(h);
      return keepGoing != 0;
    };
  }
  if (bake->progressCallback) {
    cb.onProgress = [bake](int level, const char* stage, double done, double total) {
      return bake->progressCallback(bake->progressUser, level, stage, done, total) != 0;
    };
  }
  cb.live = &bake->live;
  bake->live.raysTraced = 0;
  bake->live.bounce = 0;
  bake->live.bounceCap = bake->options.bounces;
  BakeResult result = runBake(device->device, bake->scene->scene, bake->options, cb);
  bake->report = result.reportJson;
  *transport = wrapTransport(device, result.transport);
  PPRT_CATCH
}

PPRTError pprtGetBakeProgress(PPRTBake bake, PPRTBakeProgress* progress) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(progress, "progress (out)");
  progress->raysTraced = bake->live.raysTraced.load();
  progress->bounce = bake->live.bounce.load();
  progress->bounceCap = bake->live.bounceCap.load();
  PPRT_CATCH
}

PPRTError pprtGetBakeReport(PPRTBake bake, const char** json) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(json, "json (out)");
  *json = bake->report.c_str();
  PPRT_CATCH
}

// ---- transport -----------------------------------------------------------------------------

PPRTError pprtRetainTransport(PPRTTransport transport) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  retainHandle(transport);
  PPRT_CATCH
}

PPRTError pprtReleaseTransport(PPRTTransport transport) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(transport, "transport");
  releaseHandle(transport);
  PPRT_CATCH
}

PPRTError pprtGetTransportInt(PPRTTransport transport, const char* name, int64_t* value) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  const Transport& t = *transport->transport;
  std::string n = name;
  if (n == "vertices") *value = t.vertices;
  else if (n == "cells") *value = t.cells;
  else if (n == "level") *value = t.level;
  else if (n == "channels") *value = t.channels;
  else if (n == "bounces") *value = t.bounces;
  else if (n == "triangles") *value = int64_t(t.triangles.size() / 3);
  else
    fail(PPRT_ERROR_INVALID_ARGUMENT,
         "unknown transport value '" + n + "' (known: vertices, cells, level, channels, bounces, triangles)");
  PPRT_CATCH
}

PPRTError pprtGetTransportReport(PPRTTransport transport, const char** json) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(json, "json (out)");
  *json = transport->transport->report.c_str();
  PPRT_CATCH
}

PPRTError pprtReadTransport(PPRTTransport transport, float* values, size_t count) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(values, "values");
  const Transport& t = *transport->transport;
  if (count != t.floatCount())
    fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", the transport holds " +
                                          std::to_string(t.floatCount()) + " floats");
  t.read(values);
  PPRT_CATCH
}

PPRTError pprtGetTransportCLBuffer(PPRTTransport transport, struct _cl_mem** buffer) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(buffer, "buffer (out)");
  *buffer = transport->transport->buffer;
  PPRT_CATCH
}

PPRTError pprtSaveTransport(PPRTTransport transport, const char* path) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(path, "path");
  saveTransport(*transport->transport, path);
  PPRT_CATCH
}

PPRTError pprtLoadTransport(PPRTDevice device, const char* path, PPRTTransport* transport) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(path, "path");
  PPRT_CHECK_NULL(transport, "transport (out)");
  TransportFile f = readTransportFile(path);
  auto t = std::make_shared<Transport>(device->device, f.vertexCount, f.level, f.channels);
  t->bounces = f.bounces;
  t->write(f.transport.data());
  std::vector<float>().swap(f.transport);
  t->positions = std::move(f.positions);
  t->normals = std::move(f.normals);
  t->triangles = std::move(f.triangles);
  t->report = std::move(f.report);
  *transport = wrapTransport(device, t);
  PPRT_CATCH
}

PPRTError pprtGetTransportFloats(PPRTTransport transport, const char* name, float* values, size_t count) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(name, "name");
  const Transport& t = *transport->transport;
  std::string n = name;
  if (n == "positions") copyOut(t.positions, values, count, "positions");
  else if (n == "normals") copyOut(t.normals, values, count, "normals");
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown transport array '" + n + "' (known: positions, normals)");
  PPRT_CATCH
}

PPRTError pprtGetTransportTriangles(PPRTTransport transport, uint32_t* indices, size_t count) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(indices, "indices");
  const Transport& t = *transport->transport;
  if (count != t.triangles.size())
    fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected " + std::to_string(t.triangles.size()));
  std::memcpy(indices, t.triangles.data(), t.triangles.size() * sizeof(uint32_t));
  PPRT_CATCH
}

// ---- environment ---------------------------------------------------------------------------

PPRTError pprtNewEnvironment(PPRTDevice device, const char* spec, PPRTEnvironment* env) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(spec, "spec");
  PPRT_CHECK_NULL(env, "environment (out)");
  auto* h = new PPRTEnvironmentImpl;
  h->device = device;
  retainHandle(device);
  h->spec = spec;
  *env = h;
  PPRT_CATCH
}

PPRTError pprtRetainEnvironment(PPRTEnvironment env) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  retainHandle(env);
  PPRT_CATCH
}

PPRTError pprtReleaseEnvironment(PPRTEnvironment env) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(env, "environment");
  releaseHandle(env);
  PPRT_CATCH
}

PPRTError pprtSetEnvironmentString(PPRTEnvironment env, const char* name, const char* value) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value");
  std::string n = name;
  if (n != "layout") fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown environment option '" + n + "' (known: layout)");
  EnvLayout l;
  parseEnvLayout(value, &l);  // validates the name
  env->layout = value;
  env->committed = false;
  PPRT_CATCH
}

PPRTError pprtSetEnvironmentFloat(PPRTEnvironment env, const char* name, double value) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  PPRT_CHECK_NULL(name, "name");
  std::string n = name;
  if (!std::isfinite(value)) fail(PPRT_ERROR_INVALID_ARGUMENT, "environment option '" + n + "' must be finite");
  if (n == "rotate") env->rotate = value;
  else if (n == "scale") {
    if (value < 0) fail(PPRT_ERROR_INVALID_ARGUMENT, "scale must be >= 0");
    env->scale = value;
  } else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown environment option '" + n + "' (known: rotate, scale)");
  env->committed = false;
  PPRT_CATCH
}

PPRTError pprtCommitEnvironment(PPRTEnvironment env) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  auto map = std::make_shared<EnvironmentMap>(loadEnvironment(env->spec, env->layout));
  map->rotateDegrees = env->rotate;
  map->scale = env->scale;
  env->map = map;
  env->layoutUsed = envLayoutName(map->layout);
  env->committed = true;
  PPRT_CATCH
}

PPRTError pprtGetEnvironmentString(PPRTEnvironment env, const char* name, const char** value) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  if (n == "layout") {
    committedMap(env);
    *value = env->layoutUsed.c_str();
  } else if (n == "path") *value = env->spec.c_str();
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown environment string '" + n + "' (known: layout, path)");
  PPRT_CATCH
}

PPRTError pprtProjectEnvironment(PPRTEnvironment env, int level, float* rgb, size_t count) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  if (level < 0 || level > kMaxLevel) fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel));
  copyOut(projectEnvironment(committedMap(env), level), rgb, count, "environment projection");
  PPRT_CATCH
}

// ---- relight -------------------------------------------------------------------------------

PPRTError pprtRelight(PPRTTransport transport, PPRTEnvironment env, float* rgb, size_t count) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(env, "environment");
  PPRT_CHECK_NULL(rgb, "rgb");
  const Transport& t = *transport->transport;
  if (env->device != transport->device) fail(PPRT_ERROR_INVALID_ARGUMENT, "environment and transport belong to different devices");
  if (count != size_t(3) * t.vertices)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected 3 * vertices = " +
                                          std::to_string(size_t(3) * t.vertices));
  std::vector<float> light = projectEnvironment(committedMap(env), int(t.level));
  std::vector<float> out = relightHost(t, light);
  std::memcpy(rgb, out.data(), out.size() * sizeof(float));
  PPRT_CATCH
}

PPRTError pprtRelightArray(PPRTTransport transport, const float* light, size_t lightCount, float* rgb, size_t count) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(light, "light");
  PPRT_CHECK_NULL(rgb, "rgb");
  const Transport& t = *transport->transport;
  if (lightCount != size_t(3) * t.cells)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "lightCount is " + std::to_string(lightCount) + ", expected 3 * cells = " +
                                          std::to_string(size_t(3) * t.cells) + " (a level-" + std::to_string(t.level) +
                                          " transport)");
  if (count != size_t(3) * t.vertices)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected 3 * vertices = " +
                                          std::to_string(size_t(3) * t.vertices));
  for (size_t i = 0; i < lightCount; ++i)
    if (!std::isfinite(light[i]))
      fail(PPRT_ERROR_INVALID_ARGUMENT, "light of cell " + std::to_string(i / 3) + " (channel " + std::to_string(i % 3) +
                                            ") is not finite");
  std::vector<float> out = relightHost(t, std::vector<float>(light, light + lightCount));
  std::memcpy(rgb, out.data(), out.size() * sizeof(float));
  PPRT_CATCH
}

PPRTError pprtRelightCL(PPRTTransport transport, struct _cl_mem* light, size_t lightOffset, struct _cl_mem* out,
                        size_t outOffset, struct _cl_command_queue* queue) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(light, "light");
  PPRT_CHECK_NULL(out, "out");
  const Transport& t = *transport->transport;
  if (queue && queue != t.device->queue())
    fail(PPRT_ERROR_INVALID_ARGUMENT, "queue is not the device's queue (create the device from this queue)");
  if (lightOffset % sizeof(float) || outOffset % sizeof(float))
    fail(PPRT_ERROR_INVALID_ARGUMENT, "buffer offsets must be multiples of 4 bytes");
  size_t lightBytes = 0, outBytes = 0;
  checkCL(clGetMemObjectInfo(light, CL_MEM_SIZE, sizeof lightBytes, &lightBytes, nullptr), "clGetMemObjectInfo (light)");
  checkCL(clGetMemObjectInfo(out, CL_MEM_SIZE, sizeof outBytes, &outBytes, nullptr), "clGetMemObjectInfo (out)");
  if (lightOffset + size_t(3) * t.cells * sizeof(float) > lightBytes)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "light buffer too small: needs 3 * " + std::to_string(t.cells) + " floats after the offset");
  if (outOffset + size_t(3) * t.vertices * sizeof(float) > outBytes)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "output buffer too small: needs 3 * " + std::to_string(t.vertices) + " floats after the offset");
  relight(t, light, lightOffset / sizeof(float), out, outOffset / sizeof(float));
  PPRT_CATCH
}

PPRTError pprtSaveRadiancePLY(PPRTTransport transport, const float* rgb, size_t count, const char* path) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(rgb, "rgb");
  PPRT_CHECK_NULL(path, "path");
  const Transport& t = *transport->transport;
  if (count != size_t(3) * t.vertices)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected " + std::to_string(size_t(3) * t.vertices));
  for (size_t i = 0; i < count; ++i)
    if (!std::isfinite(rgb[i])) fail(PPRT_ERROR_INVALID_ARGUMENT, "radiance of vertex " + std::to_string(i / 3) + " is not finite");
  writeRadiancePly(path, t.positions, t.normals, t.triangles, std::vector<float>(rgb, rgb + count));
  PPRT_CATCH
}

}  // extern "C"
