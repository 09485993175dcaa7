/* pprt_view: watch a scene relight as its progressive bake refines, in a browser.
 *
 * libpprt_view is a small library on top of pprt.h's public API: pprtServeView bakes a scene
 * progressively and serves a WebGL page (embedded in the library; three.js from Debian's libjs-three)
 * on a local HTTP server bound to 127.0.0.1. The page shows the newest published level and relights
 * it on the server (on the transport on the OpenCL device) when the lighting changes.
 *
 * Errors: every fallible call returns a PPRTError; pprtGetViewError(&message) returns the calling
 * thread's first error from this library since its last query, with its message, and clears it,
 * as pprtGetDeviceError does for the device (a failure inside a pprt call carries the device's
 * message, taken from the device).
 * C99.
 */
#ifndef PPRT_PPRT_VIEW_H
#define PPRT_PPRT_VIEW_H

#include <stddef.h>
#include <stdint.h>

#include "pprt/pprt.h"

#if defined(_WIN32)
#define PPRT_VIEW_API
#else
#define PPRT_VIEW_API __attribute__((visibility("default")))
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* Called once the server listens, with its URL ("http://127.0.0.1:PORT/"). */
typedef void (*PPRTViewUrlCallback)(void* user, const char* url);
/* Polled about every 50 ms from the serving thread; nonzero stops the server (e.g. on SIGINT). */
typedef int (*PPRTViewStopCallback)(void* user);

typedef struct PPRTViewOptions {
  /* The lights the page offers, committed environments of the device, and the embedded sky
   * (added at the end unless one of them is "sky"). envNames: NULL, or one label per environment
   * (default: its "path"). */
  const PPRTEnvironment* envs;
  const char* const* envNames;
  size_t numEnvs;
  int level;   /* last level of the progressive bake, 0..7 (default 4) */
  int bounces; /* IR bounce cap (default 8) */
  int port;    /* TCP port on 127.0.0.1; 0: any free port (default 8000) */
  /* NULL: no files. Else the path of `pprt bake --progressive -o OUTPUT`: each published level is
   * saved as OUTPUT.L{r}.pprt (T.pprt -> T.L3.pprt) and the last one also as OUTPUT. */
  const char* output;
  /* Folder holding three.min.js and examples/js/controls/OrbitControls.js.
   * NULL: $PPRT_THREE_DIR, else /usr/share/javascript/three (Debian's libjs-three). */
  const char* threeDir;
  PPRTViewUrlCallback onUrl;
  PPRTViewStopCallback shouldStop;
  void* user; /* passed to onUrl and shouldStop */
} PPRTViewOptions;

/* Fills options with the defaults above. */
PPRT_VIEW_API void pprtViewOptionsDefaults(PPRTViewOptions* options);

/* Bakes the scene (of device) progressively and serves the page until shouldStop returns nonzero (blocking).
 * Stopping cancels the level in progress (the bake stops at its next progress check); the files of
 * the levels published so far stay, as an interrupted `pprt bake --progressive` leaves them. Closing
 * the page does not stop the bake; any number of pages may be open. A port that cannot be bound is
 * PPRT_ERROR_IO naming the port, reported before the bake starts. Returns PPRT_ERROR_NONE when
 * stopped, also when the bake failed after serving began (the page shows that failure).
 * options: NULL for the defaults. */
PPRT_VIEW_API PPRTError pprtServeView(PPRTDevice device, PPRTScene scene, const PPRTViewOptions* options);

/* The embedded scene (what `pprt view` shows without a mesh and `pprt demo` bakes): coloured
 * objects on a ground plane before a backdrop, tessellated finely where their shadows fall. */
PPRT_VIEW_API PPRTError pprtNewViewDefaultScene(PPRTDevice device, PPRTScene* scene);

/* The calling thread's first error from this library since its last query, and clears it: returns
 * the code (PPRT_ERROR_NONE if none) and sets *message (if message is not NULL) to its text, or to
 * NULL when there is none; the text is valid until this thread's next pprtGetViewError. */
PPRT_VIEW_API PPRTError pprtGetViewError(const char** message);

#ifdef __cplusplus
}
#endif

#endif /* PPRT_PPRT_VIEW_H */
