#include "cluster/parts.h"

#include <algorithm>
#include <cstring>

#include "core/sysinfo.h"
#include "sphere/cells.h"

namespace pprt::cluster {

VisPart extractPart(const Visibility& vis, uint64_t begin, uint64_t end) {
  VisPart p;
  p.begin = begin;
  p.end = end;
  p.wordsPerRow = vis.wordsPerRow;
  const size_t n = size_t(end - begin);
  p.entryCount.resize(n);
  p.straddleCount.resize(n);
  for (size_t i = 0; i < n; ++i) {
    size_t v = size_t(begin) + i;
    p.entryCount[i] = uint32_t(vis.rowStart[v + 1] - vis.rowStart[v]);
    p.straddleCount[i] = vis.straddleStart[v + 1] - vis.straddleStart[v];
  }
  // A level traced without keepEntries (the last: nothing reuses its rays) has counts, no entries.
  if (!vis.entries.empty())
    p.entries.assign(vis.entries.begin() + long(vis.rowStart[begin]), vis.entries.begin() + long(vis.rowStart[end]));
  p.straddleCells.assign(vis.straddleCells.begin() + vis.straddleStart[begin],
                         vis.straddleCells.begin() + vis.straddleStart[end]);
  p.mask.assign(vis.occludedMask.begin() + long(begin * vis.wordsPerRow),
                vis.occludedMask.begin() + long(end * vis.wordsPerRow));
  const SparseRows& A = vis.A;
  for (size_t r = 0; r < A.rows(); ++r) {
    uint32_t v = A.rowVertex[r];
    if (v < begin || v >= end) continue;
    p.A.rowVertex.push_back(v);
    p.A.cols.insert(p.A.cols.end(), A.cols.begin() + A.rowPtr[r], A.cols.begin() + A.rowPtr[r + 1]);
    p.A.vals.insert(p.A.vals.end(), A.vals.begin() + A.rowPtr[r], A.vals.begin() + A.rowPtr[r + 1]);
    p.A.rowPtr.push_back(uint32_t(p.A.cols.size()));
  }
  // A computeVisibility over [begin, end) counts only its own rays and pairs.
  p.A.nnzBeforeMerge = A.nnzBeforeMerge;
  p.raysTraced = vis.raysTraced;
  p.raysReused = vis.raysReused;
  p.cellsBelowHorizon = vis.cellsBelowHorizon;
  p.occludedRays = vis.occludedRays;
  p.backFaceHits = vis.backFaceHits;
  p.nearFieldRays = vis.nearFieldRays;
  return p;
}

void writePart(ByteWriter& w, const VisPart& p) {
  w.put(p.begin);
  w.put(p.end);
  w.put(p.wordsPerRow);
  w.putVec(p.entryCount);
  w.putVec(p.entries);
  w.putVec(p.straddleCount);
  w.putVec(p.straddleCells);
  w.putVec(p.mask);
  w.putVec(p.A.rowVertex);
  w.putVec(p.A.rowPtr);
  w.putVec(p.A.cols);
  w.putVec(p.A.vals);
  w.put(p.A.nnzBeforeMerge);
  int64_t c[6] = {p.raysTraced, p.raysReused, p.cellsBelowHorizon, p.occludedRays, p.backFaceHits, p.nearFieldRays};
  w.put(c);
}

VisPart readPart(ByteReader& r, bool withEntries) {
  VisPart p;
  p.begin = r.get<uint64_t>();
  p.end = r.get<uint64_t>();
  p.wordsPerRow = r.get<uint32_t>();
  p.entryCount = r.getVec<uint32_t>();
  p.entries = r.getVec<OccludedEntry>();
  p.straddleCount = r.getVec<uint32_t>();
  p.straddleCells = r.getVec<uint32_t>();
  p.mask = r.getVec<uint32_t>();
  p.A.rowVertex = r.getVec<uint32_t>();
  p.A.rowPtr = r.getVec<uint32_t>();
  p.A.cols = r.getVec<uint32_t>();
  p.A.vals = r.getVec<float>();
  p.A.nnzBeforeMerge = r.get<int64_t>();
  int64_t c[6];
  r.take(c, sizeof c);
  p.raysTraced = c[0];
  p.raysReused = c[1];
  p.cellsBelowHorizon = c[2];
  p.occludedRays = c[3];
  p.backFaceHits = c[4];
  p.nearFieldRays = c[5];
  // Consistency, so a corrupt result is reported here rather than read out of bounds later.
  const size_t n = size_t(p.end - p.begin);
  uint64_t entries = 0, straddle = 0;
  for (uint32_t c0 : p.entryCount) entries += c0;
  for (uint32_t c0 : p.straddleCount) straddle += c0;
  bool ok = p.end >= p.begin && p.entryCount.size() == n && p.straddleCount.size() == n &&
            (withEntries ? entries == p.entries.size() : p.entries.empty()) &&
            straddle == p.straddleCells.size() && p.mask.size() == n * size_t(p.wordsPerRow) &&
            p.A.rowPtr.size() == p.A.rowVertex.size() + 1 && p.A.cols.size() == p.A.vals.size() &&
            (p.A.rowPtr.empty() || p.A.rowPtr.back() == p.A.cols.size());
  if (!ok) fail(PPRT_ERROR_INVALID_ARGUMENT, "visibility part [" + std::to_string(p.begin) + ", " + std::to_string(p.end) + ") is inconsistent");
  return p;
}

Visibility assembleVisibility(std::vector<VisPart>& parts, size_t nv, int level) {
  Timer timer;
  std::sort(parts.begin(), parts.end(), [](const VisPart& a, const VisPart& b) { return a.begin < b.begin; });
  uint64_t at = 0;
  for (const VisPart& p : parts) {
    if (p.begin != at) break;
    at = p.end;
  }
  if (at != nv)
    fail(PPRT_ERROR_INVALID_OPERATION, "task results do not tile the vertices (covered up to " + std::to_string(at) +
                                           " of " + std::to_string(nv) + ")");
  Visibility vis;
  vis.level = level;
  vis.cells = cellCount(level);
  vis.wordsPerRow = uint32_t((vis.cells + 31) / 32);
  for (const VisPart& p : parts)
    if (p.wordsPerRow != vis.wordsPerRow) fail(PPRT_ERROR_INVALID_ARGUMENT, "visibility part of another level");
  joinBlocks(vis, nv, parts.size(), [&parts](size_t i) -> VisibilityBlock& { return parts[i]; });
  if (vis.occludedMask.size() != nv * vis.wordsPerRow)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "visibility parts without their occlusion masks");
  parts.clear();
  vis.mergeMs = timer.ms();
  return vis;
}

void writeParentRows(ByteWriter& w, const Visibility& parent, uint64_t begin, uint64_t end) {
  std::vector<uint32_t> counts(size_t(end - begin));
  for (size_t i = 0; i < counts.size(); ++i)
    counts[i] = uint32_t(parent.rowStart[begin + i + 1] - parent.rowStart[begin + i]);
  w.putVec(counts);
  w.putVec(parent.entries.data() + parent.rowStart[begin], size_t(parent.rowStart[end] - parent.rowStart[begin]));
}

Visibility readParentRows(ByteReader& r, size_t nv, int parentLevel, uint64_t begin, uint64_t end) {
  Visibility p;
  p.level = parentLevel;
  p.cells = cellCount(parentLevel);
  std::vector<uint32_t> counts = r.getVec<uint32_t>();
  p.entries = r.getVec<OccludedEntry>();
  if (counts.size() != end - begin || end > nv)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "parent rows do not match the task's range");
  p.rowStart.assign(nv + 1, 0);
  uint64_t at = 0;
  for (size_t v = 0; v < nv; ++v) {
    if (v >= begin && v < end) at += counts[v - begin];
    p.rowStart[v + 1] = at;
  }
  if (at != p.entries.size()) fail(PPRT_ERROR_INVALID_ARGUMENT, "parent rows: entry count mismatch");
  const uint32_t parentCells = uint32_t(p.cells);
  for (const OccludedEntry& e : p.entries)
    if (e.cell >= parentCells) fail(PPRT_ERROR_INVALID_ARGUMENT, "parent rows: cell index out of range");
  return p;
}

std::vector<float> directRows(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, const VisPart& part,
                              int level, uint32_t channels, const BakeOptions& options) {
  const size_t b = size_t(part.begin), n = size_t(part.end - part.begin);
  SceneData sub;
  sub.positions.assign(scene.positions.begin() + long(3 * b), scene.positions.begin() + long(3 * (b + n)));
  sub.normals.assign(scene.normals.begin() + long(3 * b), scene.normals.begin() + long(3 * (b + n)));
  sub.albedo.assign(scene.albedo.begin() + long(3 * b), scene.albedo.begin() + long(3 * (b + n)));
  Visibility sv;
  sv.level = level;
  sv.cells = cellCount(level);
  sv.wordsPerRow = part.wordsPerRow;
  sv.occludedMask = part.mask;
  sv.straddleStart.assign(n + 1, 0);
  for (size_t i = 0; i < n; ++i) sv.straddleStart[i + 1] = sv.straddleStart[i] + part.straddleCount[i];
  sv.straddleCells = part.straddleCells;
  sv.rowStart.assign(n + 1, 0);
  BakeOptions o = options;
  o.bounces = 0;  // DS only: the IR passes are separate tasks
  LevelReport rep;
  std::vector<float> out(size_t(channels) * n * size_t(sv.cells));
  if (n == 0) return out;
  std::shared_ptr<Transport> t = shadeVisibility(dev, sub, sv, o, channels, rep, BakeCallbacks{});
  t->read(out.data());
  return out;
}

float rowSum64(const float* p) {
  float s[16], s8[8], s4[4];
  for (int i = 0; i < 16; ++i) s[i] = (p[i] + p[16 + i]) + (p[32 + i] + p[48 + i]);
  for (int i = 0; i < 8; ++i) s8[i] = s[i] + s[8 + i];
  for (int i = 0; i < 4; ++i) s4[i] = s8[i] + s8[4 + i];
  return (s4[0] + s4[1]) + (s4[2] + s4[3]);
}

void firstBounceChunk(const std::vector<float>& T, uint32_t channels, uint32_t nv, uint32_t cells, uint32_t chunk,
                      float* out) {
  const uint32_t start = chunk * kIrWidth, width = std::min<uint32_t>(kIrWidth, cells - start);
  for (size_t row = 0; row < size_t(channels) * nv; ++row) {
    const float* src = T.data() + row * cells;
    float* dst = out + row * kIrWidth;
    for (uint32_t k = 0; k < uint32_t(kIrWidth); ++k) {
      if (k < width)
        dst[k] = src[start + k];
      else
        dst[k] = 0.0f;  // as bake.cpp: a partial chunk's columns past its width are zero
    }
  }
}

void bounceMajorIr(const SparseRows& A, uint32_t ch, uint32_t nv, uint32_t cells, const BakeOptions& o,
                   std::vector<float>& T, LevelReport& rep, std::vector<double>& activePerBounce, const BounceFn& bounce) {
  const uint32_t nchunks = (cells + kIrWidth - 1) / kIrWidth;
  const size_t chunkFloats = size_t(ch) * nv * kIrWidth, rows = A.rows();
  std::vector<uint32_t> active(nchunks);
  for (uint32_t k = 0; k < nchunks; ++k) active[k] = k;
  std::vector<double> total(nchunks, 0.0);
  rep.bounceEnergy.assign(size_t(o.bounces) + 1, 0.0);
  rep.bouncesRun = 0;
  activePerBounce.clear();
  // Bounce 1 reads T0's chunks as runBake's IR does; their energies start each chunk's total.
  std::vector<float> prev(chunkFloats * nchunks);
  for (uint32_t k = 0; k < nchunks; ++k) {
    float* p = prev.data() + k * chunkFloats;
    firstBounceChunk(T, ch, nv, cells, k, p);
    double e0 = 0;
    for (size_t row = 0; row < size_t(ch) * nv; ++row) e0 += rowSum64(p + row * kIrWidth);
    total[k] = e0;
    rep.bounceEnergy[0] += e0;
  }
  for (int b = 1; b <= o.bounces && !active.empty(); ++b) {
    std::vector<uint32_t> widths;
    for (uint32_t k : active) widths.push_back(std::min<uint32_t>(kIrWidth, cells - k * kIrWidth));
    std::vector<float> energy(active.size() * ch * rows, 0.0f), next;
    const size_t nextFloats = active.size() * chunkFloats;
    bounce(b, active, prev, widths, energy, next);
    if (next.size() != nextFloats) fail(PPRT_ERROR_INVALID_OPERATION, "bounceMajorIr: the bounce left T_b of the wrong size");
    prev = std::vector<float>();
    activePerBounce.push_back(double(active.size()));
    std::vector<uint32_t> keep;
    for (size_t c = 0; c < active.size(); ++c) {
      const uint32_t k = active[c];
      double eb = 0;
      const float* ec = energy.data() + c * ch * rows;
      for (size_t i = 0; i < size_t(ch) * rows; ++i) eb += ec[i];
      rep.bounceEnergy[size_t(b)] += eb;
      rep.bouncesRun = std::max(rep.bouncesRun, b);
      total[k] += eb;
      // T gains the bounce on A's rows (the kernel's float additions, in bounce order).
      const uint32_t start = k * kIrWidth, width = widths[c];
      const float* nc = next.data() + c * chunkFloats;
      for (uint32_t cc = 0; cc < ch; ++cc)
        for (uint32_t v : A.rowVertex) {
          float* t = T.data() + (size_t(cc) * nv + v) * cells + start;
          const float* s = nc + (size_t(cc) * nv + v) * kIrWidth;
          for (uint32_t j = 0; j < width; ++j) t[j] += s[j];
        }
      if (o.adaptive && eb <= o.threshold * total[k]) continue;  // runBake's stop for this chunk
      // Kept chunks move down in place (slot keep.size() <= c was read already): no second buffer.
      if (keep.size() != c) std::memmove(next.data() + keep.size() * chunkFloats, nc, chunkFloats * sizeof(float));
      keep.push_back(k);
    }
    next.resize(keep.size() * chunkFloats);
    active.swap(keep);
    prev.swap(next);
  }
  rep.bounceEnergy.resize(size_t(rep.bouncesRun) + 1);
}

Bytes packChunks(const std::vector<float>& chunks, const std::vector<uint32_t>& columns, size_t rows) {
  size_t total = 0;
  for (uint32_t w : columns) total += size_t(w) * rows;
  Bytes out(total * sizeof(float));
  float* dst = reinterpret_cast<float*>(out.data());
  for (size_t c = 0; c < columns.size(); ++c) {
    const float* src = chunks.data() + c * rows * kIrWidth;
    for (size_t r = 0; r < rows; ++r, dst += columns[c]) std::memcpy(dst, src + r * kIrWidth, columns[c] * sizeof(float));
  }
  return out;
}

size_t packChunksInPlace(std::vector<float>& chunks, const std::vector<uint32_t>& columns, size_t rows) {
  if (chunks.size() < columns.size() * rows * kIrWidth) fail(PPRT_ERROR_INVALID_ARGUMENT, "packChunksInPlace: too few chunks");
  float* dst = chunks.data();
  for (size_t c = 0; c < columns.size(); ++c) {
    if (columns[c] > uint32_t(kIrWidth)) fail(PPRT_ERROR_INVALID_ARGUMENT, "chunk wider than 64 columns");
    const float* src = chunks.data() + c * rows * kIrWidth;
    // dst never passes src (columns <= 64), so rows already packed are never read again.
    for (size_t r = 0; r < rows; ++r, dst += columns[c]) std::memmove(dst, src + r * kIrWidth, columns[c] * sizeof(float));
  }
  return size_t(dst - chunks.data());
}

std::vector<float> unpackChunks(const Bytes& packed, const std::vector<uint32_t>& columns, size_t rows) {
  size_t total = 0;
  for (uint32_t w : columns) {
    if (w > uint32_t(kIrWidth)) fail(PPRT_ERROR_INVALID_ARGUMENT, "chunk wider than 64 columns");
    total += size_t(w) * rows;
  }
  if (packed.size() != total * sizeof(float)) fail(PPRT_ERROR_INVALID_ARGUMENT, "packed chunks of the wrong size");
  std::vector<float> out(columns.size() * rows * kIrWidth, 0.0f);
  const float* src = reinterpret_cast<const float*>(packed.data());
  for (size_t c = 0; c < columns.size(); ++c) {
    float* dst = out.data() + c * rows * kIrWidth;
    for (size_t r = 0; r < rows; ++r, src += columns[c]) std::memcpy(dst + r * kIrWidth, src, columns[c] * sizeof(float));
  }
  return out;
}

RowIr::RowIr(std::shared_ptr<ClDevice> dev, const SceneData& scene, SparseRows A, uint32_t channels)
    : dev_(std::move(dev)), A_(std::move(A)), albedo_(scene.albedo), vertices_(uint32_t(scene.vertexCount())),
      channels_(channels) {
  cl_context ctx = dev_->context();
  rowPtr_ = inputBuffer(ctx, A_.rowPtr);
  cols_ = inputBuffer(ctx, A_.cols);
  vals_ = inputBuffer(ctx, A_.vals);
  rowVertex_ = inputBuffer(ctx, A_.rowVertex);
  albedoBuf_ = inputBuffer(ctx, albedo_);
  const size_t chunkBytes = size_t(channels_) * vertices_ * kIrWidth * sizeof(float);
  cur_ = ClBuffer(ctx, CL_MEM_READ_WRITE | CL_MEM_ALLOC_HOST_PTR, chunkBytes, nullptr, "clCreateBuffer (cluster IR)");
  scratch_ = ClBuffer(ctx, CL_MEM_READ_WRITE, chunkBytes, nullptr, "clCreateBuffer (cluster IR)");
}

RowIr::~RowIr() = default;

void RowIr::run(const float* prev, const std::vector<uint32_t>& widths, uint64_t r0, uint64_t r1,
                std::vector<float>& energy, std::vector<float>& values) {
  if (r1 > A_.rows() || r0 > r1) fail(PPRT_ERROR_INVALID_ARGUMENT, "IR task rows out of range");
  const size_t n = size_t(r1 - r0), nc = widths.size(), ch = channels_;
  const size_t chunkFloats = ch * vertices_ * size_t(kIrWidth);
  energy.assign(nc * ch * n, 0.0f);
  values.assign(nc * ch * n * size_t(kIrWidth), 0.0f);
  if (n == 0) return;
  std::lock_guard<std::mutex> g(dev_->lock());
  cl_context ctx = dev_->context();
  cl_command_queue q = dev_->queue();
  cl_kernel k = dev_->kernel("pprt_ir_channel");
  const ClBuffer energyBuf(ctx, CL_MEM_READ_WRITE, ch * size_t(r1) * sizeof(float), nullptr, "clCreateBuffer (cluster IR)");
  for (size_t c = 0; c < nc; ++c) {
    const ClBuffer prevBuf(ctx, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, chunkFloats * sizeof(float), prev + c * chunkFloats,
                           "clCreateBuffer (cluster IR)");
    const uint32_t rows = uint32_t(r1), cellsArg = uint32_t(kIrWidth), start = 0, width = widths[c];
    // Same argument order as bake.cpp; the transport argument is a scratch chunk (the master
    // accumulates T), and the global offset restricts the launch to rows [r0, r1).
    setKernelArgs(k, 0, rowPtr_.get(), cols_.get(), vals_.get(), rowVertex_.get(), rows, vertices_);
    // arg 6, the channel, is set per launch below (one launch per channel, as bake.cpp does).
    // rowVertex_ as the slot argument: chunk rows by vertex, slot = vertex.
    setKernelArgs(k, 7, albedoBuf_.get(), prevBuf.get(), cur_.get(), scratch_.get(), cellsArg, start, width,
                  energyBuf.get(), rowVertex_.get());
    size_t offset = size_t(r0), global = (n + 63) / 64 * 64, local = 64;
    for (uint32_t cc = 0; cc < channels_; ++cc) {
      setKernelArgs(k, 6, cc);
      checkCL(clEnqueueNDRangeKernel(q, k, 1, &offset, &global, &local, 0, nullptr, nullptr),
              "pprt_ir_channel (cluster rows)");
    }
    for (size_t cc = 0; cc < ch; ++cc)
      checkCL(clEnqueueReadBuffer(q, energyBuf.get(), CL_FALSE, (cc * size_t(r1) + size_t(r0)) * sizeof(float), n * sizeof(float),
                                  energy.data() + (c * ch + cc) * n, 0, nullptr, nullptr),
              "read IR energy (cluster rows)");
    cl_int s = CL_SUCCESS;
    auto* mapped = static_cast<const float*>(clEnqueueMapBuffer(q, cur_.get(), CL_TRUE, CL_MAP_READ, 0,
                                                                chunkFloats * sizeof(float), 0, nullptr, nullptr, &s));
    checkCL(s, "clEnqueueMapBuffer (cluster IR)");
    for (size_t cc = 0; cc < ch; ++cc)
      for (size_t i = 0; i < n; ++i) {
        const float* src = mapped + (cc * vertices_ + A_.rowVertex[r0 + i]) * size_t(kIrWidth);
        std::memcpy(values.data() + ((c * ch + cc) * n + i) * size_t(kIrWidth), src, kIrWidth * sizeof(float));
      }
    checkCL(clEnqueueUnmapMemObject(q, cur_.get(), const_cast<float*>(mapped), 0, nullptr, nullptr), "clEnqueueUnmapMemObject");
    checkCL(clFinish(q), "clFinish (cluster IR)");
  }
}

}  // namespace pprt::cluster
