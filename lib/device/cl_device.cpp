#include "device/cl_device.h"

#include <zlib.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "core/sysinfo.h"
#include "io/pprt_file.h"
#include "pprt/pprt_version.h"

namespace pprt {

// Program sources in build order; pprt_shared.h comes first so the .cl files need no include path.
static const char* const kKernelFiles[] = {"pprt_shared.h", "ds.cl", "ir.cl", "relight.cl"};

static std::string deviceInfoString(cl_device_id d, cl_device_info what) {
  size_t n = 0;
  clGetDeviceInfo(d, what, 0, nullptr, &n);
  std::string s(n, '\0');
  clGetDeviceInfo(d, what, n, &s[0], nullptr);
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

static std::string platformInfoString(cl_platform_id p, cl_platform_info what) {
  size_t n = 0;
  clGetPlatformInfo(p, what, 0, nullptr, &n);
  std::string s(n, '\0');
  clGetPlatformInfo(p, what, n, &s[0], nullptr);
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

void embreeErrorCallback(void* user, RTCError code, const char* message) {
  auto* dev = static_cast<ClDevice*>(user);
  std::lock_guard<std::mutex> g(dev->embreeErrorLock_);
  dev->embreeError_ = std::string("Embree error ") + std::to_string(int(code)) + ": " + (message ? message : "");
}

std::string ClDevice::takeEmbreeError() {
  std::lock_guard<std::mutex> g(embreeErrorLock_);
  std::string s;
  s.swap(embreeError_);
  return s;
}

struct DeviceCandidate {
  cl_platform_id platform;
  cl_device_id device;
  std::string name, platform_name;
  cl_device_type type;
};

static std::vector<DeviceCandidate> listDevices() {
  cl_uint np = 0;
  cl_int s = clGetPlatformIDs(0, nullptr, &np);
  if (s != CL_SUCCESS || np == 0)
    fail(PPRT_ERROR_UNSUPPORTED_DEVICE,
         "no OpenCL platform found (is an ICD such as pocl-opencl-icd installed? " + std::string(clErrorName(s)) + ")");
  std::vector<cl_platform_id> platforms(np);
  clGetPlatformIDs(np, platforms.data(), nullptr);
  std::vector<DeviceCandidate> out;
  for (cl_platform_id p : platforms) {
    cl_uint nd = 0;
    if (clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, 0, nullptr, &nd) != CL_SUCCESS || nd == 0) continue;
    std::vector<cl_device_id> devs(nd);
    clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, nd, devs.data(), nullptr);
    for (cl_device_id d : devs) {
      cl_device_type type = 0;
      clGetDeviceInfo(d, CL_DEVICE_TYPE, sizeof type, &type, nullptr);
      out.push_back({p, d, deviceInfoString(d, CL_DEVICE_NAME), platformInfoString(p, CL_PLATFORM_NAME), type});
    }
  }
  if (out.empty()) fail(PPRT_ERROR_UNSUPPORTED_DEVICE, "no OpenCL device found on any platform");
  return out;
}

ClDevice::ClDevice(const std::map<std::string, std::string>& config, cl_command_queue queue) {
  auto get = [&](const char* key, const std::string& def) {
    auto it = config.find(key);
    return it == config.end() ? def : it->second;
  };
  verbose_ = get("verbose", "0") != "0";
  {
    const char* env = std::getenv("PPRT_CACHE_DIR");
    const char* xdg = std::getenv("XDG_CACHE_HOME");
    const char* home = std::getenv("HOME");
    std::string def = env ? env : xdg && *xdg ? std::string(xdg) + "/pprt" : home && *home ? std::string(home) + "/.cache/pprt" : "";
    cacheDir_ = get("cache", def);
    if (cacheDir_ == "off") cacheDir_.clear();
  }
  threads_ = std::atoi(get("threads", "0").c_str());
  if (threads_ <= 0) threads_ = hardwareThreads();

  if (queue) {
    checkCL(clRetainCommandQueue(queue), "clRetainCommandQueue");
    queue_ = queue;
    checkCL(clGetCommandQueueInfo(queue, CL_QUEUE_CONTEXT, sizeof context_, &context_, nullptr), "clGetCommandQueueInfo");
    checkCL(clGetCommandQueueInfo(queue, CL_QUEUE_DEVICE, sizeof device_, &device_, nullptr), "clGetCommandQueueInfo");
    checkCL(clRetainContext(context_), "clRetainContext");
    checkCL(clGetDeviceInfo(device_, CL_DEVICE_PLATFORM, sizeof platform_, &platform_, nullptr), "clGetDeviceInfo");
  } else {
    std::vector<DeviceCandidate> all = listDevices();
    const char* envDev = std::getenv("PPRT_DEVICE");
    std::string want = get("device", envDev ? envDev : "");
    const DeviceCandidate* chosen = nullptr;
    if (want.empty()) {
      for (auto& c : all)
        if (c.platform_name.find("Portable Computing Language") != std::string::npos && (c.type & CL_DEVICE_TYPE_CPU)) {
          chosen = &c;
          break;
        }
      if (!chosen) chosen = &all[0];
    } else {
      char* end = nullptr;
      long idx = std::strtol(want.c_str(), &end, 10);
      if (end && *end == '\0' && idx >= 0 && size_t(idx) < all.size()) chosen = &all[size_t(idx)];
      for (size_t i = 0; !chosen && i < all.size(); ++i)
        if (all[i].name.find(want) != std::string::npos || all[i].platform_name.find(want) != std::string::npos ||
            (want == "cpu" && (all[i].type & CL_DEVICE_TYPE_CPU)) || (want == "gpu" && (all[i].type & CL_DEVICE_TYPE_GPU)))
          chosen = &all[i];
      if (!chosen) {
        std::string list;
        for (size_t i = 0; i < all.size(); ++i)
          list += "\n  " + std::to_string(i) + ": " + all[i].name + " (" + all[i].platform_name + ")";
        fail(PPRT_ERROR_UNSUPPORTED_DEVICE, "no OpenCL device matches '" + want + "' ($PPRT_DEVICE or the device option \"device\"); devices:" + list);
      }
    }
    platform_ = chosen->platform;
    device_ = chosen->device;
    cl_int s = CL_SUCCESS;
    cl_context_properties props[] = {CL_CONTEXT_PLATFORM, cl_context_properties(platform_), 0};
    context_ = clCreateContext(props, 1, &device_, nullptr, nullptr, &s);
    checkCL(s, "clCreateContext");
    queue_ = clCreateCommandQueue(context_, device_, 0, &s);
    checkCL(s, "clCreateCommandQueue");
  }
  name_ = deviceInfoString(device_, CL_DEVICE_NAME);
  version_ = deviceInfoString(device_, CL_DEVICE_VERSION);
  platformName_ = platformInfoString(platform_, CL_PLATFORM_NAME);
  isPocl_ = platformName_.find("Portable Computing Language") != std::string::npos;
  cl_device_type type = 0;
  if (clGetDeviceInfo(device_, CL_DEVICE_TYPE, sizeof type, &type, nullptr) == CL_SUCCESS)
    isCpu_ = (type & CL_DEVICE_TYPE_CPU) != 0;

  std::string ecfg = "threads=" + std::to_string(threads_) + ",set_affinity=0";
  embree_ = rtcNewDevice(ecfg.c_str());
  if (!embree_) fail(PPRT_ERROR_EMBREE, "rtcNewDevice failed (error " + std::to_string(int(rtcGetDeviceError(nullptr))) + ")");
  rtcSetDeviceErrorFunction(embree_, embreeErrorCallback, this);

  // Build in the background: PoCL's cold build takes ~0.7 s, which a bake hides behind the BVH.
  programBuild_ = std::async(std::launch::async, [this] { buildProgram(); });
}

ClDevice::~ClDevice() {
  if (programBuild_.valid()) programBuild_.wait();
  if (queue_) clFinish(queue_);
  // A slow source build's binary (see buildProgram), fetched with the device idle.
  if (program_ && !pendingCachePath_.empty()) saveProgramBinary(program_, pendingCachePath_, pendingCacheKey_);
  for (auto& k : kernels_) clReleaseKernel(k.second);
  if (program_) clReleaseProgram(program_);
  if (queue_) clReleaseCommandQueue(queue_);
  if (context_) clReleaseContext(context_);
  if (embree_) rtcReleaseDevice(embree_);
}

static std::string readFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) fail(PPRT_ERROR_IO, "PPRT_KERNEL_DIR: cannot read " + path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

namespace {

// FNV-1a, 64 bits: two of them with different seeds name a program binary.
uint64_t fnv1a(const std::string& s, uint64_t h) {
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

std::string hex64(uint64_t v) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", (unsigned long long)v);
  return b;
}

constexpr char kBuildOptions[] = "-cl-std=CL1.2 -DPPRT_EMBEDDED=1";
constexpr char kBinaryMagic[8] = {'P', 'P', 'R', 'T', 'C', 'L', 'B', '1'};

}  // namespace

// A cached binary: magic, key length and key (everything the binary depends on, in clear), binary
// size, the binary, its CRC-32. Anything that does not match exactly is ignored (and rebuilt).
cl_program ClDevice::loadCachedProgram(const std::string& path, const std::string& key) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return nullptr;
  std::string data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  size_t at = 0;
  auto take = [&](void* dst, size_t n) {
    if (data.size() - at < n) return false;
    std::memcpy(dst, data.data() + at, n);
    at += n;
    return true;
  };
  char magic[8];
  uint64_t keyBytes = 0, binaryBytes = 0;
  if (!take(magic, 8) || std::memcmp(magic, kBinaryMagic, 8) != 0 || !take(&keyBytes, 8) || keyBytes != key.size() ||
      data.compare(at, key.size(), key) != 0)
    return nullptr;
  at += key.size();
  if (!take(&binaryBytes, 8) || binaryBytes == 0 || data.size() - at != binaryBytes + 4) return nullptr;
  const unsigned char* binary = reinterpret_cast<const unsigned char*>(data.data() + at);
  uint32_t crc = 0;
  std::memcpy(&crc, data.data() + at + binaryBytes, 4);
  if (crc32(0L, binary, uInt(binaryBytes)) != crc) return nullptr;
  cl_int s = CL_SUCCESS, binaryStatus = CL_SUCCESS;
  const size_t size = size_t(binaryBytes);
  cl_program prog = clCreateProgramWithBinary(context_, 1, &device_, &size, &binary, &binaryStatus, &s);
  if (s != CL_SUCCESS || binaryStatus != CL_SUCCESS || !prog) {
    if (prog) clReleaseProgram(prog);
    return nullptr;
  }
  if (clBuildProgram(prog, 1, &device_, kBuildOptions, nullptr, nullptr) != CL_SUCCESS) {
    clReleaseProgram(prog);
    return nullptr;
  }
  return prog;
}

// Best effort: a cache that cannot be written (read-only home, full disk) only costs the next
// process a build from source.
void ClDevice::saveProgramBinary(cl_program prog, const std::string& path, const std::string& key) {
  try {
    size_t size = 0;
    if (clGetProgramInfo(prog, CL_PROGRAM_BINARY_SIZES, sizeof size, &size, nullptr) != CL_SUCCESS || size == 0) return;
    std::vector<unsigned char> binary(size);
    unsigned char* ptr = binary.data();
    if (clGetProgramInfo(prog, CL_PROGRAM_BINARIES, sizeof ptr, &ptr, nullptr) != CL_SUCCESS) return;
    std::error_code ec;
    std::filesystem::create_directories(std::filesystem::path(path).parent_path(), ec);
    if (ec) return;
    writeAtomically(path, [&](const std::string& tmp) {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      const uint64_t keyBytes = key.size(), binaryBytes = size;
      const uint32_t crc = uint32_t(crc32(0L, binary.data(), uInt(size)));
      out.write(kBinaryMagic, 8);
      out.write(reinterpret_cast<const char*>(&keyBytes), 8);
      out.write(key.data(), std::streamsize(key.size()));
      out.write(reinterpret_cast<const char*>(&binaryBytes), 8);
      out.write(reinterpret_cast<const char*>(binary.data()), std::streamsize(size));
      out.write(reinterpret_cast<const char*>(&crc), 4);
      out.close();
      if (!out) fail(PPRT_ERROR_IO, "cannot write " + tmp);
    });
    if (verbose_) std::fprintf(stderr, "pprt: OpenCL program binary cached in %s\n", path.c_str());
  } catch (...) {
  }
}

void ClDevice::buildProgram() {
  try {
    std::vector<std::string> sources;
    const char* dir = std::getenv("PPRT_KERNEL_DIR");
    for (const char* file : kKernelFiles) {
      if (dir && *dir) {
        sources.push_back(readFile(std::string(dir) + "/" + file));
      } else {
        const char* src = embeddedKernelSource(file);
        if (!src) fail(PPRT_ERROR_KERNEL_BUILD, std::string("kernel source not embedded: ") + file);
        sources.push_back(src);
      }
    }
    const char* options = kBuildOptions;
    // The binary cache's key: everything a built program depends on.
    std::string key = std::string("pprt ") + PPRT_VERSION_STRING + "\nplatform " + platformName_ + " " +
                      platformInfoString(platform_, CL_PLATFORM_VERSION) + "\ndevice " + name_ + " " + version_ +
                      " driver " + deviceInfoString(device_, CL_DRIVER_VERSION) + "\noptions " + options + "\nsources";
    uint64_t h1 = 14695981039346656037ull, h2 = 0x6c62272e07bb0142ull;
    for (auto& src : sources) {
      h1 = fnv1a(src, h1);
      h2 = fnv1a(src, h2 ^ src.size());
    }
    key += " " + hex64(h1) + hex64(h2);
    const std::string cachePath = cacheDir_.empty() ? "" : cacheDir_ + "/program-" + hex64(fnv1a(key, h1)) + ".bin";
    cl_program prog = cachePath.empty() ? nullptr : loadCachedProgram(cachePath, key);
    const bool fromCache = prog != nullptr;
    Timer sourceBuild;
    if (!prog) {
      std::vector<const char*> ptrs;
      std::vector<size_t> lens;
      for (auto& src : sources) {
        ptrs.push_back(src.c_str());
        lens.push_back(src.size());
      }
      cl_int s = CL_SUCCESS;
      prog = clCreateProgramWithSource(context_, cl_uint(ptrs.size()), ptrs.data(), lens.data(), &s);
      checkCL(s, "clCreateProgramWithSource");
      s = clBuildProgram(prog, 1, &device_, options, nullptr, nullptr);
      if (s != CL_SUCCESS) {
        size_t n = 0;
        clGetProgramBuildInfo(prog, device_, CL_PROGRAM_BUILD_LOG, 0, nullptr, &n);
        std::string log(n, '\0');
        clGetProgramBuildInfo(prog, device_, CL_PROGRAM_BUILD_LOG, n, &log[0], nullptr);
        clReleaseProgram(prog);
        fail(PPRT_ERROR_KERNEL_BUILD, std::string("OpenCL program build failed (") + clErrorName(s) + "):\n" + log);
      }
    }
    if (verbose_) std::fprintf(stderr, "pprt: OpenCL program from %s\n", fromCache ? cachePath.c_str() : "source");
    // A build from source: its binary for the next process (from a warm PoCL cache a build takes
    // ~40 ms of a core, from the binary ~3 ms). After a quick build (PoCL's cache was warm) the
    // binary is fetched now, in ~2 ms; after a slow one PoCL would compile every kernel to make the
    // binary (~1.3 s), so that waits for the device's release, when it is idle.
    bool deferSave = false;
    if (!fromCache && !cachePath.empty()) {
      if (sourceBuild.ms() < 250)
        saveProgramBinary(prog, cachePath, key);
      else
        deferSave = true;
    }
    {
      std::lock_guard<std::mutex> g(programLock_);
      program_ = prog;
      programOrigin_ = fromCache ? "binary cache" : "source";
      programDone_ = true;
    }
    if (deferSave) {
      std::lock_guard<std::mutex> g(programLock_);
      pendingCachePath_ = cachePath;
      pendingCacheKey_ = key;
    }
    programReady_.notify_all();
  } catch (const std::exception& e) {
    {
      std::lock_guard<std::mutex> g(programLock_);
      if (!programDone_) buildError_ = e.what();
      programDone_ = true;
    }
    programReady_.notify_all();
  }
}

void ClDevice::waitForProgram() {
  std::unique_lock<std::mutex> g(programLock_);
  programReady_.wait(g, [this] { return programDone_; });
  if (!program_) fail(PPRT_ERROR_KERNEL_BUILD, buildError_.empty() ? "OpenCL program not built" : buildError_);
}

std::string ClDevice::programOrigin() {
  waitForProgram();
  std::lock_guard<std::mutex> g(programLock_);
  return programOrigin_;
}

cl_kernel ClDevice::kernel(const std::string& name) {
  waitForProgram();
  auto it = kernels_.find(name);
  if (it != kernels_.end()) return it->second;
  cl_int s = CL_SUCCESS;
  cl_kernel k = clCreateKernel(program_, name.c_str(), &s);
  checkCL(s, ("clCreateKernel " + name).c_str());
  kernels_[name] = k;
  return k;
}

} // namespace pprt
