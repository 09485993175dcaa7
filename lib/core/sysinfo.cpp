#include "core/sysinfo.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <sched.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <thread>

namespace pprt {

static int64_t statusField(const char* key) {
  FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return 0;
  char line[256];
  int64_t kb = 0;
  size_t n = std::strlen(key);
  while (std::fgets(line, sizeof line, f)) {
    if (std::strncmp(line, key, n) == 0) {
      std::sscanf(line + n, ": %lld", reinterpret_cast<long long*>(&kb));
      break;
    }
  }
  std::fclose(f);
  return kb * 1024;
}

int64_t peakRssBytes() { return statusField("VmHWM"); }
int64_t currentRssBytes() { return statusField("VmRSS"); }

int64_t physicalMemoryBytes() {
  long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGE_SIZE);
  return pages > 0 && size > 0 ? int64_t(pages) * size : int64_t(8) << 30;
}

void releaseFreedMemory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

int hardwareThreads() {
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof set, &set) == 0) {
    int n = CPU_COUNT(&set);
    if (n > 0) return n;
  }
  unsigned n = std::thread::hardware_concurrency();
  return n ? int(n) : 1;
}

} // namespace pprt
