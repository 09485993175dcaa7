/* Compile-only check: pprt.h is valid C99 (built with -std=c99 -pedantic -Werror). */
#include "pprt/pprt.h"

int pprt_api_c99_check(void);
int pprt_api_c99_check(void) {
  PPRTDevice device = NULL;
  PPRTError err = pprtNewDevice("verbose=0", &device);
  if (err != PPRT_ERROR_NONE) return (int)err;
  return (int)pprtReleaseDevice(device);
}
