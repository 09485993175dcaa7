/* Compile-only check: pprt.h is valid C99 (built with -std=c99 -pedantic -Werror). */
#include "pprt/pprt.h"

int pprt_api_c99_check(void);
int pprt_api_c99_check(void) {
  PPRTDevice device = NULL;
  const char* message = NULL;
  int64_t threads = 0;
  PPRTError err = pprtNewDevice(&device);
  if (err != PPRT_ERROR_NONE) return (int)pprtGetDeviceError(NULL, &message);
  pprtSetDeviceBool(device, "verbose", 0);
  pprtSetDeviceInt(device, "threads", 2);
  pprtGetDeviceInt(device, "threads", &threads);
  err = pprtCommitDevice(device);
  if (err != PPRT_ERROR_NONE) err = pprtGetDeviceError(device, &message);
  pprtReleaseDevice(device);
  return (int)err + (int)threads;
}
