// DS and IR of one level on the device (docs/design.md, "DS and IR on the device").
#include "transport/bake.h"

#include <algorithm>
#include <cstring>
#include <sys/mman.h>

#include "compact/haar_chunks.h"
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

namespace {

// DS's inputs on the device, uploaded once; enqueue() writes T0 of cells [start, start + width)
// into rows of rowCells floats of a buffer (the whole transport: 0, cells, cells).
class DirectPass {
public:
  DirectPass(ClDevice& dev, const SceneData& scene, const Visibility& vis, uint32_t channels)
      : dev_(dev), vis_(vis), cl_(cellLevel(vis.level)), nv_(uint32_t(scene.vertexCount())), channels_(channels),
        cells_(uint32_t(cl_.count)), cellsPadded_(uint32_t(roundUp(cells_, 16))),
        normals_(inputBuffer(dev.context(), scene.normals)), albedo_(inputBuffer(dev.context(), scene.albedo)),
        corners_(inputBuffer(dev.context(), cl_.cornersF)), planarW_(planarW()),
        vector_(inputBuffer(dev.context(), planarW_)),
        mask_(inputBuffer(dev.context(), vis.occludedMask)) {
    // The straddling (vertex, cell) entries DS must clip, only the open ones: pprt_ds writes a
    // blocked cell's zero already (bunny, level 3: 28% of the entries skipped).
    for (uint32_t v = 0; v < nv_; ++v) {
      const uint32_t* mask = vis.occludedMask.data() + size_t(v) * vis.wordsPerRow;
      for (uint32_t e = vis.straddleStart[v]; e < vis.straddleStart[v + 1]; ++e) {
        const uint32_t j = vis.straddleCells[e];
        if ((mask[j >> 5] >> (j & 31)) & 1u) continue;
        entryVertex_.push_back(v);
        entryCell_.push_back(j);
      }
    }
  }

  // Caller holds the device lock. Entries of the range only (a chunk's are found by a scan).
  void enqueue(cl_mem target, uint32_t start, uint32_t width, uint32_t rowCells) {
    cl_command_queue q = dev_.queue();
    cl_kernel kds = dev_.kernel("pprt_ds");
    setKernelArgs(kds, 0, target, cells_, nv_, channels_, normals_.get(), albedo_.get(), vector_.get(), cellsPadded_,
                  mask_.get(), vis_.wordsPerRow, start, rowCells);
    // One shape for every level: 64 vertices x one 16-cell group per work-group (PoCL compiles one
    // kernel per shape).
    size_t global[2] = {roundUp(width, 16) / 16, roundUp(nv_, kDsGroup)};
    size_t local[2] = {1, kDsGroup};
    if (nv_ > 0) checkCL(clEnqueueNDRangeKernel(q, kds, 2, nullptr, global, local, 0, nullptr, nullptr), "pprt_ds");
    // The in-order queue runs this after pprt_ds, so its exact values overwrite the dot products.
    // Over the flat list of straddling entries, 16 per work-item.
    const bool whole = start == 0 && width == cells_;
    std::vector<uint32_t> chunkVertex, chunkCell;
    if (!whole)
      for (size_t e = 0; e < entryCell_.size(); ++e)
        if (entryCell_[e] >= start && entryCell_[e] < start + width) {
          chunkVertex.push_back(entryVertex_[e]);
          chunkCell.push_back(entryCell_[e]);
        }
    const std::vector<uint32_t>& ev = whole ? entryVertex_ : chunkVertex;
    const std::vector<uint32_t>& ec = whole ? entryCell_ : chunkCell;
    const uint32_t entries = uint32_t(ec.size());
    if (entries == 0) return;
    cl_kernel kh = dev_.kernel("pprt_ds_horizon");
    // Copied: a chunk's lists are gone when this returns, before the kernel may run.
    const cl_mem_flags flags = CL_MEM_READ_ONLY | (whole ? CL_MEM_USE_HOST_PTR : CL_MEM_COPY_HOST_PTR);
    ClBuffer bv(dev_.context(), flags, ev.size() * 4, ev.data()), bc(dev_.context(), flags, ec.size() * 4, ec.data());
    setKernelArgs(kh, 0, target, cells_, nv_, channels_, normals_.get(), albedo_.get(), corners_.get(), mask_.get(),
                  vis_.wordsPerRow, entries, bv.get(), bc.get(), start, rowCells);
    size_t gh = roundUp(std::max<uint32_t>((entries + 15) / 16, 1), kRowGroup), lh = kRowGroup;
    checkCL(clEnqueueNDRangeKernel(q, kh, 1, nullptr, &gh, &lh, 0, nullptr, nullptr), "pprt_ds_horizon");
    // The entry buffers are released on return; OpenCL keeps them until the kernel ran (the whole
    // level's lists are the caller's, alive until its clFinish).
  }

private:
  std::vector<float> planarW() const {
    // W_j planar (x, y, z planes padded to 16 cells) for pprt_ds's 16-wide loads.
    std::vector<float> w(size_t(3) * cellsPadded_, 0.0f);
    for (uint32_t j = 0; j < cells_; ++j)
      for (uint32_t k = 0; k < 3; ++k) w[size_t(k) * cellsPadded_ + j] = cl_.vectorIrradianceF[3 * size_t(j) + k];
    return w;
  }

  ClDevice& dev_;
  const Visibility& vis_;
  const CellLevel& cl_;
  uint32_t nv_, channels_, cells_, cellsPadded_;
  ClBuffer normals_, albedo_, corners_;
  std::vector<float> planarW_;  // the device reads it in place (inputBuffer)
  ClBuffer vector_, mask_;
  std::vector<uint32_t> entryVertex_, entryCell_;
};

}  // namespace

std::shared_ptr<Transport> shadeDirect(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, const Visibility& vis,
                                       uint32_t channels, LevelReport& rep) {
  const uint32_t nv = uint32_t(scene.vertexCount());
  auto t = std::make_shared<Transport>(dev, nv, uint32_t(vis.level), channels);
  t->positions = scene.positions;
  t->normals = scene.normals;
  t->triangles = scene.triangles;
  std::lock_guard<std::mutex> g(dev->lock());
  Timer ds;
  DirectPass direct(*dev, scene, vis, channels);
  direct.enqueue(t->buffer, 0, t->cells, t->cells);
  checkCL(clFinish(dev->queue()), "clFinish (DS)");
  rep.dsMs = ds.ms();
  return t;
}

namespace {

// Where IR finds a chunk's T0 and adds its bounces: T(ch, v, start + k) at
// buffer[(ch * vertices + v) * cells + offset + k]. The dense transport in place, or a buffer of
// one chunk that before() filled (the compact bake).
struct IrTarget {
  cl_mem buffer;
  uint32_t cells, offset;
};
struct ChunkHooks {
  // Called with the device lock held, before and after each chunk's IR (also when IR is skipped).
  std::function<IrTarget(uint32_t start, uint32_t width)> before;
  std::function<void(uint32_t start, uint32_t width)> after;
};

void runInterreflections(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, SparseRows& visA, int level,
                         const BakeOptions& o, uint32_t channels, uint32_t cells, bool columnsRenamed,
                         LevelReport& rep, const BakeCallbacks& cb, IrBuffers* reuse, const ChunkHooks& hooks);

}  // namespace

void addInterreflections(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, SparseRows& visA, int level,
                         const BakeOptions& o, uint32_t channels, Transport& transport, LevelReport& rep,
                         const BakeCallbacks& cb, IrBuffers* reuse) {
  Transport* t = &transport;
  ChunkHooks inPlace;
  inPlace.before = [t](uint32_t start, uint32_t) { return IrTarget{t->buffer, t->cells, start}; };
  inPlace.after = [](uint32_t, uint32_t) {};
  runInterreflections(dev, scene, visA, level, o, channels, transport.cells, false, rep, cb, reuse, inPlace);
}

namespace {

void runInterreflections(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, SparseRows& visA, int level,
                         const BakeOptions& o, uint32_t channels, uint32_t cells, bool columnsRenamed,
                         LevelReport& rep, const BakeCallbacks& cb, IrBuffers* reuse, const ChunkHooks& hooks) {
  const uint32_t nv = uint32_t(scene.vertexCount());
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
  // Chunks of 64 cells; a level of at most 16 cells (level 0) takes the 16-wide kernels, which give
  // the same bits with a quarter of the work (kernels/ir.cl).
  const uint32_t chunkWidth = cells <= 16 ? 16u : uint32_t(kIrWidth);
  const uint32_t nchunks = (cells + chunkWidth - 1) / chunkWidth;
  if (!runIr || A.rows() == 0 || (o.skipUnoccluded && A.nnz() == 0)) {
    for (uint32_t c = 0; c < nchunks; ++c) {
      const uint32_t start = c * chunkWidth, width = std::min<uint32_t>(chunkWidth, cells - start);
      hooks.before(start, width);
      hooks.after(start, width);
    }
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
  if (!columnsRenamed)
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
  for (uint32_t c = 0; c < nchunks; ++c) {
    const uint32_t start = c * chunkWidth, width = std::min<uint32_t>(chunkWidth, cells - start);
    const IrTarget target = hooks.before(start, width);
    // The chunk of T0 (every vertex, every channel) into P0 in slot order; columns past width are
    // zero (a partial last chunk would otherwise see the previous chunk's columns in its sums).
    setKernelArgs(kgather, 0, target.buffer, target.cells, target.offset, width, orderMem, nv, sumRows, p0.get(),
                  rowSums.get());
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
        setKernelArgs(kir, 0, rowPtr, cols, vals, rowVertex, rows, nv, ch, albedo, prev, cur, target.buffer, target.cells,
                      target.offset, width, energy.get(), rowSlotMem);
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
    hooks.after(start, width);
    if (cb.onProgress && !cb.onProgress(level, "ir", double(c + 1), double(nchunks)))
      fail(PPRT_ERROR_CANCELLED, "bake cancelled during IR");
  }
  checkCL(clFinish(q), "clFinish (IR)");
  rep.bounceEnergy.resize(size_t(rep.bouncesRun) + 1);
  rep.bounceChunks.resize(size_t(rep.bouncesRun) + 1);
  rep.irChunks = int(nchunks);
  rep.irMs = ir.ms();
}

}  // namespace

std::shared_ptr<Transport> shadeCompact(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, Visibility& vis,
                                        const BakeOptions& o, uint32_t channels, LevelReport& rep,
                                        const BakeCallbacks& cb, IrBuffers* reuse) {
  const uint32_t nv = uint32_t(scene.vertexCount()), cells = uint32_t(cellCount(vis.level));
  HaarBudget budget{HaarBudget::Kind::Keep, std::min<double>(o.compressKeep, cells)};
  HaarChunkCompressor compressor(nv, uint32_t(vis.level), channels, budget);
  const uint32_t width = HaarChunkCompressor::kChunkCells;
  static_assert(HaarChunkCompressor::kChunkCells == uint32_t(kIrWidth), "IR chunks are the compressor's");
  // One chunk of T (every row) on the device: DS writes it, IR adds to it, the compressor reads it.
  ClBuffer chunk(dev->context(), CL_MEM_READ_WRITE, size_t(channels) * nv * width * sizeof(float));
  std::unique_ptr<DirectPass> direct;
  {
    std::lock_guard<std::mutex> g(dev->lock());
    direct.reset(new DirectPass(*dev, scene, vis, channels));
  }
  double dsMs = 0, irMs = 0;
  // Two passes over the chunks (the compressor's threshold needs every magnitude before it keeps
  // any): DS and IR run twice; the second pass's report is the first's, so it is discarded but for
  // its time.
  for (int pass = 0; pass < 2; ++pass) {
    ChunkHooks hooks;
    hooks.before = [&](uint32_t start, uint32_t w) {
      Timer ds;
      direct->enqueue(chunk.get(), start, w, width);
      checkCL(clFinish(dev->queue()), "clFinish (DS)");
      dsMs += ds.ms();
      return IrTarget{chunk.get(), width, 0};
    };
    hooks.after = [&](uint32_t start, uint32_t) {
      cl_int status = CL_SUCCESS;
      const size_t bytes = size_t(channels) * nv * width * sizeof(float);
      void* p = clEnqueueMapBuffer(dev->queue(), chunk.get(), CL_TRUE, CL_MAP_READ, 0, bytes, 0, nullptr, nullptr, &status);
      checkCL(status, "clEnqueueMapBuffer (chunk)");
      try {
        if (pass == 0) compressor.observe(start, static_cast<const float*>(p));
        else compressor.collect(start, static_cast<const float*>(p));
      } catch (...) {
        clEnqueueUnmapMemObject(dev->queue(), chunk.get(), p, 0, nullptr, nullptr);
        clFinish(dev->queue());
        throw;
      }
      checkCL(clEnqueueUnmapMemObject(dev->queue(), chunk.get(), p, 0, nullptr, nullptr), "clEnqueueUnmapMemObject");
      checkCL(clFinish(dev->queue()), "clFinish");
    };
    LevelReport scratch = rep;
    BakeCallbacks passCb = cb;
    if (cb.onProgress)
      passCb.onProgress = [&cb, pass](int level, const char* stage, double done, double total) {
        return cb.onProgress(level, stage, done + pass * total, 2 * total);
      };
    runInterreflections(dev, scene, vis.A, vis.level, o, channels, cells, pass > 0, pass == 0 ? rep : scratch, passCb,
                        reuse, hooks);
    irMs += pass == 0 ? rep.irMs : scratch.irMs;
  }
  rep.dsMs = dsMs;
  rep.irMs = irMs - dsMs;  // both passes' IR and compression; DS ran inside IR's timer
  std::shared_ptr<const HaarTransport> haar = std::make_shared<HaarTransport>(compressor.finish());
  auto t = std::make_shared<Transport>(dev, haar);
  t->positions = scene.positions;
  t->normals = scene.normals;
  t->triangles = scene.triangles;
  return t;
}

} // namespace pprt
