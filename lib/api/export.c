/* The shared library's own translation unit; every symbol comes from pprt_core (whole archive). */
#include "pprt/pprt.h"
