// DS and IR of one level on the device (docs/design.md, "DS and IR on the device").
#include "transport/bake.h"

#include <algorithm>
#include <cstring>
#include <sys/mman.h>

#include "core/sysinfo.h"
#include "device/opencl.h"
#include "sphere/cells.h"
#include "transport/launch.h"
#include "visibility/visibility.h"

namespace pprt {

namespace {

// Anonymous pages, zero until written, released on destruction (bytes 0: none).
class ZeroPages {
public:
  explicit ZeroPages(size_t bytes) : bytes_(bytes) {
    if (bytes_ == 0) return;
    void* p = mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) fail(PPRT_ERROR_OUT_OF_MEMORY, "cannot map " + std::to_string(bytes_ >> 20) + " MiB for IR");
    data_ = p;
  }
  ~ZeroPages() {
    if (data_) munmap(data_, bytes_);
  }
  ZeroPages(const ZeroPages&) = delete;
  ZeroPages& operator=(const ZeroPages&) = delete;
  void* data() const { return data_; }

private:
  size_t bytes_ = 0;
  void* data_ = nullptr;
};

void zeroBuffer(cl_command_queue q, cl_mem m, size_t bytes, size_t offset = 0) {
  float zero = 0.0f;
  checkCL(clEnqueueFillBuffer(q, m, &zero, sizeof zero, offset, bytes, 0, nullptr, nullptr), "clEnqueueFillBuffer");
}

}  // namespace

// IR's chunk buffers: P0 (a chunk of T0) and the two bounce buffers, which must be zero outside the
// rows of A (rows only read). Kept by a progressive bake from level to level, they are used again
// in place of fresh pages, which cost ~2.5 us each to fault in here (~27 MiB per level of the
// bunny); a later level zeroes only the rows an earlier A wrote and its A does not.
struct IrBuffers {
  size_t bytes = 0;
  std::unique_ptr<ZeroPages> zeros1, zeros2;
  std::unique_ptr<ClBuffer> p0, q1, q2;
  std::vector<uint8_t> written;  // per slot: the bounce buffers may hold values there

  void prepare(cl_context ctx, cl_command_queue q, bool cpu, size_t chunkBytes, uint32_t channels, uint32_t slots,
               uint32_t width, const std::vector<uint32_t>& rowSlot) {
    std::vector<uint8_t> rows(slots, 0);
    for (uint32_t slot : rowSlot) rows[slot] = 1;
    if (chunkBytes != bytes || written.size() != slots) {
      // On a CPU device, fresh anonymous pages are zero already and the kernels fault them in on
      // every thread (the rows only read stay on the shared zero page); a fill command would write
      // every byte on one PoCL thread (level 1's IR: ~17 against ~24 ms).
      q1.reset();
      q2.reset();
      p0.reset();
      zeros1.reset(new ZeroPages(cpu ? chunkBytes : 0));
      zeros2.reset(new ZeroPages(cpu ? chunkBytes : 0));
      const cl_mem_flags zeroFlags = CL_MEM_READ_WRITE | (cpu ? CL_MEM_USE_HOST_PTR : 0);
      p0.reset(new ClBuffer(ctx, CL_MEM_READ_WRITE, chunkBytes));
      q1.reset(new ClBuffer(ctx, zeroFlags, chunkBytes, zeros1->data()));
      q2.reset(new ClBuffer(ctx, zeroFlags, chunkBytes, zeros2->data()));
      if (!cpu) {
        zeroBuffer(q, q1->get(), chunkBytes);
        zeroBuffer(q, q2->get(), chunkBytes);
      }
      bytes = chunkBytes;
    } else {
      std::vector<uint32_t> stale;
      for (uint32_t slot = 0; slot < slots; ++slot)
        if (written[slot] && !rows[slot]) stale.push_back(slot);
      const size_t rowBytes = size_t(width) * sizeof(float);
      if (stale.size() > slots / 8) {  // many: one fill of everything beats a command per row
        zeroBuffer(q, q1->get(), chunkBytes);
        zeroBuffer(q, q2->get(), chunkBytes);
      } else {
        for (uint32_t slot : stale)
          for (uint32_t ch = 0; ch < channels; ++ch) {
            const size_t offset = (size_t(ch) * slots + slot) * rowBytes;
            zeroBuffer(q, q1->get(), rowBytes, offset);
            zeroBuffer(q, q2->get(), rowBytes, offset);
          }
      }
    }
    written = std::move(rows);
  }
};

std::shared_ptr<IrBuffers> newIrBuffers() { return std::make_shared<IrBuffers>(); }

std::shared_ptr<Transport> shadeVisibility(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, const Visibility& vis,
                                      const BakeOptions& o, uint32_t channels, LevelReport& rep,
                                      const BakeCallbacks& cb) {
  std::shared_ptr<Transport> t = shadeDirect(dev, scene, vis, channels, rep);
  SparseRows A = vis.A;  // addInterreflections renames its columns
  addInterreflections(dev, scene, A, vis.level, o, channels, *t, rep, cb);
  return t;
}

std::shared_ptr<Transport> shadeDirect(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, const Visibility& vis,
                                       uint32_t channels, LevelReport& rep) {
  const CellLevel& cl = cellLevel(vis.level);
  const uint32_t nv = uint32_t(scene.vertexCount());
  const uint32_t cells = uint32_t(cl.count);
  auto t = std::make_shared<Transport>(dev, nv, uint32_t(vis.level), channels);
  t->positions = scene.positions;
  t->normals = scene.normals;
  t->triangles = scene.triangles;

  std::lock_guard<std::mutex> g(dev->lock());
  cl_command_queue q = dev->queue();
  cl_context ctx = dev->context();

  Timer ds;
  ClBuffer bNormals = inputBuffer(ctx, scene.normals);
  cl_mem normals = bNormals.get();
  ClBuffer bAlbedo = inputBuffer(ctx, scene.albedo);
  cl_mem albedo = bAlbedo.get();
  ClBuffer bCorners = inputBuffer(ctx, cl.cornersF);
  cl_mem corners = bCorners.get();
  // W_j planar (x, y, z planes padded to 16 cells) for pprt_ds's 16-wide loads.
  const uint32_t cellsPadded = uint32_t(roundUp(cells, 16));
  std::vector<float> planarW(size_t(3) * cellsPadded, 0.0f);
  for (uint32_t j = 0; j < cells; ++j)
    for (uint32_t k = 0; k < 3; ++k) planarW[size_t(k) * cellsPadded + j] = cl.vectorIrradianceF[3 * size_t(j) + k];
  ClBuffer bVector = inputBuffer(ctx, planarW);
  cl_mem vectorIrradiance = bVector.get();
  ClBuffer bMask = inputBuffer(ctx, vis.occludedMask);
  cl_mem mask = bMask.get();
  cl_kernel kds = dev->kernel("pprt_ds");
  setKernelArgs(kds, 0, t->buffer, cells, nv, channels, normals, albedo, vectorIrradiance, cellsPadded, mask, vis.wordsPerRow,
                uint32_t(0), cells);
  // One shape for every level: 64 vertices x one 16-cell group per work-group (PoCL compiles one
  // kernel per shape).
  size_t global[2] = {cellsPadded / 16, roundUp(nv, kDsGroup)};
  size_t local[2] = {1, kDsGroup};
  if (nv > 0) checkCL(clEnqueueNDRangeKernel(q, kds, 2, nullptr, global, local, 0, nullptr, nullptr), "pprt_ds");
  // The in-order queue runs this after pprt_ds, so its exact values overwrite the dot products.
  // Over the flat list of straddling (vertex, cell) entries, 16 per work-item; only the open ones:
  // pprt_ds wrote a blocked cell's zero already (bunny, level 3: 28% of the entries skipped).
  cl_kernel kh = dev->kernel("pprt_ds_horizon");
  std::vector<uint32_t> entryVertex, entryCell;
  entryVertex.reserve(vis.straddleCells.size());
  entryCell.reserve(vis.straddleCells.size());
  for (uint32_t v = 0; v < nv; ++v) {
    const uint32_t* mask = vis.occludedMask.data() + size_t(v) * vis.wordsPerRow;
    for (uint32_t e = vis.straddleStart[v]; e < vis.straddleStart[v + 1]; ++e) {
      const uint32_t j = vis.straddleCells[e];
      if ((mask[j >> 5] >> (j & 31)) & 1u) continue;
      entryVertex.push_back(v);
      entryCell.push_back(j);
    }
  }
  const uint32_t entries = uint32_t(entryCell.size());
  ClBuffer bEntryVertex = inputBuffer(ctx, entryVertex);
  cl_mem straddleVertex = bEntryVertex.get();
  ClBuffer bStraddleCells = inputBuffer(ctx, entryCell);
  cl_mem straddleCells = bStraddleCells.get();
  setKernelArgs(kh, 0, t->buffer, cells, nv, channels, normals, albedo, corners, mask, vis.wordsPerRow, entries,
          straddleVertex, straddleCells, uint32_t(0), cells);
  size_t gh = roundUp(std::max<uint32_t>((entries + 15) / 16, 1), kRowGroup), lh = kRowGroup;
  if (entries > 0) checkCL(clEnqueueNDRangeKernel(q, kh, 1, nullptr, &gh, &lh, 0, nullptr, nullptr), "pprt_ds_horizon");
  checkCL(clFinish(q), "clFinish (DS)");
  rep.dsMs = ds.ms();
  return t;
}

void addInterreflections(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, SparseRows& visA, int level,
                         const BakeOptions& o, uint32_t channels, Transport& transport, LevelReport& rep,
                         const BakeCallbacks& cb, IrBuffers* reuse) {
  const uint32_t nv = uint32_t(scene.vertexCount());
  const uint32_t cells = transport.cells;
  Transport* t = &transport;
  std::lock_guard<std::mutex> g(dev->lock());
  cl_command_queue q = dev->queue();
  cl_context ctx = dev->context();
  ClBuffer bAlbedo = inputBuffer(ctx, scene.albedo);
  cl_mem albedo = bAlbedo.get();
  Timer ir;
  // With the skip switched off (for measurement), every vertex is an IR row, occluded or not, and
  // IR runs even when nothing is occluded.
  SparseRows allRows;
  if (!o.skipUnoccluded) {
    size_t r = 0;
    for (uint32_t v = 0; v < nv; ++v) {
      allRows.rowVertex.push_back(v);
      if (r < visA.rows() && visA.rowVertex[r] == v) {
        allRows.cols.insert(allRows.cols.end(), visA.cols.begin() + visA.rowPtr[r], visA.cols.begin() + visA.rowPtr[r + 1]);
        allRows.vals.insert(allRows.vals.end(), visA.vals.begin() + visA.rowPtr[r], visA.vals.begin() + visA.rowPtr[r + 1]);
        ++r;
      }
      allRows.rowPtr.push_back(uint32_t(allRows.cols.size()));
    }
    allRows.nnzBeforeMerge = visA.nnzBeforeMerge;
  }
  SparseRows& A = o.skipUnoccluded ? visA : allRows;
  rep.irRows = int64_t(A.rows());
  rep.nnz = int64_t(A.nnz());
  rep.nnzBeforeMerge = A.nnzBeforeMerge;
  rep.bounceEnergy.clear();
  bool runIr = o.bounces > 0 && (A.nnz() > 0 || !o.skipUnoccluded);
  if (!runIr || A.rows() == 0 || (o.skipUnoccluded && A.nnz() == 0)) {
    rep.irSkipped = true;
    rep.bouncesRun = 0;
    rep.irMs = ir.ms();
    return;
  }
  // Chunk rows in the scene's spatial order (slot i = vertex order[i]): A's columns become slots,
  // so the gathers of a row, and of neighbouring rows, stay in a small part of the chunk buffer
  // (measured 20-25% less IR time on the bunny than in its file order). Every row still sums its
  // terms in the same order, and the energies below are summed in vertex order: the same bits.
  std::vector<uint32_t> order = scene.spatialOrder, slotOf(nv), rowSlot(A.rows());
  if (order.size() != nv) {
    order.resize(nv);
    for (uint32_t v = 0; v < nv; ++v) order[v] = v;
  }
  for (uint32_t i = 0; i < nv; ++i) slotOf[order[i]] = i;
  for (uint32_t& c : A.cols) c = slotOf[c];
  for (size_t r = 0; r < A.rows(); ++r) rowSlot[r] = slotOf[A.rowVertex[r]];
  ClBuffer bRowSlot = inputBuffer(ctx, rowSlot);
  cl_mem rowSlotMem = bRowSlot.get();
  ClBuffer bOrder = inputBuffer(ctx, order);
  cl_mem orderMem = bOrder.get();
  ClBuffer bRowPtr = inputBuffer(ctx, A.rowPtr);
  cl_mem rowPtr = bRowPtr.get();
  ClBuffer bCols = inputBuffer(ctx, A.cols);
  cl_mem cols = bCols.get();
  ClBuffer bVals = inputBuffer(ctx, A.vals);
  cl_mem vals = bVals.get();
  ClBuffer bRowVertex = inputBuffer(ctx, A.rowVertex);
  cl_mem rowVertex = bRowVertex.get();
  const uint32_t rows = uint32_t(A.rows());
  // Chunks of 64 cells; a level of at most 16 cells (level 0) takes the 16-wide kernels, which give
  // the same bits with a quarter of the work (kernels/ir.cl).
  const uint32_t chunkWidth = cells <= 16 ? 16u : uint32_t(kIrWidth);
  const size_t chunkBytes = size_t(channels) * nv * chunkWidth * sizeof(float);
  // The two bounce buffers must start zero outside A's rows (never written there): the caller's,
  // kept from an earlier level, or this call's own.
  IrBuffers own;
  IrBuffers& buffers = reuse ? *reuse : own;
  // Whatever way this returns, the queue is drained before the buffers and their pages go.
  struct FinishOnExit {
    cl_command_queue queue;
    ~FinishOnExit() { clFinish(queue); }
  } drain{q};
  buffers.prepare(ctx, q, dev->isCpu(), chunkBytes, channels, nv, chunkWidth, rowSlot);
  ClBuffer &p0 = *buffers.p0, &q1 = *buffers.q1, &q2 = *buffers.q2;
  ClBuffer energy(ctx, CL_MEM_READ_WRITE, size_t(channels) * rows * sizeof(float));
  ClBuffer rowSums(ctx, CL_MEM_READ_WRITE, size_t(channels) * nv * sizeof(float));
  std::vector<float> hostEnergy(size_t(channels) * std::max(rows, nv));
  cl_kernel kir = dev->kernel(chunkWidth == 16 ? "pprt_ir_channel_16" : "pprt_ir_channel");
  cl_kernel kgather = dev->kernel(chunkWidth == 16 ? "pprt_gather_chunk_16" : "pprt_gather_chunk");
  const uint32_t sumRows = channels * nv;
  auto sumFloats = [](const std::vector<float>& v, size_t n) {
    double s = 0;
    for (size_t i = 0; i < n; ++i) s += v[i];
    return s;
  };
  auto sumSlots = [&](const std::vector<float>& v) {  // over [channel][slot], in vertex order
    double s = 0;
    for (uint32_t ch = 0; ch < channels; ++ch)
      for (uint32_t vtx = 0; vtx < nv; ++vtx) s += v[size_t(ch) * nv + slotOf[vtx]];
    return s;
  };
  rep.bounceEnergy.assign(size_t(o.bounces) + 1, 0.0);
  rep.bounceChunks.assign(size_t(o.bounces) + 1, 0);
  if (cb.live) {
    cb.live->bounce = 0;
    cb.live->bounceCap = o.bounces;
  }
  const uint32_t nchunks = (cells + chunkWidth - 1) / chunkWidth;
  for (uint32_t c = 0; c < nchunks; ++c) {
    const uint32_t start = c * chunkWidth, width = std::min<uint32_t>(chunkWidth, cells - start);
    // The chunk of T0 (every vertex, every channel) into P0 in slot order; columns past width are
    // zero (a partial last chunk would otherwise see the previous chunk's columns in its sums).
    setKernelArgs(kgather, 0, t->buffer, cells, start, width, orderMem, nv, sumRows, p0.get(), rowSums.get());
    size_t gg = roundUp(sumRows, kRowGroup), lg = kRowGroup;
    checkCL(clEnqueueNDRangeKernel(q, kgather, 1, nullptr, &gg, &lg, 0, nullptr, nullptr), "pprt_gather_chunk");
    checkCL(clEnqueueReadBuffer(q, rowSums.get(), CL_TRUE, 0, sumRows * sizeof(float), hostEnergy.data(), 0, nullptr,
                                nullptr),
            "read row sums");
    double e0 = sumSlots(hostEnergy), total = e0;
    rep.bounceEnergy[0] += e0;
    rep.bounceChunks[0] += 1;
    cl_mem prev = p0.get(), cur = q1.get(), spare = q2.get();
    for (int b = 1; b <= o.bounces; ++b) {
      // One launch per channel (see pprt_ir_channel): the stop below still sums all channels.
      size_t gi = roundUp(rows, kRowGroup), li = kRowGroup;
      for (uint32_t ch = 0; ch < channels; ++ch) {
        setKernelArgs(kir, 0, rowPtr, cols, vals, rowVertex, rows, nv, ch, albedo, prev, cur, t->buffer, cells, start, width,
                energy.get(), rowSlotMem);
        checkCL(clEnqueueNDRangeKernel(q, kir, 1, nullptr, &gi, &li, 0, nullptr, nullptr), "pprt_ir_channel");
      }
      checkCL(clEnqueueReadBuffer(q, energy.get(), CL_TRUE, 0, size_t(channels) * rows * sizeof(float),
                                  hostEnergy.data(), 0, nullptr, nullptr),
              "read IR energy");
      double eb = sumFloats(hostEnergy, size_t(channels) * rows);
      rep.bounceEnergy[size_t(b)] += eb;
      rep.bounceChunks[size_t(b)] += 1;
      rep.bouncesRun = std::max(rep.bouncesRun, b);
      if (cb.live) cb.live->bounce = rep.bouncesRun;
      total += eb;
      // Adaptive stop per chunk: the bounce added less than threshold of this chunk's energy.
      if (o.adaptive && eb <= o.threshold * total) break;
      cl_mem next = (prev == p0.get()) ? spare : prev;
      prev = cur;
      cur = next;
    }
    if (cb.onProgress && !cb.onProgress(level, "ir", double(c + 1), double(nchunks)))
      fail(PPRT_ERROR_CANCELLED, "bake cancelled during IR");
  }
  checkCL(clFinish(q), "clFinish (IR)");
  rep.bounceEnergy.resize(size_t(rep.bouncesRun) + 1);
  rep.bounceChunks.resize(size_t(rep.bouncesRun) + 1);
  rep.irChunks = int(nchunks);
  rep.irMs = ir.ms();
}

} // namespace pprt
