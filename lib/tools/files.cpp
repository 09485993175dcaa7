// Atomic file writes for the CLI's own formats (lib/tools/pprt_tools.h, "files").
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "api/entry.h"
#include "io/pprt_file.h"
#include "tools/pprt_tools.h"

using namespace pprt;
using pprt::api::guard;
using pprt::api::requireNonNull;

PPRTError pprtWriteFileAtomically(const char* path, const void* data, size_t bytes) {
  return guard(nullptr, [&] {
    requireNonNull(path, "path");
    if (bytes > 0) requireNonNull(data, "data");
    const std::string name = path;
    writeAtomically(name, [&](const std::string& tmp) {
      std::FILE* f = std::fopen(tmp.c_str(), "wb");
      if (!f) fail(PPRT_ERROR_IO, name + ": cannot create: " + std::strerror(errno));
      const bool wrote = bytes == 0 || std::fwrite(data, 1, bytes, f) == bytes;
      const int e = errno;
      if (std::fclose(f) != 0 || !wrote) fail(PPRT_ERROR_IO, name + ": cannot write: " + std::strerror(wrote ? errno : e));
    });
  });
}
