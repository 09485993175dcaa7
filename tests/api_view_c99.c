/* Compile-only check: pprt_view.h is valid C99 (built with -std=c99 -pedantic -Werror). */
#include "pprt/pprt_view.h"

int pprt_api_view_c99_check(void);
int pprt_api_view_c99_check(void) {
  PPRTViewOptions options;
  const char* message = NULL;
  pprtViewOptionsDefaults(&options);
  return options.level + (int)pprtGetViewError(&message);
}
