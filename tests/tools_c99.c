/* Compile-only check: the tools' header (lib/tools/pprt_tools.h) is valid C99 like pprt.h. */
#include "tools/pprt_tools.h"

int pprt_tools_c99_check(PPRTBake bake);
int pprt_tools_c99_check(PPRTBake bake) {
  PPRTCamera camera = {{0, 0, 1}, {0, 0, 0}, {0, 1, 0}, 30.0};
  (void)camera;
  return (int)pprtToolsSetBakeMeasurement(bake, "adaptive", 0);
}
