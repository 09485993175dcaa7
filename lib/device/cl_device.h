// The OpenCL + Embree device behind a PPRTDevice: context, queue, built program, Embree device.
#pragma once
#include <CL/cl.h>
#include <embree3/rtcore.h>

#include <condition_variable>
#include <functional>
#include <future>
#include <map>
#include <mutex>
#include <string>

#include "core/common.h"
#include "device/opencl.h"

namespace pprt {

class ClDevice {
public:
  // config: parsed "key=value,..." (device, threads, verbose, cache). queue: a caller's queue or null.
  // cache: the folder of built program binaries ("off": none); default $PPRT_CACHE_DIR, else
  // $XDG_CACHE_HOME/pprt, else ~/.cache/pprt.
  ClDevice(const std::map<std::string, std::string>& config, cl_command_queue queue);
  ~ClDevice();
  ClDevice(const ClDevice&) = delete;
  ClDevice& operator=(const ClDevice&) = delete;

  cl_context context() const { return context_; }
  cl_command_queue queue() const { return queue_; }
  cl_device_id device() const { return device_; }
  RTCDevice embree() const { return embree_; }
  int threads() const { return threads_; }
  bool verbose() const { return verbose_; }
  const std::string& name() const { return name_; }
  const std::string& platformName() const { return platformName_; }
  const std::string& version() const { return version_; }
  bool isPocl() const { return isPocl_; }
  // The OpenCL device runs on the host's cores (PoCL's CPU device): the cores Embree traces on.
  bool isCpu() const { return isCpu_; }

  // A kernel of the library's program (built in the background from device creation on, so the
  // build overlaps scene loading and BVH construction). Kernels are cached; callers hold lock().
  cl_kernel kernel(const std::string& name);
  // Waits for the program build; throws KERNEL_BUILD with the log on failure.
  void waitForProgram();
  // Where the program came from, once built: "binary cache" or "source".
  std::string programOrigin();
  std::mutex& lock() { return lock_; }

  // Embree errors land here; the API layer fetches and clears them.
  std::string takeEmbreeError();

private:
  void buildProgram();
  cl_program loadCachedProgram(const std::string& path, const std::string& key);
  void saveProgramBinary(cl_program program, const std::string& path, const std::string& key);
  cl_platform_id platform_ = nullptr;
  cl_device_id device_ = nullptr;
  cl_context context_ = nullptr;
  cl_command_queue queue_ = nullptr;
  RTCDevice embree_ = nullptr;
  int threads_ = 0;
  bool verbose_ = false;
  bool isPocl_ = false;
  bool isCpu_ = true;
  std::string name_, platformName_, version_;
  std::mutex lock_;
  std::mutex programLock_;
  std::future<void> programBuild_;
  std::condition_variable programReady_;
  bool programDone_ = false;  // program_ or buildError_ is set
  cl_program program_ = nullptr;
  std::string buildError_, programOrigin_, cacheDir_;
  std::string pendingCachePath_, pendingCacheKey_;  // a source build's binary, written on destruction
  std::map<std::string, cl_kernel> kernels_;
  std::mutex embreeErrorLock_;
  std::string embreeError_;
  friend void embreeErrorCallback(void*, RTCError, const char*);
};

// Sources of the library's kernels, embedded at build time (or read from $PPRT_KERNEL_DIR).
const char* embeddedKernelSource(const std::string& name);

} // namespace pprt
