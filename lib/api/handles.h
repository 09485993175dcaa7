// The objects behind the C API's opaque handles. Reference counted; a child holds a reference to
// its device so handles can be released in any order.
#pragma once
#include <atomic>
#include <memory>
#include <string>

#include "envmap/envmap.h"
#include "scene/scene.h"
#include "transport/bake.h"
#include "device/cl_device.h"

struct PPRTRefCounted {
  std::atomic<int> refs{1};
  virtual ~PPRTRefCounted() = default;
};

struct PPRTDeviceImpl : PPRTRefCounted {
  std::shared_ptr<pprt::ClDevice> device;
  PPRTErrorCallback errorCallback = nullptr;
  void* errorUser = nullptr;
  std::string programOrigin;  // pprtGetDeviceString("program")'s storage
};

struct PPRTSceneImpl : PPRTRefCounted {
  PPRTDevice device = nullptr;
  std::shared_ptr<pprt::SceneData> scene;
  ~PPRTSceneImpl() override;
};

struct PPRTEnvironmentImpl : PPRTRefCounted {
  PPRTDevice device = nullptr;
  std::string spec, layout = "auto", layoutUsed;
  double rotate = 0, scale = 1;
  bool committed = false;
  std::shared_ptr<pprt::EnvironmentMap> map;
  ~PPRTEnvironmentImpl() override;
};

struct PPRTBakeImpl : PPRTRefCounted {
  PPRTScene scene = nullptr;
  pprt::BakeOptions options;
  bool committed = false;
  PPRTLevelCallback levelCallback = nullptr;
  void* levelUser = nullptr;
  PPRTProgressCallback progressCallback = nullptr;
  void* progressUser = nullptr;
  std::string report;
  pprt::BakeLive live;
  ~PPRTBakeImpl() override;
};

struct PPRTTransportImpl : PPRTRefCounted {
  PPRTDevice device = nullptr;
  std::shared_ptr<pprt::Transport> transport;
  ~PPRTTransportImpl() override;
};
