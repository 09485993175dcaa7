// Header-only C++17 wrapper over pprt.h in the shape of oidn.hpp: one reference class per handle
// (copy retains, move steals), typed set/get/commit methods, and pprt::Exception carrying the code
// and the library's message for every failed call. No behaviour of its own beyond that; the
// ownership and thread-safety rules are pprt.h's.
#pragma once
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "pprt/pprt.h"

namespace pprt {

class Exception : public std::runtime_error {
public:
  Exception(PPRTError code, const std::string& message) : std::runtime_error(message), code_(code) {}
  PPRTError code() const { return code_; }

private:
  PPRTError code_;
};

// Throws on error, with the message the failed call left for this thread on the device (or, where
// the call had no valid device, on the NULL device).
inline void check(PPRTError code, PPRTDevice device = nullptr) {
  if (code == PPRT_ERROR_NONE) return;
  const char* m = nullptr;
  if (device) pprtGetDeviceError(device, &m);
  std::string text = m ? m : "";
  if (text.empty()) {
    pprtGetDeviceError(nullptr, &m);
    text = m ? m : "(no message)";
  }
  throw Exception(code, std::string(pprtGetErrorString(code)) + ": " + text);
}

// A counted reference to a handle. dev is the handle's device, where its errors are kept.
template <typename H, PPRTError (*Retain)(H), PPRTError (*Release)(H)>
class Ref {
public:
  Ref() = default;
  explicit Ref(H h, PPRTDevice dev = nullptr) : h_(h), dev_(dev) {  // takes ownership of one reference
    if constexpr (std::is_same_v<H, PPRTDevice>) dev_ = h;
  }
  Ref(const Ref& o) : h_(o.h_), dev_(o.dev_) {
    if (h_) Retain(h_);
  }
  Ref(Ref&& o) noexcept : h_(std::exchange(o.h_, nullptr)), dev_(std::exchange(o.dev_, nullptr)) {}
  Ref& operator=(Ref o) noexcept {
    std::swap(h_, o.h_);
    std::swap(dev_, o.dev_);
    return *this;
  }
  ~Ref() {
    if (h_) Release(h_);
  }
  H get() const { return h_; }
  H getHandle() const { return h_; }
  PPRTDevice device() const { return dev_; }
  explicit operator bool() const { return h_ != nullptr; }
  // Gives up ownership of the reference without releasing it.
  H detach() {
    dev_ = nullptr;
    return std::exchange(h_, nullptr);
  }

protected:
  void check(PPRTError e) const { pprt::check(e, dev_); }
  H h_ = nullptr;
  PPRTDevice dev_ = nullptr;
};

class EnvironmentRef : public Ref<PPRTEnvironment, pprtRetainEnvironment, pprtReleaseEnvironment> {
public:
  using Ref::Ref;
  using Ref::get;  // the handle; get<T>(name) reads an option
  void set(const char* name, double value) { check(pprtSetEnvironmentFloat(h_, name, value)); }
  void set(const char* name, const std::string& value) { check(pprtSetEnvironmentString(h_, name, value.c_str())); }
  void set(const char* name, const char* value) { check(pprtSetEnvironmentString(h_, name, value)); }
  // T: double or std::string.
  template <typename T> T get(const char* name) const {
    if constexpr (std::is_same_v<T, std::string>) {
      const char* v = nullptr;
      check(pprtGetEnvironmentString(h_, name, &v));
      return v ? v : "";
    } else {
      double v = 0;
      check(pprtGetEnvironmentFloat(h_, name, &v));
      return T(v);
    }
  }
  void commit() { check(pprtCommitEnvironment(h_)); }
  // Mean radiance of each level-r cell, [cell][rgb].
  std::vector<float> project(int level) const {
    std::vector<float> rgb(size_t(3) * 6 * (size_t(1) << (2 * level)));
    check(pprtProjectEnvironment(h_, level, rgb.data(), rgb.size()));
    return rgb;
  }
  // SH coefficients of the map, order^2 * 3 floats, [i][rgb] (pprtProjectEnvironmentSH).
  std::vector<float> projectSH(int order) const {
    std::vector<float> rgb(order >= 0 ? size_t(order) * size_t(order) * 3 : 0);
    check(pprtProjectEnvironmentSH(h_, order, rgb.data(), rgb.size()));
    return rgb;
  }
};

class TransportRef : public Ref<PPRTTransport, pprtRetainTransport, pprtReleaseTransport> {
public:
  using Ref::Ref;
  using Ref::get;  // the handle; get<T>(name) reads an option
  int64_t getInt(const char* name) const {
    int64_t v = 0;
    check(pprtGetTransportInt(h_, name, &v));
    return v;
  }
  // channels * vertices * cells floats, [channel][vertex][cell].
  std::vector<float> read() const {
    std::vector<float> v(size_t(getInt("channels") * getInt("vertices") * getInt("cells")));
    check(pprtReadTransport(h_, v.data(), v.size()));
    return v;
  }
  // Per-vertex RGB radiance under a committed environment (3 * vertices floats).
  std::vector<float> relight(const EnvironmentRef& env) const {
    std::vector<float> rgb(size_t(3 * getInt("vertices")));
    check(pprtRelight(h_, env.get(), rgb.data(), rgb.size()));
    return rgb;
  }
  // The same from cell radiance ([cell][rgb], 3 * cells floats).
  std::vector<float> relight(const std::vector<float>& light) const {
    std::vector<float> rgb(size_t(3 * getInt("vertices")));
    check(pprtRelightArray(h_, light.data(), light.size(), rgb.data(), rgb.size()));
    return rgb;
  }
  // SH transfer, vertices * order^2 * 3 floats, [vertex][i][rgb] (pprtProjectTransportSH).
  std::vector<float> projectSH(int order) const {
    std::vector<float> v(order >= 0 ? size_t(getInt("vertices")) * size_t(order) * size_t(order) * 3 : 0);
    check(pprtProjectTransportSH(h_, order, v.data(), v.size()));
    return v;
  }
  void save(const std::string& path) const { check(pprtSaveTransport(h_, path.c_str())); }
  // A compact (Haar) copy: budget "keep" (mean coefficients per vertex and channel) or "error".
  TransportRef compress(const char* budget, double value) const {
    PPRTTransport c = nullptr;
    check(pprtCompressTransport(h_, budget, value, &c));
    return TransportRef(c, dev_);
  }
  void saveRadiancePLY(const std::vector<float>& rgb, const std::string& path) const {
    check(pprtSaveRadiancePLY(h_, rgb.data(), rgb.size(), path.c_str()));
  }
  std::vector<float> getFloats(const char* name) const {
    std::vector<float> v(size_t(3 * getInt("vertices")));
    check(pprtGetTransportFloats(h_, name, v.data(), v.size()));
    return v;
  }
  std::vector<uint32_t> triangles() const {
    std::vector<uint32_t> v(size_t(3 * getInt("triangles")));
    check(pprtGetTransportTriangles(h_, v.data(), v.size()));
    return v;
  }
  struct _cl_mem* clBuffer() const {
    struct _cl_mem* b = nullptr;
    check(pprtGetTransportCLBuffer(h_, &b));
    return b;
  }
  std::string report() const {
    const char* j = nullptr;
    check(pprtGetTransportReport(h_, &j));
    return j ? j : "";
  }
};

class BakeRef : public Ref<PPRTBake, pprtRetainBake, pprtReleaseBake> {
public:
  // Return false to cancel the bake (execute() then throws PPRT_ERROR_CANCELLED). An exception
  // thrown by a callback cancels the bake and is rethrown by execute().
  using LevelFunction = std::function<bool(const TransportRef&, const PPRTLevelInfo&)>;
  using ProgressFunction = std::function<bool(int level, const char* stage, double done, double total)>;

  using Ref::get;  // the handle; get<T>(name) reads an option
  BakeRef() = default;
  explicit BakeRef(PPRTBake h, PPRTDevice dev = nullptr) : Ref(h, dev), state_(std::make_shared<State>()) {
    state_->dev = dev;
  }

  void set(const char* name, int64_t value) { check(pprtSetBakeInt(h_, name, value)); }
  void set(const char* name, int value) { check(pprtSetBakeInt(h_, name, value)); }
  void set(const char* name, bool value) { check(pprtSetBakeInt(h_, name, value ? 1 : 0)); }
  void set(const char* name, double value) { check(pprtSetBakeFloat(h_, name, value)); }
  void set(const char* name, const char* value) { check(pprtSetBakeString(h_, name, value)); }
  void set(const char* name, const std::string& value) { check(pprtSetBakeString(h_, name, value.c_str())); }
  // T: an integer type, bool, double or std::string.
  template <typename T> T get(const char* name) const {
    if constexpr (std::is_same_v<T, std::string>) {
      const char* v = nullptr;
      check(pprtGetBakeString(h_, name, &v));
      return v ? v : "";
    } else if constexpr (std::is_floating_point_v<T>) {
      double v = 0;
      check(pprtGetBakeFloat(h_, name, &v));
      return T(v);
    } else {
      int64_t v = 0;
      check(pprtGetBakeInt(h_, name, &v));
      if constexpr (std::is_same_v<T, bool>) return v != 0;
      else return T(v);
    }
  }
  // The functions live as long as this reference or a copy of it; unset them before the last
  // BakeRef goes if the handle is shared further.
  void setLevelCallback(LevelFunction f) {
    state_->level = std::move(f);
    check(pprtSetBakeLevelCallback(h_, state_->level ? &State::onLevel : nullptr, state_.get()));
  }
  void setProgressCallback(ProgressFunction f) {
    state_->progress = std::move(f);
    check(pprtSetBakeProgressCallback(h_, state_->progress ? &State::onProgress : nullptr, state_.get()));
  }
  void commit() { check(pprtCommitBake(h_)); }
  // The final level's transport.
  TransportRef execute() {
    PPRTTransport t = nullptr;
    state_->error = nullptr;
    PPRTError e = pprtExecuteBake(h_, &t);
    if (state_->error) {
      pprtGetDeviceError(dev_, nullptr);  // the CANCELLED the callback's exception caused
      std::rethrow_exception(std::exchange(state_->error, nullptr));
    }
    check(e);
    return TransportRef(t, dev_);
  }
  PPRTBakeProgress progress() const {
    PPRTBakeProgress p{};
    check(pprtGetBakeProgress(h_, &p));
    return p;
  }
  std::string report() const {
    const char* j = nullptr;
    check(pprtGetBakeReport(h_, &j));
    return j ? j : "";
  }

private:
  struct State {
    PPRTDevice dev = nullptr;
    LevelFunction level;
    ProgressFunction progress;
    std::exception_ptr error;
    static int onLevel(void* user, PPRTTransport t, const PPRTLevelInfo* info) {
      auto* s = static_cast<State*>(user);
      try {
        pprtRetainTransport(t);
        return s->level(TransportRef(t, s->dev), *info) ? 1 : 0;
      } catch (...) {
        s->error = std::current_exception();  // no exception crosses the C library
        return 0;
      }
    }
    static int onProgress(void* user, int level, const char* stage, double done, double total) {
      auto* s = static_cast<State*>(user);
      try {
        return s->progress(level, stage, done, total) ? 1 : 0;
      } catch (...) {
        s->error = std::current_exception();
        return 0;
      }
    }
  };
  std::shared_ptr<State> state_;
};

class SceneRef : public Ref<PPRTScene, pprtRetainScene, pprtReleaseScene> {
public:
  using Ref::Ref;
  using Ref::get;  // the handle; get<T>(name) reads an option
  void setAlbedo(float r, float g, float b) { check(pprtSetSceneAlbedo(h_, r, g, b)); }
  void setVertexAlbedo(const std::vector<float>& rgb) {
    if (rgb.size() != size_t(3 * getInt("vertices")))
      throw Exception(PPRT_ERROR_INVALID_ARGUMENT, "PPRT_ERROR_INVALID_ARGUMENT: vertex albedo needs 3 * vertices floats");
    check(pprtSetSceneVertexAlbedo(h_, rgb.data()));
  }
  int64_t getInt(const char* name) const {
    int64_t v = 0;
    check(pprtGetSceneInt(h_, name, &v));
    return v;
  }
  // "positions", "normals", "albedo": 3 * vertices floats.
  std::vector<float> getFloats(const char* name) const {
    std::vector<float> v(size_t(3 * getInt("vertices")));
    check(pprtGetSceneFloats(h_, name, v.data(), v.size()));
    return v;
  }
  BakeRef newBake() const {
    PPRTBake b = nullptr;
    check(pprtNewBake(h_, &b));
    return BakeRef(b, dev_);
  }
};

class DeviceRef : public Ref<PPRTDevice, pprtRetainDevice, pprtReleaseDevice> {
public:
  using Ref::Ref;
  using Ref::get;  // the handle; get<T>(name) reads an option
  void set(const char* name, int64_t value) { check(pprtSetDeviceInt(h_, name, value)); }
  void set(const char* name, int value) { check(pprtSetDeviceInt(h_, name, value)); }
  void set(const char* name, bool value) { check(pprtSetDeviceBool(h_, name, value ? 1 : 0)); }
  void set(const char* name, const char* value) { check(pprtSetDeviceString(h_, name, value)); }
  void set(const char* name, const std::string& value) { check(pprtSetDeviceString(h_, name, value.c_str())); }
  // T: an integer type, bool or std::string.
  template <typename T> T get(const char* name) const {
    if constexpr (std::is_same_v<T, std::string>) {
      const char* v = nullptr;
      check(pprtGetDeviceString(h_, name, &v));
      return v ? v : "";
    } else if constexpr (std::is_same_v<T, bool>) {
      int v = 0;
      check(pprtGetDeviceBool(h_, name, &v));
      return v != 0;
    } else {
      int64_t v = 0;
      check(pprtGetDeviceInt(h_, name, &v));
      return T(v);
    }
  }
  void commit() { check(pprtCommitDevice(h_)); }
  // The calling thread's first error since the last query (cleared); message: NULL when none.
  PPRTError getError(const char** message = nullptr) const { return pprtGetDeviceError(h_, message); }
  void setErrorCallback(PPRTErrorCallback callback, void* user) { check(pprtSetDeviceErrorCallback(h_, callback, user)); }
  struct _cl_command_queue* clQueue() const {
    struct _cl_command_queue* q = nullptr;
    check(pprtGetDeviceCLQueue(h_, &q));
    return q;
  }

  SceneRef newScene(const std::string& path) const {
    PPRTScene s = nullptr;
    check(pprtNewSceneFromFile(h_, path.c_str(), &s));
    return SceneRef(s, h_);
  }
  // positions: 3 per vertex; triangles: 3 indices each; normals: empty or 3 per vertex.
  SceneRef newScene(const std::vector<float>& positions, const std::vector<uint32_t>& triangles,
                    const std::vector<float>& normals = {}) const {
    PPRTScene s = nullptr;
    check(pprtNewSceneFromArrays(h_, positions.data(), positions.size() / 3, triangles.data(), triangles.size() / 3,
                                 normals.empty() ? nullptr : normals.data(), &s));
    return SceneRef(s, h_);
  }
  // Not committed: set options, then commit() (a file is read on commit).
  EnvironmentRef newEnvironment(const std::string& spec) const {
    PPRTEnvironment e = nullptr;
    check(pprtNewEnvironment(h_, spec.c_str(), &e));
    return EnvironmentRef(e, h_);
  }
  TransportRef loadTransport(const std::string& path) const {
    PPRTTransport t = nullptr;
    check(pprtLoadTransport(h_, path.c_str(), &t));
    return TransportRef(t, h_);
  }
};

// A new, uncommitted device (as oidn::newDevice): set options, then commit().
inline DeviceRef newDevice() {
  PPRTDevice d = nullptr;
  check(pprtNewDevice(&d));
  return DeviceRef(d);
}
// A new, uncommitted device on a caller's OpenCL queue.
inline DeviceRef newDevice(struct _cl_command_queue* queue) {
  PPRTDevice d = nullptr;
  check(pprtNewDeviceFromCLQueue(queue, &d));
  return DeviceRef(d);
}

// Shorthands of the command-line tool.
inline SceneRef loadScene(const DeviceRef& dev, const std::string& path) { return dev.newScene(path); }
inline EnvironmentRef newEnvironment(const DeviceRef& dev, const std::string& spec) { return dev.newEnvironment(spec); }
inline TransportRef loadTransport(const DeviceRef& dev, const std::string& path) { return dev.loadTransport(path); }
inline int64_t transportInt(const TransportRef& t, const char* name, PPRTDevice dev) {
  int64_t v = 0;
  check(pprtGetTransportInt(t.get(), name, &v), dev);
  return v;
}

}  // namespace pprt
