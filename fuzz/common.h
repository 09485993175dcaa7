// Shared by the libFuzzer harnesses: the loaders read paths, so each input is written to a file in
// a private folder (on /dev/shm when it exists) first. Only pprt::Error may leave a loader: any other
// exception is a finding (the C API would turn it into PPRT_ERROR_UNKNOWN), so it aborts.
#pragma once
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "core/common.h"

namespace pprt_fuzz {

inline const std::string& folder() {
  static const std::string dir = [] {
    const char* base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    std::string d = std::string(base) + "/pprt-fuzz-" + std::to_string(getpid());
    std::string cmd = "mkdir -p '" + d + "'";
    if (std::system(cmd.c_str()) != 0) std::abort();
    return d;
  }();
  return dir;
}

inline std::string writeInput(const uint8_t* data, size_t size, const std::string& name) {
  std::string path = folder() + "/" + name;
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  return path;
}

// Runs f; pprt::Error is the expected way to refuse an input, anything else aborts.
template <class F> void guarded(F&& f) {
  try {
    f();
  } catch (const pprt::Error& e) {
    // A refusal must say something.
    if (std::string(e.what()).empty()) std::abort();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprt-fuzz: unexpected exception (not pprt::Error): %s\n", e.what());
    std::abort();
  }
}

}  // namespace pprt_fuzz
