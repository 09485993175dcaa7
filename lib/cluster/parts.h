// What a cluster task computes and sends back, and how the master joins it: the rows of a level's
// visibility for a vertex range (I, mask, horizon lists, rows of A), the DS rows of a range (the
// same kernels as the single-node bake, run on a sub-scene of that range), and the IR rows of a
// bounce (the pprt_ir kernel over a row range of A). Every piece is computed per vertex or per row
// exactly as runBake computes it, so joined results are bit-identical to a single-node bake.
#pragma once
#include <CL/cl.h>

#include <functional>
#include <memory>
#include <vector>

#include "cluster/wire.h"
#include "scene/scene.h"
#include "transport/bake.h"
#include "device/cl_device.h"
#include "visibility/visibility.h"

namespace pprt::cluster {

// The rows of one level's visibility over vertices [begin, end).
// The mask is always carried: (end - begin) * wordsPerRow words.
struct VisPart : VisibilityBlock {
  uint64_t begin = 0, end = 0;
  uint32_t wordsPerRow = 0;
};

VisPart extractPart(const Visibility& vis, uint64_t begin, uint64_t end);
void writePart(ByteWriter& w, const VisPart& p);
// withEntries false: a last level's part, whose entries are counted but not sent (keepEntries).
VisPart readPart(ByteReader& r, bool withEntries = true);
// Joins parts that tile [0, vertices) into the level's visibility, equal to computeVisibility over
// all vertices (rows in vertex order). Throws INVALID_OPERATION if they do not tile.
Visibility assembleVisibility(std::vector<VisPart>& parts, size_t vertices, int level);

// Ray reuse per task: the previous level's I rows of a range travel with the task, and the worker
// rebuilds a Visibility holding just those rows (others empty), which computeVisibility accepts as
// `previous` for vertices inside the range.
void writeParentRows(ByteWriter& w, const Visibility& parent, uint64_t begin, uint64_t end);
Visibility readParentRows(ByteReader& r, size_t vertices, int parentLevel, uint64_t begin, uint64_t end);

// DS rows of a range: [channel][vertex - begin][cell], by shadeVisibility (bounces = 0) on the
// sub-scene of the range, so the kernels and their per-item arithmetic are runBake's.
std::vector<float> directRows(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, const VisPart& part,
                              int level, uint32_t channels, const BakeOptions& options);

// pprt_gather_chunk's sum of one 64-float row, in the kernel's order of float additions (host
// replica: the master sums the energy of a T0 chunk without a device round trip).
float rowSum64(const float* p);

// The T0 chunk [channel][vertex][64] that runBake's IR reads for bounce 1 of chunk c: columns below
// the chunk's width from T0; columns past it hold what the previous chunk left in bake.cpp's P0
// buffer (it is filled by a rectangular copy and not cleared between chunks). Those columns do not
// reach T but enter the chunk's energy sums and so its adaptive stop; replicated for equality.
void firstBounceChunk(const std::vector<float>& T, uint32_t channels, uint32_t vertices, uint32_t cells,
                      uint32_t chunk, float* out);

// runBake's IR (64-cell chunks, per-chunk adaptive stop) reorganised bounce-major, as V1 needs it:
// before bounce b, T_{b-1} of every chunk still running is known; `bounce` computes T_b for all rows
// of A (the cluster spreads that over the workers), filling energy [chunk][channel][row] and next
// (chunk buffers [chunk][channel][vertex][64], zero outside A's rows). The stop decisions use the
// same per-row energies summed in the same order as runBake, so T (DS in, DS + bounces out) and
// the report's bounce energies come out identical. activePerBounce: chunks run per bounce.
// chunks: the running chunks' indices; widths: their widths in cells.
// prev is the callback's to consume (the master packs it in place, broadcasts it and frees it);
// next arrives empty and must leave with prev's size on entry (zeros where no row of A writes):
// allocated once prev is gone, the master never holds T, T_{b-1} and T_b at once.
using BounceFn = std::function<void(int b, const std::vector<uint32_t>& chunks, std::vector<float>& prev,
                                    const std::vector<uint32_t>& widths, std::vector<float>& energy,
                                    std::vector<float>& next)>;

// Chunk buffers ([chunk][row][64], rows = channels x vertices) cut to `columns[c]` columns each for
// sending, and back (zeros past them).
Bytes packChunks(const std::vector<float>& chunks, const std::vector<uint32_t>& columns, size_t rows);
std::vector<float> unpackChunks(const Bytes& packed, const std::vector<uint32_t>& columns, size_t rows);
// packChunks into the chunks' own storage (a forward compaction: no second copy); returns the
// packed float count, the first floats of `chunks`, which packChunks would return as bytes.
size_t packChunksInPlace(std::vector<float>& chunks, const std::vector<uint32_t>& columns, size_t rows);
void bounceMajorIr(const SparseRows& A, uint32_t channels, uint32_t vertices, uint32_t cells, const BakeOptions& options,
                   std::vector<float>& T, LevelReport& report, std::vector<double>& activePerBounce, const BounceFn& bounce);

// pprt_ir over a row range of A on this rank's device, for several chunks of T_{b-1} at once.
class RowIr {
public:
  RowIr(std::shared_ptr<ClDevice> dev, const SceneData& scene, SparseRows A, uint32_t channels);
  ~RowIr();
  RowIr(const RowIr&) = delete;
  RowIr& operator=(const RowIr&) = delete;
  const SparseRows& A() const { return A_; }
  // prev: chunks.size() buffers of channels * vertices * 64 floats. For rows [r0, r1) of A fills
  // energy [chunk][channel][row - r0] and values [chunk][channel][row - r0][64] (T_b of those rows).
  void run(const float* prev, const std::vector<uint32_t>& widths, uint64_t r0, uint64_t r1, std::vector<float>& energy,
           std::vector<float>& values);

private:
  std::shared_ptr<ClDevice> dev_;
  SparseRows A_;
  std::vector<float> albedo_;
  uint32_t vertices_ = 0, channels_ = 1;
  ClBuffer rowPtr_, cols_, vals_, rowVertex_, albedoBuf_;
  ClBuffer cur_, scratch_;
};

}  // namespace pprt::cluster
