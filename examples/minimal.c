/* minimal.c: the first pprt program. Bakes an octahedron under a constant sky and prints the
 * relit radiance of vertex 0 (a convex mesh: exactly albedo * sky).
 *   cc -std=c99 minimal.c $(pkg-config --cflags --libs pprt) -o minimal
 */
#include <stdio.h>
#include <pprt/pprt.h>

/* The error's message is kept on the device (on the NULL device for calls made without one). */
#define CHECK(call) do { PPRTError e_ = (call); if (e_ != PPRT_ERROR_NONE) { const char* m_ = NULL; \
  if (pprtGetDeviceError(device, &m_) == PPRT_ERROR_NONE) pprtGetDeviceError(NULL, &m_); \
  fprintf(stderr, "%s: %s\n", pprtGetErrorString(e_), m_ ? m_ : ""); return 1; } } while (0)

int main(void) {
  static const float positions[] = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  static const uint32_t triangles[] = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  PPRTDevice device = NULL;
  PPRTScene scene = NULL;
  PPRTBake bake = NULL;
  PPRTTransport transport = NULL;
  PPRTEnvironment sky = NULL;
  float rgb[3 * 6];
  CHECK(pprtNewDevice(&device));
  CHECK(pprtCommitDevice(device)); /* PoCL's CPU device, or $PPRT_DEVICE */
  CHECK(pprtNewSceneFromArrays(device, positions, 6, triangles, 8, NULL, &scene));
  CHECK(pprtSetSceneAlbedo(scene, 0.5f, 0.5f, 0.5f));
  CHECK(pprtNewBake(scene, &bake));
  CHECK(pprtSetBakeInt(bake, "level", 2));
  CHECK(pprtCommitBake(bake));
  CHECK(pprtExecuteBake(bake, &transport));
  CHECK(pprtNewEnvironment(device, "constant:1,2,3", &sky));
  CHECK(pprtCommitEnvironment(sky));
  CHECK(pprtRelight(transport, sky, rgb, 3 * 6));
  printf("vertex 0: %.4f %.4f %.4f (expected 0.5 1 1.5)\n", rgb[0], rgb[1], rgb[2]);
  /* Release in any order: children keep their device alive. */
  pprtReleaseDevice(device);
  pprtReleaseEnvironment(sky);
  pprtReleaseTransport(transport);
  pprtReleaseBake(bake);
  pprtReleaseScene(scene);
  return (rgb[0] > 0.4999f && rgb[0] < 0.5001f && rgb[2] > 1.4997f && rgb[2] < 1.5003f) ? 0 : 1;
}
