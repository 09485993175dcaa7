// Issue 8: OpenCL failures map to clear errors. No platform (an ICD folder without vendors) ->
// UNSUPPORTED_DEVICE; PPRT_DEVICE / device= naming nothing -> UNSUPPORTED_DEVICE with the list of
// the devices that exist; PPRT_KERNEL_DIR with a broken ds.cl -> KERNEL_BUILD with the build log;
// an allocation failure (clCreateBuffer under an address-space limit) -> OUT_OF_MEMORY.
// The first two test cases fork before this process has touched OpenCL (the ICD loader reads its
// vendors once per process, and a fork after PoCL started its threads is unsafe): keep them first.
#include <catch2/catch.hpp>

#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

#include "pprt/pprt.h"
#include "api_util.h"
#include "support.h"

namespace {

std::string lastMessage(PPRTDevice dev) { return pprt_test::errorMessage(dev); }

// Runs f in a forked child; returns "<code>\n<message>" as the child wrote it.
template <class F> std::string inChild(F&& f) {
  int fds[2];
  REQUIRE(pipe(fds) == 0);
  pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    close(fds[0]);
    std::string out = f();
    size_t done = 0;
    while (done < out.size()) {
      ssize_t n = write(fds[1], out.data() + done, out.size() - done);
      if (n <= 0) _exit(2);
      done += size_t(n);
    }
    _exit(0);
  }
  close(fds[1]);
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = read(fds[0], buf, sizeof buf)) > 0) out.append(buf, size_t(n));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  INFO("child output: " << out);
  REQUIRE(WIFEXITED(status));  // not killed: no crash
  REQUIRE(WEXITSTATUS(status) == 0);
  return out;
}

std::string result(PPRTError e, PPRTDevice dev) {
  return std::string(pprtGetErrorString(e)) + "\n" + lastMessage(dev);
}

void copyFile(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  REQUIRE(in.good());
  std::ofstream out(to, std::ios::binary);
  out << in.rdbuf();
  REQUIRE(out.good());
}

int64_t statusBytes(const char* key) {
  std::ifstream f("/proc/self/status");
  std::string line;
  const size_t n = std::strlen(key);
  while (std::getline(f, line))
    if (line.compare(0, n, key) == 0 && line.size() > n && line[n] == ':') return std::atoll(line.c_str() + n + 1) * 1024;
  return -1;
}

struct EnvGuard {  // sets an environment variable for one scope
  std::string name;
  EnvGuard(const char* n, const std::string& value) : name(n) { setenv(n, value.c_str(), 1); }
  ~EnvGuard() { unsetenv(name.c_str()); }
};

}  // namespace

TEST_CASE("no OpenCL platform gives UNSUPPORTED_DEVICE", "[device]") {
  const std::string empty = pprt_test::tempDir() + "/no-vendors";
  mkdir(empty.c_str(), 0755);
  std::string out = inChild([&] {
    setenv("OCL_ICD_VENDORS", empty.c_str(), 1);  // ocl-icd: vendors are read from this folder only
    PPRTDevice dev = nullptr;
    if (pprtNewDevice(&dev) != PPRT_ERROR_NONE) return std::string("pprtNewDevice failed");
    PPRTError e = pprtCommitDevice(dev);  // the platforms are looked for at commit
    std::string r = result(e, dev);
    pprtReleaseDevice(dev);
    return r;
  });
  INFO(out);
  INFO("ocl-icd (Debian's OpenCL ICD loader, a dependency) reads its vendors from OCL_ICD_VENDORS only");
  REQUIRE(out.rfind("PPRT_ERROR_NONE", 0) != 0);
  CHECK(out.rfind("PPRT_ERROR_UNSUPPORTED_DEVICE", 0) == 0);
  CHECK(out.find("no OpenCL platform") != std::string::npos);
}

// AddressSanitizer reserves terabytes of address space up front, so RLIMIT_AS cannot be used under
// it: [no-sanitizer].
TEST_CASE("an allocation failure gives OUT_OF_MEMORY", "[device][no-sanitizer]") {
  // An RGB bumpy sphere (10,242 vertices) at level 4: the transport is 180 MiB in one clCreateBuffer.
  // With the address space limited to what the process has plus 80 MiB, the transport cannot be
  // allocated; the budget check is disabled (max_memory huge) so the allocation is really attempted.
  const std::string mesh = pprt_test::tempDir() + "/bumpy.ply";
  pprt_test::writeMesh(pprt_test::bumpy(5, false), mesh, /*binary=*/true);
  std::string out = inChild([&] {
    PPRTDevice dev = nullptr;
    PPRTScene scene = nullptr;
    if (pprt_test::newCommittedDevice(&dev) != PPRT_ERROR_NONE) return std::string("device failed");
    if (pprtNewSceneFromFile(dev, mesh.c_str(), &scene) != PPRT_ERROR_NONE) return std::string("scene failed");
    pprtSetSceneAlbedo(scene, 0.8f, 0.5f, 0.3f);
    PPRTBake warm = nullptr;
    PPRTTransport t = nullptr;
    pprtNewBake(scene, &warm);
    pprtSetBakeInt(warm, "level", 0);
    pprtCommitBake(warm);
    if (pprtExecuteBake(warm, &t) == PPRT_ERROR_NONE) pprtReleaseTransport(t);
    pprtReleaseBake(warm);
    PPRTBake bake = nullptr;
    pprtNewBake(scene, &bake);
    pprtSetBakeInt(bake, "level", 4);
    pprtSetBakeFloat(bake, "max_memory", 1e15);
    pprtCommitBake(bake);
    struct rlimit rl, old;
    getrlimit(RLIMIT_AS, &old);
    rl = old;
    rl.rlim_cur = rlim_t(statusBytes("VmSize") + (int64_t(80) << 20));  // the soft limit only
    if (setrlimit(RLIMIT_AS, &rl) != 0) return std::string("setrlimit failed");
    t = nullptr;
    PPRTError e = pprtExecuteBake(bake, &t);
    std::string r = result(e, dev) + (t ? "\ntransport returned" : "");
    setrlimit(RLIMIT_AS, &old);
    if (t) pprtReleaseTransport(t);
    pprtReleaseBake(bake);
    pprtReleaseScene(scene);
    pprtReleaseDevice(dev);
    return r;
  });
  INFO(out);
  CHECK(out.rfind("PPRT_ERROR_OUT_OF_MEMORY\n", 0) == 0);
  CHECK(out.find("clCreateBuffer") != std::string::npos);
  CHECK(out.find("transport returned") == std::string::npos);
}

TEST_CASE("PPRT_DEVICE naming no device lists the devices", "[device]") {
  std::string name;
  {
    PPRTDevice dev = nullptr;
    REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
    const char* n = nullptr;
    REQUIRE(pprtGetDeviceString(dev, "name", &n) == PPRT_ERROR_NONE);
    name = n;
    pprtReleaseDevice(dev);
  }
  {
    EnvGuard g("PPRT_DEVICE", "no-such-device-xyz");
    PPRTDevice dev = nullptr;
    REQUIRE(pprtNewDevice(&dev) == PPRT_ERROR_NONE);
    const char* selector = nullptr;
    REQUIRE(pprtGetDeviceString(dev, "device", &selector) == PPRT_ERROR_NONE);
    CHECK(std::string(selector) == "no-such-device-xyz");  // the environment's default, before any set
    CHECK(pprtCommitDevice(dev) == PPRT_ERROR_UNSUPPORTED_DEVICE);
    const std::string msg = lastMessage(dev);
    // Still uncommitted: using it says so.
    PPRTEnvironment env = nullptr;
    CHECK(pprtNewEnvironment(dev, "sky", &env) == PPRT_ERROR_INVALID_OPERATION);
    CHECK(lastMessage(dev) == "device not committed (call pprtCommitDevice)");
    CHECK(env == nullptr);
    pprtReleaseDevice(dev);
    INFO(msg);
    CHECK(msg.find("no-such-device-xyz") != std::string::npos);
    CHECK(msg.find("PPRT_DEVICE") != std::string::npos);
    CHECK(msg.find("devices:") != std::string::npos);
    CHECK(msg.find("0: " + name) != std::string::npos);
  }
  // The option "device" takes precedence over the environment and fails the same way.
  PPRTDevice dev = nullptr;
  CHECK(pprt_test::newCommittedDevice(&dev, "nothing-like-this") == PPRT_ERROR_UNSUPPORTED_DEVICE);
  CHECK(dev == nullptr);
  for (const char* selector : {"nothing-like-this", "97"}) {  // no device 97
    REQUIRE(pprtNewDevice(&dev) == PPRT_ERROR_NONE);
    REQUIRE(pprtSetDeviceString(dev, "device", selector) == PPRT_ERROR_NONE);
    CHECK(pprtCommitDevice(dev) == PPRT_ERROR_UNSUPPORTED_DEVICE);
    const std::string msg = lastMessage(dev);
    CHECK(msg.find(std::string("no OpenCL device matches '") + selector + "'") != std::string::npos);
    CHECK(msg.find("0: " + name) != std::string::npos);
    pprtReleaseDevice(dev);
  }
  // A matching substring works.
  CHECK(pprt_test::newCommittedDevice(&dev, name.substr(0, 4).c_str()) == PPRT_ERROR_NONE);
  if (dev) pprtReleaseDevice(dev);
}

namespace {

// A bake of an octahedron on a fresh device: the first call that needs the kernels.
PPRTError bakeOnce(PPRTDevice dev) {
  static const float p[] = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  static const uint32_t tri[] = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, p, 6, tri, 8, nullptr, &s) == PPRT_ERROR_NONE);
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "level", 1) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  PPRTError e = pprtExecuteBake(b, &t);
  if (t) pprtReleaseTransport(t);
  pprtReleaseBake(b);
  pprtReleaseScene(s);
  return e;
}

}  // namespace

TEST_CASE("a kernel that does not build gives KERNEL_BUILD with the build log", "[device]") {
  const std::string dir = pprt_test::tempDir() + "/kernels-broken";
  mkdir(dir.c_str(), 0755);
  for (const char* f : {"pprt_shared.h", "ds.cl", "ir.cl", "relight.cl"})
    copyFile(std::string(PPRT_SOURCE_KERNEL_DIR) + "/" + f, dir + "/" + f);
  {
    std::ofstream ds(dir + "/ds.cl", std::ios::app);
    ds << "\n__kernel void pprt_broken(__global float* x) { x[0] = pprt_undeclared_identifier_42; }\n";
  }
  {
    // The unchanged copy builds: the folder is read, not the embedded sources.
    EnvGuard g("PPRT_KERNEL_DIR", std::string(PPRT_SOURCE_KERNEL_DIR));
    PPRTDevice dev = nullptr;
    REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
    CHECK(bakeOnce(dev) == PPRT_ERROR_NONE);
    pprtReleaseDevice(dev);
  }
  {
    EnvGuard g("PPRT_KERNEL_DIR", dir);
    PPRTDevice dev = nullptr;
    REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);  // the build runs in the background
    CHECK(bakeOnce(dev) == PPRT_ERROR_KERNEL_BUILD);
    const std::string msg = lastMessage(dev);
    INFO(msg);
    CHECK(msg.find("build failed") != std::string::npos);
    CHECK(msg.find("pprt_undeclared_identifier_42") != std::string::npos);  // the log itself
    // Every later use fails the same way, without crashing.
    CHECK(bakeOnce(dev) == PPRT_ERROR_KERNEL_BUILD);
    pprtReleaseDevice(dev);
  }
  {
    const std::string missing = pprt_test::tempDir() + "/no-such-kernel-dir";
    EnvGuard g("PPRT_KERNEL_DIR", missing);
    PPRTDevice dev = nullptr;
    REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
    CHECK(bakeOnce(dev) == PPRT_ERROR_KERNEL_BUILD);
    const std::string msg = lastMessage(dev);
    INFO(msg);
    CHECK(msg.find(missing + "/pprt_shared.h") != std::string::npos);
    pprtReleaseDevice(dev);
  }
  // Unset again: the embedded kernels build.
  PPRTDevice dev = nullptr;
  REQUIRE(pprt_test::newCommittedDevice(&dev) == PPRT_ERROR_NONE);
  CHECK(bakeOnce(dev) == PPRT_ERROR_NONE);
  pprtReleaseDevice(dev);
}
