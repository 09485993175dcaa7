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
 *   threads (0): ray-tracing threads, 0 = the device's setting;
 *   resume (0): progressive with a checkpoint prefix: continue after the last completed level. */
PPRT_API PPRTError pprtSetBakeInt(PPRTBake bake, const char* name, int64_t value);
PPRT_API PPRTError pprtGetBakeInt(PPRTBake bake, const char* name, int64_t* value);
/* Float options: threshold (1e-3): stop when a bounce adds less than this fraction of the energy;
 *   max_memory (0 = 80% of physical memory): bytes the bake may use;
 *   compress_keep (0 = off): publish compact transports (pprtCompressTransport's "keep" budget,
 *     at most each level's cells). Levels >= 3 are compressed 64 cells at a time as IR finishes
 *     them, so the dense transport never exists whole (DS and IR run twice: once for the threshold,
 *     once for the values); the result equals compressing the dense bake, bit for bit. */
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
/* name: "vertices", "cells", "level", "channels", "bounces", "triangles"; "compact" (1 for a Haar
 * transport, 0 for a dense one), "coefficients" (values stored: those kept, or channels * vertices *
 * cells when dense), "bytes" (the size of the representation in memory). */
PPRT_API PPRTError pprtGetTransportInt(PPRTTransport transport, const char* name, int64_t* value);
/* The bake's JSON report stored with the transport (as pprtGetBakeReport; "" when the file has none,
 * e.g. the per-level files of a progressive bake). levels[].cells, levels[].published_ms. Valid while
 * the transport lives. */
PPRT_API PPRTError pprtGetTransportReport(PPRTTransport transport, const char** json);
/* Copies the transport to host memory: channels*vertices*cells floats (a compact transport: its
 * reconstruction from the coefficients kept). */
PPRT_API PPRTError pprtReadTransport(PPRTTransport transport, float* values, size_t count);
/* The device buffer holding a dense transport (layout as above), not retained. A compact transport
 * has none: INVALID_OPERATION. */
PPRT_API PPRTError pprtGetTransportCLBuffer(PPRTTransport transport, struct _cl_mem** buffer);
/* .pprt file (docs/design.md, ".pprt files"), written atomically; it also stores the geometry for
 * relighting. A compact transport is written compact (file version 2); pprtLoadTransport reads
 * either form. */
PPRT_API PPRTError pprtSaveTransport(PPRTTransport transport, const char* path);
PPRT_API PPRTError pprtLoadTransport(PPRTDevice device, const char* path, PPRTTransport* transport);
/* Copies 3*vertices floats ("positions", "normals") or 3*triangles indices via pprtGetTransportTriangles. */
PPRT_API PPRTError pprtGetTransportFloats(PPRTTransport transport, const char* name, float* values, size_t count);
PPRT_API PPRTError pprtGetTransportTriangles(PPRTTransport transport, uint32_t* indices, size_t count);

/* Compact transport (docs/design.md, "Compact transport"): per vertex and channel, the orthonormal
 * non-standard Haar transform of the row over each cube face's quadtree of cells, the coefficients
 * largest in magnitude kept under one threshold for the whole transport (a vertex in a crease keeps
 * more than an unoccluded one), stored as 16-bit values with a scale per row and a bit mask of the
 * kept coefficients. budget "keep": value is the mean number of coefficients kept per vertex and
 * channel (1..cells); "error": value is the relative L2 error of the coefficients allowed,
 * ||T - T'|| / ||T||, in (0, 1). *compact receives a new transport (one reference) with the same
 * geometry and device; relighting, saving, reading and the getters take it as a dense one. Its
 * first relight also lists the index of every kept coefficient on the device for the kernel (2
 * bytes each, 4 above level 6; not counted in "bytes"), kept until the transport is released. */
PPRT_API PPRTError pprtCompressTransport(PPRTTransport transport, const char* budget, double value,
                                         PPRTTransport* compact);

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

/* ---- spherical harmonics --------------------------------------------------------------- */
/* SH exports for real-time engines (docs/design.md, "SH exports"): a shader relights vertex v as
 *   radiance[v][c] = sum_i coeffs[v][i][c] * rgb[i][c]      (c = r, g, b; i < order^2)
 * with coeffs from pprtProjectTransportSH and rgb from pprtProjectEnvironmentSH (or any lighting
 * projected onto the same basis).
 * Basis: real, orthonormal spherical harmonics normalised as Ramamoorthi & Hanrahan 2001 (no
 * Condon-Shortley phase), bands l = 0..order-1, index i = l*l + l + m (m = -l..l, Sloan 2002's order).
 * Frame: pprt's world frame unchanged, (x, y, z) = (+X, +Y, +Z), +Y up, so the polar axis is +Z:
 *   Y0 = 0.282095;  Y1 = 0.488603 y, Y2 = 0.488603 z, Y3 = 0.488603 x;
 *   Y4 = 1.092548 xy, Y5 = 1.092548 yz, Y6 = 0.315392 (3z^2 - 1), Y7 = 1.092548 xz, Y8 = 0.546274 (x^2 - y^2).
 * (R&H's prefilter.c frame is (X, Y, -Z): there the coefficients with l + m odd change sign: 2, 5, 7, ...)
 * order: 2..10 (4..100 coefficients), else INVALID_ARGUMENT naming it.
 * Both functions only read their handle: safe from any thread, concurrently with relights. */

/* SH transfer of a transport: coeffs[(v * order^2 + i) * 3 + c] = sum_j T[c'][v][j] * Ybar_ij (c' = 0
 * for a grey transport, whose three channels come out equal), where Ybar_ij is the mean of Y_i over
 * cell j. So for band-limited lighting the SH dot product equals pprtRelightArray of that lighting's
 * cell means exactly (to float rounding). count = vertices * order^2 * 3 floats, [vertex][i][rgb].
 * Costs vertices * cells * order^2 multiply-adds (the cell means are computed once per level and
 * order, then kept). */
PPRT_API PPRTError pprtProjectTransportSH(PPRTTransport transport, int order, float* coeffs, size_t count);
/* SH coefficients of a committed environment, rgb[i * 3 + c] = integral of L_c(w) Y_i(w) dw, of the map
 * as stored (piecewise constant on its texels, each weighted by its exact solid angle; rotation and
 * scale applied). count = order^2 * 3 floats, [i][rgb]. */
PPRT_API PPRTError pprtProjectEnvironmentSH(PPRTEnvironment env, int order, float* rgb, size_t count);

#ifdef __cplusplus
}
#endif

#endif /* PPRT_PPRT_H */
