// Every C entry point. Each body runs inside PPRT_TRY/PPRT_CATCH: no C++ exception crosses the C
// boundary; an error becomes a PPRTError, the device's pending error for the calling thread (the
// first since that thread's last pprtGetDeviceError) and a call of the device's error callback.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <thread>

#include "api/entry.h"
#include "api/handles.h"
#include "io/pprt_file.h"
#include "pprt/pprt.h"
#include "sh/sh_basis.h"
#include "sh/sh_project.h"
#include "sphere/cells.h"

using namespace pprt;

namespace {

// Errors of calls without a valid device (pprtGetDeviceError(NULL, ...)): this thread's own.
thread_local PPRTPendingError tlsNoDeviceError;

// Keeps the first error since the last query (OIDN's rule) and calls the device's callback,
// outside the device's lock so the callback may call back into the library.
void setMessage(PPRTDevice device, PPRTError code, const std::string& message) noexcept {
  PPRTErrorCallback callback = nullptr;
  void* user = nullptr;
  try {
    if (device) {
      std::lock_guard<std::mutex> g(device->lock);
      PPRTPendingError& e = device->errors[std::this_thread::get_id()];
      if (e.code == PPRT_ERROR_NONE) {
        e.code = code;
        e.message = message;
      }
      callback = device->errorCallback;
      user = device->errorUser;
    } else if (tlsNoDeviceError.code == PPRT_ERROR_NONE) {
      tlsNoDeviceError.code = code;
      tlsNoDeviceError.message = message;
    }
    if (callback) callback(user, code, message.c_str());
  } catch (...) {
    // Out of memory while recording an error: the code is still returned.
  }
}

template <typename T>
void retainHandle(T* h) {
  h->refs.fetch_add(1);
}
template <typename T>
void releaseHandle(T* h) {
  if (h->refs.fetch_sub(1) == 1) delete h;
}

// Throws unless the device was committed: every use but options, errors and retain/release.
pprt::ClDevice& committedDevice(PPRTDevice device) {
  if (!device->committed.load(std::memory_order_acquire))
    fail(PPRT_ERROR_INVALID_OPERATION, "device not committed (call pprtCommitDevice)");
  return *device->device;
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

// The dense transport floats ([channel][vertex][cell]) of a handle, valid during fn(floats, transport):
// the mapped buffer, or a compact transport's reconstruction (Transport::withHostView). The one place
// the SH export reads them.
template <typename Fn>
void withDenseTransport(const PPRTTransportImpl& handle, Fn&& fn) {
  const Transport& t = *handle.transport;
  t.withHostView([&](const float* dense) { fn(dense, t); });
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

// The committed map, shared: a commit on another thread swaps in a new one without touching it.
std::shared_ptr<const EnvironmentMap> pprt::api::committedMap(PPRTEnvironment env) {
  std::lock_guard<std::mutex> g(env->lock);
  if (!env->committed || !env->map) fail(PPRT_ERROR_INVALID_OPERATION, "environment used before pprtCommitEnvironment");
  return env->map;
}
using pprt::api::committedMap;

PPRTDeviceImpl::~PPRTDeviceImpl() {
  device.reset();
  if (sharedQueue) clReleaseCommandQueue(sharedQueue);
}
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

PPRTError pprtGetDeviceError(PPRTDevice device, const char** message) {
  // Never fails itself (it is how failures are read): a NULL message pointer is allowed.
  try {
    PPRTPendingError* e = &tlsNoDeviceError;
    std::unique_lock<std::mutex> g;
    if (device) {
      g = std::unique_lock<std::mutex>(device->lock);
      auto it = device->errors.find(std::this_thread::get_id());
      if (it == device->errors.end() || it->second.code == PPRT_ERROR_NONE) {
        // Nothing pending: the last message handed out may go, so the map holds only threads
        // with an error pending or just read.
        if (it != device->errors.end()) device->errors.erase(it);
        if (message) *message = nullptr;
        return PPRT_ERROR_NONE;
      }
      e = &it->second;
    }
    const PPRTError code = e->code;
    e->returned.swap(e->message);
    e->message.clear();
    e->code = PPRT_ERROR_NONE;
    if (message) *message = code == PPRT_ERROR_NONE ? nullptr : e->returned.c_str();
    return code;
  } catch (...) {
    if (message) *message = "out of memory";
    return PPRT_ERROR_OUT_OF_MEMORY;
  }
}

PPRTError pprtSetDeviceErrorCallback(PPRTDevice device, PPRTErrorCallback callback, void* user) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  std::lock_guard<std::mutex> g(device->lock);
  device->errorCallback = callback;
  device->errorUser = user;
  PPRT_CATCH
}

// ---- device --------------------------------------------------------------------------------

namespace {

PPRTDevice newDeviceImpl(struct _cl_command_queue* queue) {
  auto* h = new PPRTDeviceImpl;
  // Today's environment defaults, visible to the getters before commit.
  const char* envDev = std::getenv("PPRT_DEVICE");
  h->optDevice = envDev ? envDev : "";
  const char* env = std::getenv("PPRT_CACHE_DIR");
  const char* xdg = std::getenv("XDG_CACHE_HOME");
  const char* home = std::getenv("HOME");
  h->optCache = env ? env : xdg && *xdg ? std::string(xdg) + "/pprt" : home && *home ? std::string(home) + "/.cache/pprt" : "";
  if (queue) {
    cl_int s = clRetainCommandQueue(queue);
    if (s != CL_SUCCESS) {
      delete h;
      checkCL(s, "clRetainCommandQueue");
    }
    h->sharedQueue = queue;
  }
  return h;
}

const char* const kDeviceOptions = "device, threads, verbose, cache; read-only: name, platform, version, program";

// Options can only be set before commit (OIDN's rule for devices): the OpenCL context, queue,
// Embree device and program build are made from them once.
void checkSettable(PPRTDevice device, const std::string& name) {
  if (device->committed.load(std::memory_order_acquire))
    fail(PPRT_ERROR_INVALID_OPERATION, "device option '" + name + "' set after pprtCommitDevice (options are fixed at commit)");
}

[[noreturn]] void unknownDeviceOption(const std::string& name, const char* kind) {
  if (name == "name" || name == "platform" || name == "version" || name == "program")
    fail(PPRT_ERROR_INVALID_ARGUMENT, "device value '" + name + "' is read-only");
  fail(PPRT_ERROR_INVALID_ARGUMENT, std::string("unknown ") + kind + " device option '" + name + "' (known: " + kDeviceOptions + ")");
}

}  // namespace

PPRTError pprtNewDevice(PPRTDevice* device) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(device, "device (out)");
  *device = newDeviceImpl(nullptr);
  PPRT_CATCH
}

PPRTError pprtNewDeviceFromCLQueue(struct _cl_command_queue* queue, PPRTDevice* device) {
  PPRT_TRY(nullptr)
  PPRT_CHECK_NULL(queue, "queue");
  PPRT_CHECK_NULL(device, "device (out)");
  *device = newDeviceImpl(queue);
  PPRT_CATCH
}

PPRTError pprtSetDeviceInt(PPRTDevice device, const char* name, int64_t value) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(name, "name");
  std::string n = name;
  std::lock_guard<std::mutex> g(device->lock);
  checkSettable(device, n);
  if (n == "threads") device->optThreads = value;
  else if (n == "verbose") device->optVerbose = value != 0;
  else unknownDeviceOption(n, "integer");
  PPRT_CATCH
}

PPRTError pprtSetDeviceBool(PPRTDevice device, const char* name, int value) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(name, "name");
  std::string n = name;
  std::lock_guard<std::mutex> g(device->lock);
  checkSettable(device, n);
  if (n == "verbose") device->optVerbose = value != 0;
  else unknownDeviceOption(n, "boolean");
  PPRT_CATCH
}

PPRTError pprtSetDeviceString(PPRTDevice device, const char* name, const char* value) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value");
  std::string n = name;
  std::lock_guard<std::mutex> g(device->lock);
  checkSettable(device, n);
  if (n == "device") device->optDevice = value;
  else if (n == "cache") {
    device->optCache = value;
    device->optCacheSet = true;
  } else unknownDeviceOption(n, "string");
  PPRT_CATCH
}

PPRTError pprtGetDeviceInt(PPRTDevice device, const char* name, int64_t* value) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  std::lock_guard<std::mutex> g(device->lock);
  if (n == "threads") *value = device->optThreads;
  else if (n == "verbose") *value = device->optVerbose ? 1 : 0;
  else unknownDeviceOption(n, "integer");
  PPRT_CATCH
}

PPRTError pprtGetDeviceBool(PPRTDevice device, const char* name, int* value) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  std::lock_guard<std::mutex> g(device->lock);
  if (n == "verbose") *value = device->optVerbose ? 1 : 0;
  else unknownDeviceOption(n, "boolean");
  PPRT_CATCH
}

PPRTError pprtCommitDevice(PPRTDevice device) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  std::lock_guard<std::mutex> g(device->lock);
  if (device->committed.load(std::memory_order_acquire)) return PPRT_ERROR_NONE;  // nothing can have changed
  if (device->optThreads < 0 || device->optThreads > 1024)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "device option 'threads' must be in 0..1024 (0 = all cores), got " +
                                          std::to_string(device->optThreads));
  std::string cache = device->optCache;
  if (device->optCacheSet && cache != "off") {
    if (cache.empty()) fail(PPRT_ERROR_INVALID_ARGUMENT, "device option 'cache' is empty (a folder, or \"off\")");
    // An explicitly chosen cache must be usable; the default one stays best effort.
    std::error_code ec;
    std::filesystem::create_directories(cache, ec);
    if (ec || !std::filesystem::is_directory(cache))
      fail(PPRT_ERROR_IO, "device option 'cache': cannot create the folder '" + cache + "'" +
                              (ec ? ": " + ec.message() : std::string(": not a folder")));
  }
  std::map<std::string, std::string> cfg;
  if (!device->optDevice.empty() && !device->sharedQueue) cfg["device"] = device->optDevice;
  cfg["threads"] = std::to_string(device->optThreads);
  cfg["verbose"] = device->optVerbose ? "1" : "0";
  cfg["cache"] = cache.empty() ? "off" : cache;
  device->device = std::make_shared<ClDevice>(cfg, device->sharedQueue);  // starts the program build
  device->committed.store(true, std::memory_order_release);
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
  if (n == "device" || n == "cache") {
    std::lock_guard<std::mutex> g(device->lock);
    *value = n == "device" ? device->optDevice.c_str() : device->optCache.c_str();
  } else if (n == "name") *value = committedDevice(device).name().c_str();
  else if (n == "platform") *value = committedDevice(device).platformName().c_str();
  else if (n == "version") *value = committedDevice(device).version().c_str();
  else if (n == "program") {
    std::string origin = committedDevice(device).programOrigin();  // waits for the build, unlocked
    std::lock_guard<std::mutex> g(device->lock);
    if (device->programOrigin.empty()) device->programOrigin = origin;  // fixed once built: pointers stay valid
    *value = device->programOrigin.c_str();
  } else unknownDeviceOption(n, "string");
  PPRT_CATCH
}

PPRTError pprtGetDeviceCLQueue(PPRTDevice device, struct _cl_command_queue** queue) {
  PPRT_TRY(device)
  PPRT_CHECK_NULL(device, "device");
  PPRT_CHECK_NULL(queue, "queue (out)");
  *queue = committedDevice(device).queue();
  PPRT_CATCH
}

// ---- scene ---------------------------------------------------------------------------------

static PPRTScene wrapScene(PPRTDevice device, SceneData&& data) {
  committedDevice(device);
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
  committedDevice(device);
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
  committedDevice(device);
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
  // A new immutable copy swapped in under the scene's lock: a bake running on another thread keeps
  // the snapshot it took at its start. The lock is held across copy and swap so that two
  // concurrent setters cannot lose one another's change.
  std::lock_guard<std::mutex> guard(scene->lock);
  auto copy = std::make_shared<SceneData>(*scene->scene);
  for (size_t i = 0; i < copy->vertexCount(); ++i) {
    copy->albedo[3 * i] = r;
    copy->albedo[3 * i + 1] = g;
    copy->albedo[3 * i + 2] = b;
  }
  scene->scene = std::move(copy);
  PPRT_CATCH
}

PPRTError pprtSetSceneVertexAlbedo(PPRTScene scene, const float* rgb) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  PPRT_CHECK_NULL(rgb, "rgb");
  std::lock_guard<std::mutex> g(scene->lock);  // as pprtSetSceneAlbedo
  auto copy = std::make_shared<SceneData>(*scene->scene);
  for (size_t i = 0; i < copy->albedo.size(); ++i) {
    checkAlbedo(rgb[i], "vertex albedo");
    copy->albedo[i] = rgb[i];
  }
  scene->scene = std::move(copy);
  PPRT_CATCH
}

PPRTError pprtGetSceneInt(PPRTScene scene, const char* name, int64_t* value) {
  PPRT_TRY(deviceOf(scene))
  PPRT_CHECK_NULL(scene, "scene");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  const auto snap = scene->snapshot();
  const SceneData& s = *snap;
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
  const auto snap = scene->snapshot();
  const SceneData& s = *snap;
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
  std::lock_guard<std::mutex> g(bake->lock);
  BakeOptions& o = bake->options;
  std::string n = name;
  auto boolean = [&](bool& dst) {
    if (value != 0 && value != 1) fail(PPRT_ERROR_INVALID_ARGUMENT, "bake option '" + n + "' takes 0 or 1, got " + std::to_string(value));
    dst = value != 0;
  };
  if (n == "level") {
    if (value < 0 || value > kMaxLevel)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel) + ", got " + std::to_string(value));
    o.level = int(value);
  } else if (n == "bounces") {
    if (value < 0 || value > 1000) fail(PPRT_ERROR_INVALID_ARGUMENT, "bounces must be in 0..1000, got " + std::to_string(value));
    o.bounces = int(value);
  } else if (n == "threads") {
    if (value < 0 || value > 1024) fail(PPRT_ERROR_INVALID_ARGUMENT, "threads must be in 0..1024, got " + std::to_string(value));
    o.threads = int(value);
  } else if (n == "progressive") boolean(o.progressive);
  else if (n == "overlap") {
    if (value < -1 || value > 1) fail(PPRT_ERROR_INVALID_ARGUMENT, "overlap must be -1 (auto), 0 or 1, got " + std::to_string(value));
    o.overlap = int(value);
  }
  else if (n == "resume") boolean(o.resume);
  else
    fail(PPRT_ERROR_INVALID_ARGUMENT,
         "unknown bake option '" + n + "' (known: level, bounces, threads, progressive, overlap, resume)");
  bake->committed = false;
  PPRT_CATCH
}

PPRTError pprtGetBakeInt(PPRTBake bake, const char* name, int64_t* value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::lock_guard<std::mutex> g(bake->lock);
  const BakeOptions& o = bake->options;
  std::string n = name;
  if (n == "level") *value = o.level;
  else if (n == "bounces") *value = o.bounces;
  else if (n == "threads") *value = o.threads;
  else if (n == "progressive") *value = o.progressive;
  else if (n == "overlap") *value = o.overlap;
  else if (n == "skip_horizon") *value = o.skipHorizon;
  else if (n == "skip_grey") *value = o.skipGrey;
  else if (n == "skip_unoccluded") *value = o.skipUnoccluded;
  else if (n == "adaptive") *value = o.adaptive;
  else if (n == "reuse_rays") *value = o.reuseRays;
  else if (n == "resume") *value = o.resume;
  else
    fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown bake option '" + n +
                                          "' (known: level, bounces, threads, progressive, overlap, skip_horizon, "
                                          "skip_grey, skip_unoccluded, adaptive, reuse_rays, resume)");
  PPRT_CATCH
}

PPRTError pprtSetBakeFloat(PPRTBake bake, const char* name, double value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  std::string n = name;
  if (n != "threshold" && n != "max_memory" && n != "compress_keep")
    fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown bake float option '" + n + "' (known: threshold, max_memory, compress_keep)");
  if (!std::isfinite(value) || value < 0)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "bake option '" + n + "' must be finite and >= 0, got " + std::to_string(value));
  if (n == "compress_keep" && value > 0 && value < 1)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "bake option 'compress_keep' must be 0 (off) or >= 1, got " + std::to_string(value));
  std::lock_guard<std::mutex> g(bake->lock);
  if (n == "threshold") bake->options.threshold = value;
  else if (n == "compress_keep") bake->options.compressKeep = value;
  else bake->options.maxMemory = value;
  bake->committed = false;
  PPRT_CATCH
}

PPRTError pprtGetBakeFloat(PPRTBake bake, const char* name, double* value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  std::lock_guard<std::mutex> g(bake->lock);
  if (n == "threshold") *value = bake->options.threshold;
  else if (n == "max_memory") *value = bake->options.maxMemory;
  else if (n == "compress_keep") *value = bake->options.compressKeep;
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown bake float option '" + n + "' (known: threshold, max_memory, compress_keep)");
  PPRT_CATCH
}

PPRTError pprtSetBakeString(PPRTBake bake, const char* name, const char* value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value");
  std::string n = name;
  std::lock_guard<std::mutex> g(bake->lock);
  if (n == "checkpoint") bake->options.checkpoint = value;
  else if (n == "back_faces") {
    if (!parseBackFaceRule(value, &bake->options.backFaces))
      fail(PPRT_ERROR_INVALID_ARGUMENT, "bake option 'back_faces' must be 'shading' or 'winding', got '" + std::string(value) + "'");
  } else
    fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown bake string option '" + n + "' (known: checkpoint, back_faces)");
  bake->committed = false;
  PPRT_CATCH
}

PPRTError pprtGetBakeString(PPRTBake bake, const char* name, const char** value) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  std::lock_guard<std::mutex> g(bake->lock);
  if (n == "checkpoint") *value = bake->options.checkpoint.c_str();
  else if (n == "back_faces") *value = backFaceRuleName(bake->options.backFaces);
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown bake string option '" + n + "' (known: checkpoint, back_faces)");
  PPRT_CATCH
}

PPRTError pprtSetBakeLevelCallback(PPRTBake bake, PPRTLevelCallback callback, void* user) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  std::lock_guard<std::mutex> g(bake->lock);
  bake->levelCallback = callback;
  bake->levelUser = user;
  PPRT_CATCH
}

PPRTError pprtSetBakeProgressCallback(PPRTBake bake, PPRTProgressCallback callback, void* user) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  std::lock_guard<std::mutex> g(bake->lock);
  bake->progressCallback = callback;
  bake->progressUser = user;
  PPRT_CATCH
}

// What runBake would reject or silently ignore, named (the setters check each value alone).
static void validateBakeOptions(const BakeOptions& o) {
  if (o.level < 0 || o.level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel) + ", got " + std::to_string(o.level));
  if (!o.progressive) {
    if (o.overlap == 1)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "overlap = 1 needs progressive = 1 (it traces level r+1 while level r is shaded)");
    if (!o.checkpoint.empty())
      fail(PPRT_ERROR_INVALID_ARGUMENT, "checkpoint needs progressive = 1 (checkpoints are written per published level)");
    if (o.resume) fail(PPRT_ERROR_INVALID_ARGUMENT, "resume needs progressive = 1 and a checkpoint prefix");
  }
  if (o.resume && o.checkpoint.empty())
    fail(PPRT_ERROR_INVALID_ARGUMENT, "resume = 1 needs the string option checkpoint (the prefix to resume from)");
  if (!(o.maxMemory >= 0)) fail(PPRT_ERROR_INVALID_ARGUMENT, "max_memory must be >= 0 (0 = 80% of physical memory)");
  if (!(o.threshold >= 0)) fail(PPRT_ERROR_INVALID_ARGUMENT, "threshold must be >= 0");
}

PPRTError pprtCommitBake(PPRTBake bake) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  std::lock_guard<std::mutex> g(bake->lock);
  bake->committed = false;
  validateBakeOptions(bake->options);
  bake->committed = true;
  bake->everCommitted = true;
  PPRT_CATCH
}

PPRTError pprtExecuteBake(PPRTBake bake, PPRTTransport* transport) {
  PPRT_TRY(deviceOf(bake))
  PPRT_CHECK_NULL(bake, "bake");
  PPRT_CHECK_NULL(transport, "transport (out)");
  // A snapshot of everything the run reads, taken under the bake's lock: the options and callbacks
  // as committed, the scene as it is now. The lock is not held while the bake runs, so callbacks
  // and other threads may use the bake (an option change un-commits it for the next execute).
  BakeOptions options;
  PPRTLevelCallback levelCallback;
  void* levelUser;
  PPRTProgressCallback progressCallback;
  void* progressUser;
  {
    std::lock_guard<std::mutex> g(bake->lock);
    if (!bake->committed)
      fail(PPRT_ERROR_INVALID_OPERATION, bake->everCommitted
                                             ? "bake options changed since pprtCommitBake (commit again)"
                                             : "bake not committed (call pprtCommitBake)");
    if (bake->executing)
      fail(PPRT_ERROR_INVALID_OPERATION, "bake already executing on another thread (one execute per bake at a time)");
    bake->executing = true;
    options = bake->options;
    levelCallback = bake->levelCallback;
    levelUser = bake->levelUser;
    progressCallback = bake->progressCallback;
    progressUser = bake->progressUser;
  }
  retainHandle(bake);  // a release on another thread, or in a callback, waits for the run
  struct Finish {
    PPRTBake b;
    ~Finish() {
      {
        std::lock_guard<std::mutex> g(b->lock);
        b->executing = false;
      }
      releaseHandle(b);
    }
  } finish{bake};
  PPRTDevice device = bake->scene->device;
  const std::shared_ptr<const SceneData> scene = bake->scene->snapshot();
  BakeCallbacks cb;
  if (levelCallback) {
    cb.onLevel = [levelCallback, levelUser, device](const std::shared_ptr<Transport>& t, const LevelReport& r) {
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
      int keepGoing = 0;
      try {
        keepGoing = levelCallback(levelUser, h, &info);
      } catch (...) {
        releaseHandle(h);
        throw;
      }
      releaseHandle(h);
      return keepGoing != 0;
    };
  }
  if (progressCallback) {
    cb.onProgress = [progressCallback, progressUser](int level, const char* stage, double done, double total) {
      return progressCallback(progressUser, level, stage, done, total) != 0;
    };
  }
  cb.live = &bake->live;
  bake->live.raysTraced = 0;
  bake->live.bounce = 0;
  bake->live.bounceCap = options.bounces;
  BakeResult result = runBake(device->device, scene, options, cb);
  {
    std::lock_guard<std::mutex> g(bake->lock);
    bake->report = result.reportJson;
  }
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
  std::lock_guard<std::mutex> g(bake->lock);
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
  else if (n == "compact") *value = t.compact() ? 1 : 0;
  else if (n == "coefficients") *value = int64_t(t.compact() ? t.haar->kept() : t.floatCount());
  else if (n == "bytes") *value = int64_t(t.storedBytes());
  else
    fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown transport value '" + n +
                                          "' (known: vertices, cells, level, channels, bounces, triangles, compact, "
                                          "coefficients, bytes)");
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
  if (transport->transport->compact())
    fail(PPRT_ERROR_INVALID_OPERATION, "a compact transport has no dense buffer (pprtReadTransport reconstructs it)");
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
  committedDevice(device);
  TransportFile f = readTransportFile(path);
  std::shared_ptr<Transport> t;
  if (f.haar) {
    t = std::make_shared<Transport>(device->device, f.haar);
  } else {
    t = std::make_shared<Transport>(device->device, f.vertexCount, f.level, f.channels);
    t->write(f.transport.data());
    std::vector<float>().swap(f.transport);
  }
  t->bounces = f.bounces;
  t->positions = std::move(f.positions);
  t->normals = std::move(f.normals);
  t->triangles = std::move(f.triangles);
  t->report = std::move(f.report);
  *transport = wrapTransport(device, t);
  PPRT_CATCH
}

PPRTError pprtCompressTransport(PPRTTransport transport, const char* budget, double value, PPRTTransport* compact) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(budget, "budget");
  PPRT_CHECK_NULL(compact, "compact (out)");
  HaarBudget b;
  const std::string kind = budget;
  if (kind == "keep") b.kind = HaarBudget::Kind::Keep;
  else if (kind == "error") b.kind = HaarBudget::Kind::Error;
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown budget '" + kind + "' (known: keep, error)");
  b.value = value;
  *compact = wrapTransport(transport->device, compressTransport(*transport->transport, b));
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
  committedDevice(device);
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
  if (n != "layout") fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown environment string option '" + n + "' (known: layout)");
  EnvLayout l;
  parseEnvLayout(value, &l);  // validates the name
  std::lock_guard<std::mutex> g(env->lock);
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
  std::lock_guard<std::mutex> g(env->lock);
  if (n == "rotate") env->rotate = value;
  else if (n == "scale") {
    if (value < 0) fail(PPRT_ERROR_INVALID_ARGUMENT, "scale must be >= 0");
    env->scale = value;
  } else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown environment float option '" + n + "' (known: rotate, scale)");
  env->committed = false;
  PPRT_CATCH
}

PPRTError pprtGetEnvironmentFloat(PPRTEnvironment env, const char* name, double* value) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  std::lock_guard<std::mutex> g(env->lock);
  if (n == "rotate") *value = env->rotate;
  else if (n == "scale") *value = env->scale;
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown environment float option '" + n + "' (known: rotate, scale)");
  PPRT_CATCH
}

PPRTError pprtCommitEnvironment(PPRTEnvironment env) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  std::string spec, layout;
  double rotate, scale;
  {
    std::lock_guard<std::mutex> g(env->lock);
    spec = env->spec;
    layout = env->layout;
    rotate = env->rotate;
    scale = env->scale;
  }
  // Read without the lock (a file can take a while); published only if nothing changed meanwhile.
  auto map = std::make_shared<EnvironmentMap>(loadEnvironment(spec, layout));
  map->rotateDegrees = rotate;
  map->scale = scale;
  std::lock_guard<std::mutex> g(env->lock);
  if (env->layout != layout || env->rotate != rotate || env->scale != scale)
    fail(PPRT_ERROR_INVALID_OPERATION, "environment options changed during pprtCommitEnvironment (commit again)");
  env->map = std::move(map);
  env->layoutUsed = envLayoutName(env->map->layout);
  env->committed = true;
  PPRT_CATCH
}

PPRTError pprtGetEnvironmentString(PPRTEnvironment env, const char* name, const char** value) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  PPRT_CHECK_NULL(name, "name");
  PPRT_CHECK_NULL(value, "value (out)");
  std::string n = name;
  std::lock_guard<std::mutex> g(env->lock);
  if (n == "layout") *value = env->layout.c_str();
  else if (n == "layout_used") {
    if (!env->committed) fail(PPRT_ERROR_INVALID_OPERATION, "environment used before pprtCommitEnvironment");
    *value = env->layoutUsed.c_str();
  } else if (n == "path") *value = env->spec.c_str();
  else fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown environment string '" + n + "' (known: layout, layout_used, path)");
  PPRT_CATCH
}

PPRTError pprtProjectEnvironment(PPRTEnvironment env, int level, float* rgb, size_t count) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  if (level < 0 || level > kMaxLevel) fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel));
  copyOut(projectEnvironment(*committedMap(env), level), rgb, count, "environment projection");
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
  std::vector<float> light = projectEnvironment(*committedMap(env), int(t.level));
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

// ---- spherical harmonics -------------------------------------------------------------------

PPRTError pprtProjectTransportSH(PPRTTransport transport, int order, float* coeffs, size_t count) {
  PPRT_TRY(deviceOf(transport))
  PPRT_CHECK_NULL(transport, "transport");
  PPRT_CHECK_NULL(coeffs, "coeffs");
  checkShOrder(order);
  const size_t expected = size_t(transport->transport->vertices) * size_t(shCount(order)) * 3;
  if (count != expected)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected vertices * order^2 * 3 = " +
                                          std::to_string(expected));
  withDenseTransport(*transport, [&](const float* dense, const Transport& t) {
    std::vector<float> out = projectTransportSH(dense, t.channels, t.vertices, int(t.level), order);
    std::memcpy(coeffs, out.data(), out.size() * sizeof(float));
  });
  PPRT_CATCH
}

PPRTError pprtProjectEnvironmentSH(PPRTEnvironment env, int order, float* rgb, size_t count) {
  PPRT_TRY(deviceOf(env))
  PPRT_CHECK_NULL(env, "environment");
  checkShOrder(order);
  copyOut(projectEnvironmentSH(*committedMap(env), order), rgb, count, "environment SH projection");
  PPRT_CATCH
}

}  // extern "C"
