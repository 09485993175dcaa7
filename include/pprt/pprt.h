/* pprt: parallel progressive precomputed radiance transfer on OpenCL. The API has the shape of Intel
 * Open Image Denoise's: opaque handles, typed options set by name, objects committed before use
 * (commit validates the options and says what is wrong), one error type with a retrievable message.
 *
 * Ownership: every handle is reference counted. pprtNew* returns a handle with one reference;
 * pprtRetain* adds one and pprtRelease* drops one. A child (scene, bake, transport, environment)
 * retains its device, so handles may be released in any order. Pointers handed out by pprtGet*
 * stay valid until the owning handle is released or changed (strings of a bake or environment:
 * until its next set, commit or execute).
 *
 * Thread safety (each promise is exercised under ThreadSanitizer by tests/test_thread_safety.cpp):
 *  - Every function may be called from any thread, concurrently with any other, on the same or on
 *    different handles and devices, unless stated otherwise below. Handles of one device must not
 *    be mixed with another device's.
 *  - A handle passed to a call must stay referenced while the call runs; the objects it depends on
 *    may be released at any time, from any thread, since it holds references to them (a bake its
 *    scene, a scene its device). The exception: a running pprtExecuteBake holds its own reference
 *    to the bake, so the caller's last references to the bake, scene and device may be dropped (on
 *    another thread or in a callback) while it runs. Objects are freed when the last reference goes.
 *  - pprtSetSceneAlbedo / pprtSetSceneVertexAlbedo while pprtExecuteBake runs on the same scene:
 *    the running bake uses the scene as it was when the execute started; later executes see the
 *    change. Setting a bake's options while it executes un-commits it for the next execute only.
 *  - Setting an environment's options un-commits it until its next commit; a commit while other
 *    threads relight with it gives each of them the old map or the new one, never a mixture.
 *  - One bake executes on one thread at a time: a concurrent second pprtExecuteBake of the same
 *    bake is INVALID_OPERATION. Different bakes, of one or several devices, run in parallel.
 *  - Level, progress and error callbacks run on the thread that made the call, without any of the
 *    library's locks held: they may call any function (e.g. read or save the transport handed in).
 *  - Errors are held per device and per calling thread: a thread never sees another's errors.
 *
 * Errors: every fallible call returns a PPRTError; results come back through out-parameters, which
 * are left untouched on failure. pprtGetDeviceError(device, &message) returns the calling thread's
 * first error on that device since its previous query, with its message, and clears it (NULL
 * device: errors of calls that had no valid device, e.g. a NULL handle or a device-less call).
 * No C++ exception crosses this interface.
 *
 * Layout of transport data: float32, [channel][vertex][cell], channels = 1 (grey albedo) or 3 (RGB).
 * Cells are the direction cells of docs/design.md, "Direction cells": level r has 6*4^r cells, cell j's children at r+1 are
 * 4j..4j+3, faces ordered as OpenEXR's cube map (+X, -X, +Y, -Y, +Z, -Z).
 * C99; no OpenCL header is needed to include this file.
 */
#ifndef PPRT_PPRT_H
#define PPRT_PPRT_H

#include <stddef.h>
#include <stdint.h>

#include "pprt/pprt_version.h"

#if defined(_WIN32)
#define PPRT_API
#else
#define PPRT_API __attribute__((visibility("default")))
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* OpenCL handle types, declared as cl.h declares them so both headers can be included. */
struct _cl_command_queue;
struct _cl_mem;

typedef enum PPRTError {
  PPRT_ERROR_NONE = 0,
  PPRT_ERROR_UNKNOWN = 1,
  PPRT_ERROR_INVALID_ARGUMENT = 2,
  PPRT_ERROR_INVALID_OPERATION = 3,
  PPRT_ERROR_OUT_OF_MEMORY = 4,
  PPRT_ERROR_UNSUPPORTED_DEVICE = 5,
  PPRT_ERROR_CANCELLED = 6,
  PPRT_ERROR_IO = 7,
  PPRT_ERROR_OPENCL = 8,
  PPRT_ERROR_KERNEL_BUILD = 9, /* the message carries the build log */
  PPRT_ERROR_EMBREE = 10
} PPRTError;

typedef struct PPRTDeviceImpl* PPRTDevice;
typedef struct PPRTSceneImpl* PPRTScene;
typedef struct PPRTEnvironmentImpl* PPRTEnvironment;
typedef struct PPRTBakeImpl* PPRTBake;
typedef struct PPRTTransportImpl* PPRTTransport;

/* ---- version and errors ---------------------------------------------------------------- */

/* PPRT_VERSION_MAJOR * 10000 + PPRT_VERSION_MINOR * 100 + PPRT_VERSION_PATCH of the library. */
PPRT_API uint32_t pprtGetVersion(void);
/* A static name for the code ("PPRT_ERROR_IO"). Never NULL. */
PPRT_API const char* pprtGetErrorString(PPRTError code);
/* The calling thread's first error on this device since its last query, and clears it: returns
 * the code (PPRT_ERROR_NONE if none) and sets *message (if message is not NULL) to its text, or to
 * NULL when there is none; the text is valid until the next pprtGetDeviceError on this device from
 * this thread. NULL device: errors of calls made without a valid device, held per thread. */
PPRT_API PPRTError pprtGetDeviceError(PPRTDevice device, const char** message);
typedef void (*PPRTErrorCallback)(void* user, PPRTError code, const char* message);
/* Called (on the failing thread, with no library lock held) for every error on this device; the
 * error is also kept for pprtGetDeviceError. */
PPRT_API PPRTError pprtSetDeviceErrorCallback(PPRTDevice device, PPRTErrorCallback callback, void* user);

/* ---- device ---------------------------------------------------------------------------- */

/* A new device, not committed: set its options, then pprtCommitDevice. Options:
 *   string device: an index or a substring of the OpenCL device or platform name, or "cpu"/"gpu"
 *     (default $PPRT_DEVICE, else the first PoCL CPU device; ignored for pprtNewDeviceFromCLQueue);
 *   int threads: Embree ray threads, 0..1024, 0 = all cores (default 0);
 *   bool verbose: log to stderr (default 0; also settable as an int);
 *   string cache: folder of built OpenCL program binaries, "off" for none (default
 *     $PPRT_CACHE_DIR, else $XDG_CACHE_HOME/pprt, else ~/.cache/pprt). A folder set here must be
 *     creatable at commit (else PPRT_ERROR_IO); the default one is used if it can be.
 * An unknown name is INVALID_ARGUMENT naming it. As in OIDN, options are fixed at commit: setting
 * one afterwards is INVALID_OPERATION (make a new device instead). Getters return the values as
 * set (the defaults before any set). */
PPRT_API PPRTError pprtNewDevice(PPRTDevice* device);
/* Shares a caller's queue (retained), e.g. pyopencl's queue.int_ptr. */
PPRT_API PPRTError pprtNewDeviceFromCLQueue(struct _cl_command_queue* queue, PPRTDevice* device);
PPRT_API PPRTError pprtSetDeviceInt(PPRTDevice device, const char* name, int64_t value);
PPRT_API PPRTError pprtSetDeviceBool(PPRTDevice device, const char* name, int value);
PPRT_API PPRTError pprtSetDeviceString(PPRTDevice device, const char* name, const char* value);
PPRT_API PPRTError pprtGetDeviceInt(PPRTDevice device, const char* name, int64_t* value);
PPRT_API PPRTError pprtGetDeviceBool(PPRTDevice device, const char* name, int* value);
/* The options "device" and "cache", and read-only values of a committed device: "name" (OpenCL
 * device name), "platform", "version", "program" (waits for the build: "binary cache" or "source"). */
PPRT_API PPRTError pprtGetDeviceString(PPRTDevice device, const char* name, const char** value);
/* Validates the options and opens the device: no OpenCL device matching "device" is
 * UNSUPPORTED_DEVICE with the list of devices, a bad value INVALID_ARGUMENT naming the option, a
 * cache folder that cannot be created IO. The OpenCL program build starts in the background here.
 * Using a device before its commit (a new scene, environment or transport, or a read-only value)
 * is INVALID_OPERATION "device not committed (call pprtCommitDevice)". A second commit does nothing. */
PPRT_API PPRTError pprtCommitDevice(PPRTDevice device);
PPRT_API PPRTError pprtRetainDevice(PPRTDevice device);
PPRT_API PPRTError pprtReleaseDevice(PPRTDevice device);
/* The committed device's queue, not retained: valid while the device lives. */
PPRT_API PPRTError pprtGetDeviceCLQueue(PPRTDevice device, struct _cl_command_queue** queue);

/* ---- scene ----------------------------------------------------------------------------- */

/* PLY, OBJ, OFF or STL through OpenMesh. Output vertex i is input vertex i (PLY). */
PPRT_API PPRTError pprtNewSceneFromFile(PPRTDevice device, const char* path, PPRTScene* scene);
/* positions: 3*numVertices floats; triangles: 3*numTriangles indices; normals: NULL (area-weighted
 * face normals are computed) or 3*numVertices floats. The arrays are copied. */
PPRT_API PPRTError pprtNewSceneFromArrays(PPRTDevice device, const float* positions, size_t numVertices,
                                          const uint32_t* triangles, size_t numTriangles,
                                          const float* normals, PPRTScene* scene);
PPRT_API PPRTError pprtRetainScene(PPRTScene scene);
PPRT_API PPRTError pprtReleaseScene(PPRTScene scene);
/* One albedo for every vertex (default 0.8 grey). Each component in [0, 1]. Safe while a bake of
 * this scene runs: that bake keeps the albedo it started with. */
PPRT_API PPRTError pprtSetSceneAlbedo(PPRTScene scene, float r, float g, float b);
/* Per-vertex albedo: 3*vertices floats in [0, 1]. */
PPRT_API PPRTError pprtSetSceneVertexAlbedo(PPRTScene scene, const float* rgb);
/* name: "vertices", "triangles", "unreferenced_vertices", "degenerate_triangles". */
PPRT_API PPRTError pprtGetSceneInt(PPRTScene scene, const char* name, int64_t* value);
/* Copies 3*vertices floats: "positions", "normals" (the normals used), "albedo". */
PPRT_API PPRTError pprtGetSceneFloats(PPRTScene scene, const char* name, float* values, size_t count);

/* ---- bake ------------------------------------------------------------------------------ */

/* Timings and sizes of one published level, in milliseconds from pprtExecuteBake's start. */
typedef struct PPRTLevelInfo {
  int level;
  int cells;
  int bounces;             /* IR bounces run */
  int64_t raysTraced;      /* new rays traced for this level */
  int64_t raysReused;      /* rays taken from the previous level */
  double publishedMs;      /* time from the call to this publication */
  double traceMs, dsMs, irMs;
} PPRTLevelInfo;

/* Called when a level's transport is ready (progressive bakes: every level; otherwise once).
 * The transport is valid during the call; retain it to keep it. Return nonzero to continue,
 * 0 to cancel the bake (pprtExecuteBake then returns PPRT_ERROR_CANCELLED). */
typedef int (*PPRTLevelCallback)(void* user, PPRTTransport transport, const PPRTLevelInfo* info);
/* Progress: stage is "trace", "ds", "ir"; done/total in that stage's units. Return 0 to cancel. */
typedef int (*PPRTProgressCallback)(void* user, int level, const char* stage, double done, double total);

PPRT_API PPRTError pprtNewBake(PPRTScene scene, PPRTBake* bake);
PPRT_API PPRTError pprtRetainBake(PPRTBake bake);
PPRT_API PPRTError pprtReleaseBake(PPRTBake bake);
/* Integer options (CLI flag = name with '-'):
 *   level (4): final level r, 6*4^r cells;  bounces (8): IR bounce cap;
 *   progressive (0): compute every level 0..level and publish each;
 *   overlap (-1): trace level r+1 while the device runs IR of level r (progressive only);
 *     1 on, 0 off, -1 auto = on unless the OpenCL device is the CPU the rays are traced on;
 *   skip_horizon (1), skip_grey (1), skip_unoccluded (1), adaptive (1), reuse_rays (1):
 *     switch the skips off for measurement;
 *   threads (0): ray-tracing threads, 0 = the device's setting;
 *   resume (0): progressive with a checkpoint prefix: continue after the last completed level. */
PPRT_API PPRTError pprtSetBakeInt(PPRTBake bake, const char* name, int64_t value);
PPRT_API PPRTError pprtGetBakeInt(PPRTBake bake, const char* name, int64_t* value);
/* Float options: threshold (1e-3): stop when a bounce adds less than this fraction of the energy;
 *   max_memory (0 = 80% of physical memory): bytes the bake may use. */
PPRT_API PPRTError pprtSetBakeFloat(PPRTBake bake, const char* name, double value);
PPRT_API PPRTError pprtGetBakeFloat(PPRTBake bake, const char* name, double* value);
/* String options: checkpoint: prefix of per-level checkpoint files of a progressive bake (written
 *   atomically after each level is published, removed when the bake completes); with the integer
 *   option resume = 1 the bake continues after the newest intact checkpoint that matches the scene.
 *   back_faces ("shading"): which side of a hit surface reflects light into the interreflections;
 *   a hit on the other side occludes and reflects nothing.
 *     "shading": the side of the shading normal at the hit (the blend of the hit triangle's vertex
 *       normals), as Mitsuba and pbrt judge a one-sided diffuse surface. Matches those renderers,
 *       also on open scans that show back faces through their holes; on a closed mesh, grazing hits
 *       in creases that land below the blended normal reflect nothing (a white furnace comes out
 *       slightly below 1 there).
 *     "winding": the side the hit triangle's winding faces (its geometric normal). Energy-conserving
 *       on closed, consistently wound meshes (a white furnace gives L everywhere); needs consistent
 *       winding. See docs/how-it-works.md, "Back faces". */
PPRT_API PPRTError pprtSetBakeString(PPRTBake bake, const char* name, const char* value);
PPRT_API PPRTError pprtGetBakeString(PPRTBake bake, const char* name, const char** value);
PPRT_API PPRTError pprtSetBakeLevelCallback(PPRTBake bake, PPRTLevelCallback callback, void* user);
PPRT_API PPRTError pprtSetBakeProgressCallback(PPRTBake bake, PPRTProgressCallback callback, void* user);
/* Each setter checks its value alone (a value out of range is INVALID_ARGUMENT naming the option) and
 * un-commits the bake; callbacks may be set at any time. Commit checks the options together and
 * names what is wrong: overlap = 1, checkpoint or resume without progressive = 1; resume without a
 * checkpoint prefix. */
PPRT_API PPRTError pprtCommitBake(PPRTBake bake);
/* Runs the bake; *transport receives the final level (one new reference). An uncommitted bake, or
 * one whose options changed since its commit, is INVALID_OPERATION (saying which). */
PPRT_API PPRTError pprtExecuteBake(PPRTBake bake, PPRTTransport* transport);
/* Live counters of a running bake: rays traced so far in the level being traced, and the deepest IR
 * bounce reached so far in the level being shaded (of the cap). Safe to call from the progress
 * callback or any other thread while pprtExecuteBake runs; after it, they hold the last level's. */
typedef struct PPRTBakeProgress {
  int64_t raysTraced;
  int bounce;
  int bounceCap;
} PPRTBakeProgress;
PPRT_API PPRTError pprtGetBakeProgress(PPRTBake bake, PPRTBakeProgress* progress);
/* A JSON report of the last execution (rays, occlusion, bounces, energies, timings, memory, skips).
 * Valid until the next execute or release. */
PPRT_API PPRTError pprtGetBakeReport(PPRTBake bake, const char** json);

/* ---- transport ------------------------------------------------------------------------- */

PPRT_API PPRTError pprtRetainTransport(PPRTTransport transport);
PPRT_API PPRTError pprtReleaseTransport(PPRTTransport transport);
/* name: "vertices", "cells", "level", "channels", "bounces", "triangles". */
PPRT_API PPRTError pprtGetTransportInt(PPRTTransport transport, const char* name, int64_t* value);
/* Copies the transport to host memory: channels*vertices*cells floats. */
PPRT_API PPRTError pprtReadTransport(PPRTTransport transport, float* values, size_t count);
/* The device buffer holding the transport (layout as above), not retained. */
PPRT_API PPRTError pprtGetTransportCLBuffer(PPRTTransport transport, struct _cl_mem** buffer);
/* .pprt file (docs/design.md, ".pprt files"), written atomically; it also stores the geometry for relighting. */
PPRT_API PPRTError pprtSaveTransport(PPRTTransport transport, const char* path);
PPRT_API PPRTError pprtLoadTransport(PPRTDevice device, const char* path, PPRTTransport* transport);
/* Copies 3*vertices floats ("positions", "normals") or 3*triangles indices via pprtGetTransportTriangles. */
PPRT_API PPRTError pprtGetTransportFloats(PPRTTransport transport, const char* name, float* values, size_t count);
PPRT_API PPRTError pprtGetTransportTriangles(PPRTTransport transport, uint32_t* indices, size_t count);

/* ---- environment ----------------------------------------------------------------------- */

/* spec: a file (.exr, .hdr, .pfm), "constant:R,G,B" or "sky" (the embedded default sky). Read on commit. */
PPRT_API PPRTError pprtNewEnvironment(PPRTDevice device, const char* spec, PPRTEnvironment* env);
PPRT_API PPRTError pprtRetainEnvironment(PPRTEnvironment env);
PPRT_API PPRTError pprtReleaseEnvironment(PPRTEnvironment env);
/* String options: layout = auto|latlong|cube|cross|probe. */
PPRT_API PPRTError pprtSetEnvironmentString(PPRTEnvironment env, const char* name, const char* value);
/* Float options: rotate (degrees about +Y), scale (radiance factor). */
PPRT_API PPRTError pprtSetEnvironmentFloat(PPRTEnvironment env, const char* name, double value);
PPRT_API PPRTError pprtGetEnvironmentFloat(PPRTEnvironment env, const char* name, double* value);
PPRT_API PPRTError pprtCommitEnvironment(PPRTEnvironment env);
/* name: "layout" (the option as set), "layout_used" (the layout found at commit), "path" (the spec). */
PPRT_API PPRTError pprtGetEnvironmentString(PPRTEnvironment env, const char* name, const char** value);
/* Mean radiance over each level-r cell: 3*cells floats, [cell][rgb]. */
PPRT_API PPRTError pprtProjectEnvironment(PPRTEnvironment env, int level, float* rgb, size_t count);

/* ---- relight --------------------------------------------------------------------------- */

/* radiance[3*v + c] = sum_j T[c'][v][j] * L_j[c] (c' = 0 for a grey transport). Host output. */
PPRT_API PPRTError pprtRelight(PPRTTransport transport, PPRTEnvironment env, float* rgb, size_t count);
/* The same from a host array of cell radiance: light is 3*cells floats ([cell][rgb], e.g. from
 * pprtProjectEnvironment, or the caller's own lights), every value finite (else INVALID_ARGUMENT,
 * naming the first bad cell); rgb receives 3*vertices floats. */
PPRT_API PPRTError pprtRelightArray(PPRTTransport transport, const float* light, size_t lightCount, float* rgb,
                                    size_t count);
/* On the device: light is 3*cells floats ([cell][rgb]) at byte offset lightOffset, out receives
 * 3*vertices floats at outOffset. queue must be the device's queue (or NULL for it); the call
 * enqueues and returns without waiting. */
PPRT_API PPRTError pprtRelightCL(PPRTTransport transport, struct _cl_mem* light, size_t lightOffset,
                                 struct _cl_mem* out, size_t outOffset, struct _cl_command_queue* queue);
/* PLY of docs/design.md, ".pprt files": geometry, float red green blue (radiance), nx ny nz. Atomic write. */
PPRT_API PPRTError pprtSaveRadiancePLY(PPRTTransport transport, const float* rgb, size_t count, const char* path);

/* ---- render (images) ------------------------------------------------------------------- */
/* Pictures of relit transports and of environments. Images are row 0 at the top, 3 values per
 * pixel: float linear RGB, or uint8_t sRGB after pprtToneMapImage. Sizes: 1..16384 a side, at most
 * 2^28 pixels. Calls without a device report errors on the NULL device (pprtGetDeviceError). */

/* The bake's JSON report stored with the transport (as pprtGetBakeReport; "" when the file has none,
 * e.g. the per-level files of a progressive bake). levels[].cells, levels[].published_ms. Valid while
 * the transport lives. */
PPRT_API PPRTError pprtGetTransportReport(PPRTTransport transport, const char** json);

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
PPRT_API PPRTError pprtRenderDefaultCamera(PPRTTransport transport, double azimuthDegrees, double elevationDegrees,
                                           double distance, double fovDegrees, double aspect, PPRTCamera* camera);

/* Draws the transport's mesh with per-vertex radiance vertexRgb (3*vertices floats, count, e.g. from
 * pprtRelight), interpolated across triangles with the hit's barycentrics (primary visibility by
 * Embree); back faces are black. Rays that miss show background (committed; NULL: black). samples:
 * 1..8 per axis, samples^2 rays per pixel on a regular grid. rgb: 3*width*height floats (linear).
 * coverage: NULL or width*height floats, the fraction of a pixel's rays that hit the mesh.
 * Deterministic: the same inputs give bit-identical images on any thread count. */
PPRT_API PPRTError pprtRenderImage(PPRTTransport transport, const float* vertexRgb, size_t count,
                                   PPRTEnvironment background, const PPRTCamera* camera, int width, int height,
                                   int samples, float* rgb, float* coverage);

/* Lat-long preview of a committed environment, pixel (x, y) showing the direction OpenEXR's
 * LatLongMap::direction gives for the data window (0,0)-(width-1,height-1). level < 0: the map
 * itself; level 0..7: the mean radiance of the level-r cell containing each direction (what a
 * level-r transport sees of the map). rgb: 3*width*height floats. */
PPRT_API PPRTError pprtRenderEnvironmentImage(PPRTEnvironment env, int level, int width, int height, float* rgb);

/* The exposure (EV) mapping the 93rd percentile of the luminance of the pixels with coverage >= 0.5
 * (all pixels when coverage is NULL or none qualifies) to 0.55; 0 for a black image. */
PPRT_API PPRTError pprtImageAutoExposure(const float* rgb, const float* coverage, int width, int height,
                                         double* exposure);
/* srgb[i] = sRGB(clamp(rgb[i] * 2^exposure, 0, 1)) * 255, rounded: 3*width*height bytes. */
PPRT_API PPRTError pprtToneMapImage(const float* rgb, int width, int height, double exposure, uint8_t* srgb);
/* Draws printable ASCII text (newlines allowed; a small bitmap font, each font pixel scale x scale)
 * in colour (r, g, b) with its top-left corner at (x, y), clipped to the image. srgb NULL: only
 * measures. textWidth, textHeight: NULL or the text's size in pixels. */
PPRT_API PPRTError pprtDrawImageText(uint8_t* srgb, int width, int height, int x, int y, int scale, const char* text,
                                     uint8_t r, uint8_t g, uint8_t b, int* textWidth, int* textHeight);
/* 8-bit RGB PNG; linear float RGB OpenEXR. Both written atomically: a failed write leaves no file. */
PPRT_API PPRTError pprtWriteImagePNG(const char* path, const uint8_t* srgb, int width, int height);
PPRT_API PPRTError pprtWriteImageEXR(const char* path, const float* rgb, int width, int height);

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
PPRT_API PPRTError pprtReferenceRadiance(PPRTScene scene, PPRTEnvironment env, int bounces, int64_t samples,
                                         uint64_t seed, PPRTReferenceSampling sampling, int threads, float* rgb,
                                         float* stdError, size_t count);
/* The radiance PLY of docs/design.md, ".pprt files" for a scene's geometry and normals (e.g. of pprtReferenceRadiance).
 * Atomic write. */
PPRT_API PPRTError pprtSaveSceneRadiancePLY(PPRTScene scene, const float* rgb, size_t count, const char* path);

#ifdef __cplusplus
}
#endif

#endif /* PPRT_PPRT_H */
