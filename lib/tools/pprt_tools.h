/* pprt's tools (the `pprt` CLI, the benchmarks and the tests link them; the static
 * library pprt_tools, not part of libpprt.so and not installed): pictures of relit transports and
 * environments, tone mapping, text, PNG/EXR writers, the reference path tracer and the bake's
 * measurement switches. Same handle types and PPRTError convention as pprt/pprt.h; errors are
 * reported on the device of the handle passed (pprtGetDeviceError), calls without a handle on
 * the NULL device. pprt_tools carries the engine (statically): a program links it instead of
 * libpprt.so, never both, or it would hold two engines whose handles and messages do not mix.
 */
#ifndef PPRT_TOOLS_H
#define PPRT_TOOLS_H

#include "pprt/pprt.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- measurement ----------------------------------------------------------------------- */

/* Switches one of the bake's work-saving skips off (enabled = 0) or back on (1, the default), to
 * measure what it saves: skip_horizon (cells below a vertex's horizon are not traced), skip_grey (a
 * grey albedo is shaded as one channel), skip_unoccluded (no IR when nothing is occluded), adaptive
 * (IR stops when a bounce adds less than the threshold), reuse_rays (a progressive level reuses its
 * parent's rays). Products leave them on. */
PPRTError pprtToolsSetBakeMeasurement(PPRTBake bake, const char* name, int enabled);

/* ---- render (images) ------------------------------------------------------------------- */
/* Pictures of relit transports and of environments. Images are row 0 at the top, 3 values per
 * pixel: float linear RGB, or uint8_t sRGB after pprtToneMapImage. Sizes: 1..16384 a side, at most
 * 2^28 pixels. */

/* A pinhole camera. up need not be perpendicular to the view direction. */
typedef struct PPRTCamera {
  double position[3];
  double target[3];
  double up[3];
  double fovDegrees; /* vertical field of view, in (0, 180) */
} PPRTCamera;

/* Looks at the centre of the bounding box of the transport's mesh from azimuthDegrees (about +Y:
 * 0 = from +Z, 90 = from +X) and elevationDegrees (above the XZ plane), up = +Y. distance <= 0:
 * the closest distance at which the whole box fits the frame of aspect ratio width/height. */
PPRTError pprtRenderDefaultCamera(PPRTTransport transport, double azimuthDegrees, double elevationDegrees,
                                  double distance, double fovDegrees, double aspect, PPRTCamera* camera);

/* Draws the transport's mesh with per-vertex radiance vertexRgb (3*vertices floats, count, e.g. from
 * pprtRelight), interpolated across triangles with the hit's barycentrics (primary visibility by
 * Embree); back faces are black. Rays that miss show background (committed; NULL: black). samples:
 * 1..8 per axis, samples^2 rays per pixel on a regular grid. rgb: 3*width*height floats (linear).
 * coverage: NULL or width*height floats, the fraction of a pixel's rays that hit the mesh.
 * Deterministic: the same inputs give bit-identical images on any thread count. */
PPRTError pprtRenderImage(PPRTTransport transport, const float* vertexRgb, size_t count,
                          PPRTEnvironment background, const PPRTCamera* camera, int width, int height,
                          int samples, float* rgb, float* coverage);

/* Lat-long preview of a committed environment, pixel (x, y) showing the direction OpenEXR's
 * LatLongMap::direction gives for the data window (0,0)-(width-1,height-1). level < 0: the map
 * itself; level 0..7: the mean radiance of the level-r cell containing each direction (what a
 * level-r transport sees of the map). rgb: 3*width*height floats. */
PPRTError pprtRenderEnvironmentImage(PPRTEnvironment env, int level, int width, int height, float* rgb);

/* The exposure (EV) mapping the 93rd percentile of the luminance of the pixels with coverage >= 0.5
 * (all pixels when coverage is NULL or none qualifies) to 0.55; 0 for a black image. */
PPRTError pprtImageAutoExposure(const float* rgb, const float* coverage, int width, int height,
                                double* exposure);
/* srgb[i] = sRGB(clamp(rgb[i] * 2^exposure, 0, 1)) * 255, rounded: 3*width*height bytes. */
PPRTError pprtToneMapImage(const float* rgb, int width, int height, double exposure, uint8_t* srgb);
/* Draws UTF-8 text (newlines allowed) with FreeType in the font file $PPRT_FONT, else PPRT_TOOLS_FONT
 * (DejaVu Sans, Debian's fonts-dejavu-core), pixelSize pixels per em (4..512), anti-aliased in colour
 * (r, g, b) over the image, the top-left corner of its box at (x, y), clipped to the image. srgb
 * NULL: only measures. textWidth, textHeight: NULL or the size of the text's box in pixels. A
 * missing or unreadable font file is PPRT_ERROR_IO naming the file (no silent fallback: a caption
 * that is not drawn would go unnoticed). */
#define PPRT_TOOLS_FONT "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
PPRTError pprtDrawImageText(uint8_t* srgb, int width, int height, int x, int y, int pixelSize, const char* text,
                            uint8_t r, uint8_t g, uint8_t b, int* textWidth, int* textHeight);
/* 8-bit RGB PNG; linear float RGB OpenEXR. Both written atomically: a failed write leaves no file. */
PPRTError pprtWriteImagePNG(const char* path, const uint8_t* srgb, int width, int height);
PPRTError pprtWriteImageEXR(const char* path, const float* rgb, int width, int height);

/* ---- files ----------------------------------------------------------------------------- */
/* Writes bytes to path atomically (a temporary in the same folder, fsynced, renamed; a failed write
 * leaves no file and removes the temporary). PPRT_ERROR_IO naming the file on failure. */
PPRTError pprtWriteFileAtomically(const char* path, const void* data, size_t bytes);

/* ---- reference (ground truth) ---------------------------------------------------------- */
/* How pprtReferenceRadiance draws directions. Continuations are always cosine-weighted about the
 * shading normal. COSINE: nothing else (escaping rays see the environment). MIS: at every surface
 * point also one sample of the environment in proportion to its luminance, with a shadow ray, the
 * two combined by multiple importance sampling (power heuristic): the same expectation, much less
 * variance under light probes. AUTO: MIS for image maps, COSINE for constant ones (exact there). */
typedef enum PPRTReferenceSampling {
  PPRT_REFERENCE_SAMPLING_AUTO = 0,
  PPRT_REFERENCE_SAMPLING_COSINE = 1,
  PPRT_REFERENCE_SAMPLING_MIS = 2
} PPRTReferenceSampling;

/* Per-vertex exitant radiance of a scene under a committed environment by Monte Carlo path tracing
 * in double precision over the continuous sphere, independent of the bake (it shares only the scene,
 * the environment lookup and Embree): the radiance at each true hit point is computed recursively
 * (not interpolated from vertices) up to `bounces` reflections (0 = direct lighting only), surfaces
 * are one-sided and judged by the shading normal as in the bake, the environment is seen by point
 * (bilinear) lookup. `samples` (>= 2) paths per vertex, each from its own random stream of (seed,
 * vertex, sample): bit-identical results on any thread count. threads: 0 = the device's setting.
 * rgb: 3*vertices floats (count), the mean; stdError: NULL or 3*vertices floats, the standard error
 * of each mean (sample standard deviation / sqrt(samples)). Unreferenced vertices and vertices
 * without a normal get 0. Blocking; costs about vertices * samples * (1 + reflections) rays, twice
 * that with MIS. */
PPRTError pprtReferenceRadiance(PPRTScene scene, PPRTEnvironment env, int bounces, int64_t samples,
                                uint64_t seed, PPRTReferenceSampling sampling, int threads, float* rgb,
                                float* stdError, size_t count);
/* The radiance PLY of docs/design.md, ".pprt files" for a scene's geometry and normals (e.g. of pprtReferenceRadiance).
 * Atomic write. */
PPRTError pprtSaveSceneRadiancePLY(PPRTScene scene, const float* rgb, size_t count, const char* path);

#ifdef __cplusplus
}
#endif

#endif /* PPRT_TOOLS_H */
