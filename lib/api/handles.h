// The objects behind the C API's opaque handles. Reference counted; a child holds a reference to
// its device so handles can be released in any order. Mutable state of a handle sits behind that
// handle's own mutex: pprt.h promises every call is thread-safe.
#pragma once
#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "envmap/envmap.h"
#include "scene/scene.h"
#include "transport/bake.h"
#include "device/cl_device.h"

struct PPRTRefCounted {
  std::atomic<int> refs{1};
  virtual ~PPRTRefCounted() = default;
};

// One thread's pending error on one device (pprtGetDeviceError): the first since the last query.
struct PPRTPendingError {
  PPRTError code = PPRT_ERROR_NONE;
  std::string message;
  std::string returned;  // what the last query handed out; valid until the next query
};

struct PPRTDeviceImpl : PPRTRefCounted {
  // Options (pprtSetDevice*), read by pprtCommitDevice. Defaults come from the environment.
  std::string optDevice, optCache;
  bool optCacheSet = false;  // set through pprtSetDeviceString: must be creatable
  int64_t optThreads = 0;
  bool optVerbose = false;
  struct _cl_command_queue* sharedQueue = nullptr;  // pprtNewDeviceFromCLQueue's (retained)

  // Set once by pprtCommitDevice, before `committed` is published; immutable afterwards.
  std::shared_ptr<pprt::ClDevice> device;
  std::atomic<bool> committed{false};

  std::mutex lock;  // options, commit, callback, errors, programOrigin
  PPRTErrorCallback errorCallback = nullptr;
  void* errorUser = nullptr;
  std::map<std::thread::id, PPRTPendingError> errors;
  std::string programOrigin;  // pprtGetDeviceString("program")'s storage
  ~PPRTDeviceImpl() override;
};

struct PPRTSceneImpl : PPRTRefCounted {
  PPRTDevice device = nullptr;
  std::mutex lock;
  // Immutable once published: setting albedo swaps in a new one, so a running bake keeps its own.
  std::shared_ptr<const pprt::SceneData> scene;
  std::shared_ptr<const pprt::SceneData> snapshot() {
    std::lock_guard<std::mutex> g(lock);
    return scene;
  }
  ~PPRTSceneImpl() override;
};

struct PPRTEnvironmentImpl : PPRTRefCounted {
  PPRTDevice device = nullptr;
  std::mutex lock;  // every field below
  std::string spec, layout = "auto", layoutUsed;
  double rotate = 0, scale = 1;
  bool committed = false;
  std::shared_ptr<const pprt::EnvironmentMap> map;
  ~PPRTEnvironmentImpl() override;
};

struct PPRTBakeImpl : PPRTRefCounted {
  PPRTScene scene = nullptr;
  std::mutex lock;  // every field below but `live` (atomics)
  pprt::BakeOptions options;
  bool committed = false;  // cleared by every option change
  bool everCommitted = false;
  bool executing = false;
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
