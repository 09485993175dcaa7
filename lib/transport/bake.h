// The bake: DS (OpenCL) and IR (OpenCL) on top of visibility, one level or progressively 0..R
// (runBake), publishing each level's transport (transport/transport.h).
#pragma once
#include <atomic>
#include <CL/cl.h>

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "scene/scene.h"
#include "device/cl_device.h"
#include "progressive/level_report.h"
#include "transport/transport.h"
#include "visibility/visibility.h"

namespace pprt {

constexpr int kIrWidth = 64;  // cells per IR chunk; matches PPRT_IR_WIDTH in kernels/ir.cl

struct BakeOptions {
  int level = 4;
  int bounces = 8;
  double threshold = 1e-3;
  bool progressive = false;
  // Progressive: trace level r+1 while level r is shaded. 1 on, 0 off, -1 auto: on unless the
  // OpenCL device is the CPU (then IR and the trace share the same cores and the overlap only adds
  // contention: measured slower at every level on 2 cores, docs/bench/).
  int overlap = -1;
  bool skipHorizon = true;
  // Which side of a hit surface reflects (BackFaceRule, docs/design.md, "What is computed"): the shading normal's (default)
  // or the triangle winding's (energy-conserving on closed, consistently wound meshes).
  BackFaceRule backFaces = BackFaceRule::Shading;
  bool skipGrey = true;
  bool skipUnoccluded = true;
  bool adaptive = true;
  bool reuseRays = true;
  int threads = 0;
  double maxMemory = 0;  // bytes; 0 = 80% of physical memory
  // Mean Haar coefficients kept per vertex and channel (0: a dense transport). Levels >= 3 are
  // compressed chunk by chunk as IR finishes them, so their dense T never exists whole; coarser ones
  // are compressed after shading.
  double compressKeep = 0;
  std::string checkpoint;  // progressive: prefix of per-level checkpoints (empty: none)
  bool resume = false;     // progressive: start after the last valid checkpoint
};

// What a running bake has done so far, readable from any thread (the progress callback's view).
struct BakeLive {
  std::atomic<int64_t> raysTraced{0};  // in the level being traced
  std::atomic<int> bounce{0};          // deepest IR bounce reached in the level being shaded
  std::atomic<int> bounceCap{0};
};

struct BakeCallbacks {
  // Called with each level's transport; return false to cancel.
  std::function<bool(const std::shared_ptr<Transport>&, const LevelReport&)> onLevel;
  // (level, stage, done, total); return false to cancel.
  std::function<bool(int, const char*, double, double)> onProgress;
  BakeLive* live = nullptr;  // optional: counters updated as the bake runs
};

struct BakeResult {
  int resumedFromLevel = -1;             // the checkpoint level the bake resumed after, or -1
  std::shared_ptr<Transport> transport;  // the last level
  std::vector<LevelReport> levels;
  std::string reportJson;
};

// DS and IR of one level from its visibility, on the device (what runBake does per level; the
// cluster master calls it on visibility gathered from workers). Fills the report's DS/IR fields.
std::shared_ptr<Transport> shadeVisibility(const std::shared_ptr<ClDevice>& device, const SceneData& scene,
                                           const struct Visibility& vis, const BakeOptions& options, uint32_t channels,
                                           LevelReport& report, const BakeCallbacks& callbacks);
// The two halves of shadeVisibility, so a caller can release what only DS needs (I's mask and
// straddle lists) before IR allocates its buffers: T0 = DS, then T += the bounces through A.
std::shared_ptr<Transport> shadeDirect(const std::shared_ptr<ClDevice>& device, const SceneData& scene,
                                       const struct Visibility& vis, uint32_t channels, LevelReport& report);
// A's columns are renamed in place (to the chunk slots of scene.spatialOrder): the caller passes a
// copy, or an A it is done with. reuse: IR's chunk buffers kept from an earlier call of the same
// scene and device (runBake's levels), or null for buffers of this call's own.
struct IrBuffers;
std::shared_ptr<IrBuffers> newIrBuffers();
void addInterreflections(const std::shared_ptr<ClDevice>& device, const SceneData& scene, struct SparseRows& A,
                         int level, const BakeOptions& options, uint32_t channels, Transport& transport,
                         LevelReport& report, const BakeCallbacks& callbacks, IrBuffers* reuse = nullptr);

// DS and IR of one level, chunk by chunk, into a compact transport (options.compressKeep; level >= 3):
// DS of a chunk into a chunk buffer, IR on it, the compressor reads it; twice (histogram, then
// values). Bit for bit compressTransport of shadeDirect + addInterreflections. A's columns are
// renamed in place, as addInterreflections does.
std::shared_ptr<Transport> shadeCompact(const std::shared_ptr<ClDevice>& device, const SceneData& scene,
                                        struct Visibility& vis, const BakeOptions& options, uint32_t channels,
                                        LevelReport& report, const BakeCallbacks& callbacks, IrBuffers* reuse = nullptr);

BakeResult runBake(const std::shared_ptr<ClDevice>& device, const std::shared_ptr<const SceneData>& scene,
                   const BakeOptions& options, const BakeCallbacks& callbacks);

// Peak memory a bake at this level is expected to need (transport, I, A, IR chunk buffers), bytes.
int64_t estimateBakeBytes(const SceneData& scene, const BakeOptions& options, double occludedFraction = 0.25);

} // namespace pprt
