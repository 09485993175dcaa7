// Header-only C++ wrapper over pprt.h: RAII references (copy retains, move steals) and pprt::check(),
// which throws pprt::Exception carrying the code and the library's message. No behaviour of its own.
#pragma once
#include <stdexcept>
#include <string>
#include <utility>

#include "pprt/pprt.h"

namespace pprt {

class Exception : public std::runtime_error {
public:
  Exception(PPRTError code, const std::string& message) : std::runtime_error(message), code_(code) {}
  PPRTError code() const { return code_; }

private:
  PPRTError code_;
};

// Throws on error with the device's last message (or the device-less one).
inline void check(PPRTError code, PPRTDevice device = nullptr) {
  if (code == PPRT_ERROR_NONE) return;
  const char* m = pprtGetLastErrorMessage(device);
  throw Exception(code, std::string(pprtGetErrorString(code)) + ": " + (m ? m : "(no message)"));
}

template <typename H, PPRTError (*Retain)(H), PPRTError (*Release)(H)>
class Ref {
public:
  Ref() = default;
  explicit Ref(H h) : h_(h) {}  // takes ownership of one reference
  Ref(const Ref& o) : h_(o.h_) {
    if (h_) Retain(h_);
  }
  Ref(Ref&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
  Ref& operator=(Ref o) noexcept {
    std::swap(h_, o.h_);
    return *this;
  }
  ~Ref() {
    if (h_) Release(h_);
  }
  H get() const { return h_; }
  explicit operator bool() const { return h_ != nullptr; }

private:
  H h_ = nullptr;
};

using DeviceRef = Ref<PPRTDevice, pprtRetainDevice, pprtReleaseDevice>;
using SceneRef = Ref<PPRTScene, pprtRetainScene, pprtReleaseScene>;
using EnvironmentRef = Ref<PPRTEnvironment, pprtRetainEnvironment, pprtReleaseEnvironment>;
using BakeRef = Ref<PPRTBake, pprtRetainBake, pprtReleaseBake>;
using TransportRef = Ref<PPRTTransport, pprtRetainTransport, pprtReleaseTransport>;

inline DeviceRef newDevice(const char* config = nullptr) {
  PPRTDevice d = nullptr;
  check(pprtNewDevice(config, &d));
  return DeviceRef(d);
}
inline SceneRef loadScene(const DeviceRef& dev, const std::string& path) {
  PPRTScene s = nullptr;
  check(pprtNewSceneFromFile(dev.get(), path.c_str(), &s), dev.get());
  return SceneRef(s);
}
inline EnvironmentRef newEnvironment(const DeviceRef& dev, const std::string& spec) {
  PPRTEnvironment e = nullptr;
  check(pprtNewEnvironment(dev.get(), spec.c_str(), &e), dev.get());
  return EnvironmentRef(e);
}
inline TransportRef loadTransport(const DeviceRef& dev, const std::string& path) {
  PPRTTransport t = nullptr;
  check(pprtLoadTransport(dev.get(), path.c_str(), &t), dev.get());
  return TransportRef(t);
}
inline int64_t transportInt(const TransportRef& t, const char* name, PPRTDevice dev) {
  int64_t v = 0;
  check(pprtGetTransportInt(t.get(), name, &v), dev);
  return v;
}

}  // namespace pprt
