#include "transport/bake.h"

#include <algorithm>
#include <cstring>
#include <future>
#include <nlohmann/json.hpp>
#include <sys/mman.h>

#include "core/sysinfo.h"
#include "device/opencl.h"
#include "io/pprt_file.h"
#include "progressive/checkpoint.h"
#include "progressive/scheduler.h"
#include "sphere/cells.h"
#include "transport/transport_file.h"
#include "visibility/visibility.h"

namespace pprt {

namespace {

size_t roundUp(size_t n, size_t m) { return (n + m - 1) / m * m; }

// Fixed work-group sizes: PoCL compiles a work-group function per size on first use.
constexpr size_t kDsGroup = 64;
constexpr size_t kRowGroup = 64;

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

Transport::Transport(std::shared_ptr<ClDevice> dev, uint32_t v, uint32_t lvl, uint32_t ch)
    : device(std::move(dev)), vertices(v), cells(uint32_t(cellCount(int(lvl)))), level(lvl), channels(ch) {
  cl_int s = CL_SUCCESS;
  const size_t size = std::max<size_t>(bytes(), 16);
  // PoCL's own allocation: on this VM it reuses the pages the trace just released, which are far
  // cheaper to touch than fresh ones (measured: transparent huge pages, which take fresh memory,
  // made pprt_ds 3-4x slower on the bunny at level 4).
  buffer = clCreateBuffer(device->context(), CL_MEM_READ_WRITE | CL_MEM_ALLOC_HOST_PTR, size, nullptr, &s);
  checkCL(s, "clCreateBuffer (transport)");
}

Transport::~Transport() {
  if (buffer) clReleaseMemObject(buffer);
}

void Transport::read(float* dst) const {
  std::lock_guard<std::mutex> g(device->lock());
  checkCL(clEnqueueReadBuffer(device->queue(), buffer, CL_TRUE, 0, bytes(), dst, 0, nullptr, nullptr),
          "clEnqueueReadBuffer (transport)");
}

void Transport::write(const float* src) {
  std::lock_guard<std::mutex> g(device->lock());
  checkCL(clEnqueueWriteBuffer(device->queue(), buffer, CL_TRUE, 0, bytes(), src, 0, nullptr, nullptr),
          "clEnqueueWriteBuffer (transport)");
}

void Transport::withHostView(const std::function<void(const float*)>& f) const {
  cl_int s = CL_SUCCESS;
  void* p = nullptr;
  {
    std::lock_guard<std::mutex> g(device->lock());
    p = clEnqueueMapBuffer(device->queue(), buffer, CL_TRUE, CL_MAP_READ, 0, bytes(), 0, nullptr, nullptr, &s);
  }
  checkCL(s, "clEnqueueMapBuffer (transport)");
  try {
    f(static_cast<const float*>(p));
  } catch (...) {
    std::lock_guard<std::mutex> g(device->lock());
    clEnqueueUnmapMemObject(device->queue(), buffer, p, 0, nullptr, nullptr);
    clFinish(device->queue());
    throw;
  }
  std::lock_guard<std::mutex> g(device->lock());
  checkCL(clEnqueueUnmapMemObject(device->queue(), buffer, p, 0, nullptr, nullptr), "clEnqueueUnmapMemObject");
  checkCL(clFinish(device->queue()), "clFinish");
}

int64_t estimateBakeBytes(const SceneData& scene, const BakeOptions& o, double occludedFraction) {
  // runBake's peak, term by term from what it allocates (checked against the measured peak RSS in
  // tests/test_memory.cpp). Per level r: T = transport (channels x V x cells floats, one cl_mem);
  // I = 16 B per occluded ray (OccludedEntry); M = the occlusion mask (V x ceil(cells/32) words);
  // S = horizon-straddling cell lists; A = the merged IR operator (cols + vals, 8 B per non-zero,
  // plus rows); C = the IR chunk buffers (3 x channels x V x 64 floats) and energy buffers.
  // Tracing holds the per-block results, then the merged copy (the join hands blocks back as it
  // copies them: ~1.15 x (I + A + S) at its peak); DS holds T + M + S + A, then M and S are
  // released and IR holds T + C + A (the last level's I is released before T is allocated; earlier
  // levels keep theirs for the next level's reuse, and drop A after IR). A progressive bake also
  // holds the previous level's transport while it traces, and with overlap traces level r+1 while
  // level r is shaded.
  if (o.level < 0 || o.level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel));
  const double nv = double(scene.vertexCount());
  const double channels = (o.skipGrey && scene.greyAlbedo()) ? 1 : 3;
  const double f = std::min(1.0, std::max(0.0, occludedFraction));
  // Rays (cells above the horizon, or all) and straddling cells per vertex, on a sample of the vertices.
  const size_t total = scene.vertexCount();
  double referenced = 0;
  for (size_t v = 0; v < total; ++v)
    if (scene.referenced.empty() || scene.referenced[v]) referenced += 1;
  struct Level {
    double T, I, M, S, A, C, rows, tables;
  };
  auto level = [&](int r) {
    const CellLevel& cl = cellLevel(r);
    const int64_t cells = cl.count;
    // About 64k cell classifications per level (a progressive bake estimates every level before
    // its first is traced; 2^19 per level took ~3.5 ms of the level-0 budget).
    const size_t samples = size_t(std::max<int64_t>(32, std::min<int64_t>(256, (int64_t(1) << 16) / cells)));
    const size_t stride = std::max<size_t>(1, total / samples);
    double sampled = 0, rays = 0, straddle = 0;
    for (size_t v = 0; v < total && scene.normals.size() >= 3 * total; v += stride) {
      if (!scene.referenced.empty() && !scene.referenced[v]) continue;
      Vec3 n(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
      if (dot(n, n) == 0) continue;
      sampled += 1;
      for (int64_t j = 0; j < cells; ++j) {
        Horizon h = horizonClass(cl, j, n);
        if (h == Horizon::Straddles) straddle += 1;
        if (h != Horizon::Below || !o.skipHorizon) rays += 1;
      }
    }
    const double raysPerVertex = sampled > 0 ? rays / sampled : 0.5 * double(cells);
    const double straddlePerVertex = sampled > 0 ? straddle / sampled : 0;
    Level L;
    L.T = channels * nv * double(cells) * 4;
    const double occludedPerVertex = raysPerVertex * f;
    L.I = 16 * referenced * occludedPerVertex;
    L.M = nv * double((cells + 31) / 32) * 4 + 8 * (nv + 1);  // mask + I's row starts
    L.S = 4 * referenced * straddlePerVertex + 4 * (nv + 1);
    // A row: 3 (vertex, weight) pairs per front-facing occluded ray (about 3/4 of them), merged by
    // column; distinct columns saturate at the vertices a point sees, taken as 2% of the mesh.
    const double pairs = 3 * 0.75 * occludedPerVertex;
    const double seen = std::max(64.0, 0.02 * nv);
    const double perRow = pairs > 0 ? seen * (1 - std::exp(-pairs / seen)) : 0;
    L.rows = pairs > 0 ? referenced : 0;
    L.A = L.rows * (8 * perRow + 8);
    L.C = 3 * channels * nv * kIrWidth * 4 + 4 * channels * (L.rows + 2 * nv);
    L.tables = 408 * double(cells);  // the cached cellLevel tables (with the edge table)
    return L;
  };
  // Embree BVH (high quality: ~160 B per triangle with build scratch), the centred vertices, the
  // ray origins and near fields (48 B per vertex together); per ray thread, one vertex's cell
  // results, pairs and pending list.
  const double cellsR = double(cellCount(o.level));
  const int threads = std::max(1, o.threads > 0 ? o.threads : hardwareThreads());
  const double fixed = 160 * double(scene.triangleCount()) + 48 * nv + threads * cellsR * (16 + 4 + 24 * f) + (2 << 20);

  auto tracing = [](const Level& L) { return L.M + 1.15 * (L.I + L.A + L.S); };
  auto heldVisibility = [](const Level& L) { return L.I; };  // after its level: I only (M, S, A released)
  // DS holds the mask and the straddle list, and the horizon kernel's vertex per straddle entry
  // (as big as the list); IR then holds its chunk buffers.
  auto shadingLast = [](const Level& L) { return L.T + L.A + std::max(L.M + 2 * L.S, L.C); };
  double peak = 0, tables = 0;
  if (!o.progressive || o.level == 0) {
    Level L = level(o.level);
    tables = L.tables;
    peak = std::max(tracing(L), shadingLast(L));
  } else {
    Level prev{};
    for (int r = 0; r <= o.level; ++r) {
      Level L = level(r);
      tables += L.tables;
      // Tracing level r: level r-1's I (its rays are reused), its transport and, with overlap,
      // its IR chunk buffers (level r-1 is shaded meanwhile).
      double t = tracing(L) + heldVisibility(prev) + prev.T;
      if (o.overlap != 0 && r > 0) t += prev.C;
      peak = std::max(peak, t);
      if (r == o.level) {
        // The last level: its own I and the previous transport released before it is shaded.
        peak = std::max(peak, shadingLast(L));
      } else {
        peak = std::max(peak, shadingLast(L) + L.I);
      }
      prev = L;
    }
  }
  return int64_t(std::min(peak + fixed + tables, 9e18));
}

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
  setKernelArgs(kds, 0, t->buffer, cells, nv, channels, normals, albedo, vectorIrradiance, cellsPadded, mask, vis.wordsPerRow);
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
          straddleVertex, straddleCells);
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

namespace {

// The single-node backend of the level scheduler (progressive/scheduler.h): traces with Embree on
// this process's threads, shades on the local device, publishes through the caller's onLevel and
// checkpoints each level's rays to a file (progressive/checkpoint.h).
class LocalLevels final : public LevelBackend {
public:
  LocalLevels(const std::shared_ptr<ClDevice>& dev, const SceneData& scene, const SceneBvh& bvh, const BakeOptions& o,
              const BakeCallbacks& cb, uint32_t channels, int threads, const Timer& total, BakeResult& result)
      : dev_(dev), scene_(scene), bvh_(bvh), o_(o), cb_(cb), channels_(channels), threads_(threads), total_(total),
        result_(result), checkpoints_(o.progressive && !o.checkpoint.empty()),
        fingerprint_(checkpoints_ ? checkpointFingerprint(scene, o.skipHorizon, o.backFaces) : 0),
        irBuffers_(o.progressive ? newIrBuffers() : nullptr) {}

  // The levels to run: from 0 (one-shot: the level alone), or after the newest intact checkpoint
  // that matches this scene, reusing its rays.
  LevelPlan plan(bool overlap) {
    LevelPlan p;
    p.first = o_.progressive ? 0 : o_.level;
    p.last = o_.level;
    p.traceAhead = o_.progressive && overlap;
    if (!checkpoints_ || !o_.resume) return p;
    for (int r = o_.level - 1; r >= 0; --r) {
      Visibility v;
      if (!readCheckpoint(checkpointPath(o_.checkpoint, r), fingerprint_, scene_.vertexCount(), &v)) continue;
      bool primsValid = true;
      for (const OccludedEntry& e : v.entries)
        if (e.prim != kBackFace && e.prim >= scene_.triangleCount()) primsValid = false;
      if (!primsValid) continue;
      p.resumed = std::make_shared<Visibility>(std::move(v));
      p.first = r + 1;
      result_.resumedFromLevel = r;
      break;
    }
    return p;
  }

  std::shared_ptr<Visibility> trace(int level, const Visibility* previous) override {
    VisibilityOptions vo;
    vo.level = level;
    vo.threads = threads_;
    vo.skipHorizon = o_.skipHorizon;
    vo.backFaces = o_.backFaces;
    vo.previous = (o_.reuseRays && previous) ? previous : nullptr;
    vo.keepEntries = level < o_.level;  // only a next level reads I's entries
    // Near fields cost ~30 ms of the 2 cores to find (~50 when this was measured): a one-shot bake
    // at level 1 does not earn that back (trace 107 -> 141 ms; level 2 broke even, 3 and 4 gain
    // 6-10%); a progressive bake finds them at level 1 for levels 1 to R.
    vo.nearField = o_.progressive || level >= 2;
    // Levels before the last keep their freed memory with the allocator for the next level, which
    // reuses it at once (faulting pages back in cost ~25 ms by level 3); the last level, where the
    // peak comes, starts by handing back what they left and releases as it goes.
    vo.releaseMemory = !o_.progressive || level == o_.level;
    vo.spatialBlocks = !vo.releaseMemory;
    if (o_.progressive && level == o_.level && level > 0) releaseFreedMemory();
    if (cb_.live) {
      cb_.live->raysTraced = 0;
      vo.raysTraced = &cb_.live->raysTraced;
    }
    const BakeCallbacks& cb = cb_;
    if (cb.onProgress)
      vo.progress = [&cb, level](int64_t done, int64_t all) { return cb.onProgress(level, "trace", double(done), double(all)); };
    return std::make_shared<Visibility>(computeVisibility(scene_, bvh_, vo));
  }

  // DS and IR on the device, then the caller's onLevel; done when it returns.
  std::future<void> shade(int level, const std::shared_ptr<Visibility>& vis) override {
    if (level == o_.level) {
      // The last level's I is not needed once A is built (no later level reuses its rays): it was
      // not stored (keepEntries), or, resumed from a checkpoint, is released here.
      std::vector<OccludedEntry>().swap(vis->entries);
    }
    LevelReport rep = levelReportOf(*vis, channels_, o_.adaptive ? o_.threshold : 0.0);
    // The previous level's transport was published (the caller retained it if it wanted it).
    result_.transport.reset();
    std::shared_ptr<Transport> t = shadeDirect(dev_, scene_, *vis, channels_, rep);
    // Only DS reads the occlusion mask and the straddle lists (a next level reuses I's entries).
    std::vector<uint32_t>().swap(vis->occludedMask);
    std::vector<uint32_t>().swap(vis->straddleCells);
    std::vector<uint32_t>().swap(vis->straddleStart);
    if (level == o_.level) releaseFreedMemory();
    addInterreflections(dev_, scene_, vis->A, level, o_, channels_, *t, rep, cb_, irBuffers_.get());
    // A is this level's alone (the next level reuses I's entries, not A).
    vis->A = SparseRows();
    // The last level, where the peak comes, allocates its own (as a one-shot bake does).
    if (level + 1 >= o_.level) irBuffers_.reset();
    // A level before the last keeps A's pages for the next level's trace, which fills them at
    // once (returning and faulting them back cost ~7 ms by level 3; the peak comes later, at
    // the last level, and is unchanged: 384.5 MiB either way).
    if (level == o_.level) releaseFreedMemory();
    t->bounces = uint32_t(rep.bouncesRun);
    rep.transportBytes = int64_t(t->bytes());
    rep.peakRssBytes = peakRssBytes();
    rep.publishedMs = total_.ms();
    result_.levels.push_back(rep);
    result_.transport = t;
    if (cb_.onLevel && !cb_.onLevel(t, rep)) fail(PPRT_ERROR_CANCELLED, "bake cancelled after level " + std::to_string(level));
    // Published and not the last: the caller retained it if it wanted it.
    if (level < o_.level) result_.transport.reset();
    std::promise<void> done;
    done.set_value();
    return done.get_future();
  }

  // Written while the next level is traced (it only reads I, as the trace does).
  void checkpoint(int level, const std::shared_ptr<const Visibility>& vis) override {
    if (!checkpoints_) return;
    if (checkpointWrite_.valid()) checkpointWrite_.get();
    const std::string path = checkpointPath(o_.checkpoint, level);
    const uint64_t fingerprint = fingerprint_;
    checkpointWrite_ = std::async(std::launch::async, [vis, path, fingerprint] { writeCheckpoint(path, *vis, fingerprint); });
  }

  // The bake is complete: its checkpoints are no longer needed.
  void finish() {
    if (checkpointWrite_.valid()) checkpointWrite_.get();
    if (checkpoints_)
      for (int r = 0; r < o_.level; ++r) std::remove(checkpointPath(o_.checkpoint, r).c_str());
  }

private:
  const std::shared_ptr<ClDevice>& dev_;
  const SceneData& scene_;
  const SceneBvh& bvh_;
  const BakeOptions& o_;
  const BakeCallbacks& cb_;
  const uint32_t channels_;
  const int threads_;
  const Timer& total_;
  BakeResult& result_;
  const bool checkpoints_;
  const uint64_t fingerprint_;
  std::shared_ptr<IrBuffers> irBuffers_;
  std::future<void> checkpointWrite_;
};

}  // namespace

BakeResult runBake(const std::shared_ptr<ClDevice>& dev, const std::shared_ptr<const SceneData>& scenePtr,
                   const BakeOptions& o, const BakeCallbacks& cb) {
  Timer total;
  const SceneData& scene = *scenePtr;
  if (o.level < 0 || o.level > kMaxLevel)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "level must be in 0.." + std::to_string(kMaxLevel));
  if (o.bounces < 0) fail(PPRT_ERROR_INVALID_ARGUMENT, "bounces must be >= 0");
  if (!(o.threshold >= 0)) fail(PPRT_ERROR_INVALID_ARGUMENT, "threshold must be >= 0");
  double budget = o.maxMemory > 0 ? o.maxMemory : 0.8 * double(physicalMemoryBytes());
  const bool overlap = o.overlap < 0 ? !dev->isCpu() : o.overlap != 0;
  BakeOptions resolved = o;
  resolved.overlap = overlap ? 1 : 0;
  int64_t estimate = estimateBakeBytes(scene, resolved);
  if (double(estimate) > budget)
    fail(PPRT_ERROR_OUT_OF_MEMORY, "the bake needs about " + std::to_string(estimate >> 20) + " MiB, above the budget of " +
                                       std::to_string(int64_t(budget) >> 20) +
                                       " MiB (max_memory); use a lower level or RGB->grey albedo");
  const uint32_t channels = (o.skipGrey && scene.greyAlbedo()) ? 1u : 3u;
  const int threads = o.threads > 0 ? o.threads : dev->threads();

  Timer bvhTimer;
  SceneBvh bvh(dev->embree(), scene, o.progressive ? RTC_BUILD_QUALITY_MEDIUM : RTC_BUILD_QUALITY_HIGH);
  double bvhMs = bvhTimer.ms();
  std::string embreeError = dev->takeEmbreeError();
  if (!embreeError.empty()) fail(PPRT_ERROR_EMBREE, embreeError);

  BakeResult result;
  LocalLevels levels(dev, scene, bvh, o, cb, channels, threads, total, result);
  runLevels(levels, levels.plan(overlap));
  levels.finish();

  nlohmann::json j;
  j["vertices"] = scene.vertexCount();
  j["triangles"] = scene.triangleCount();
  j["input_triangles"] = scene.inputTriangles;
  j["unreferenced_vertices"] = scene.unreferencedVertices;
  j["degenerate_triangles"] = scene.degenerateTriangles;
  j["channels"] = channels;
  j["grey_albedo"] = scene.greyAlbedo();
  j["bvh_ms"] = bvhMs;
  j["threads"] = threads;
  j["device"] = dev->name();
  j["options"] = {{"level", o.level},           {"bounces", o.bounces},           {"threshold", o.threshold},
                  {"progressive", o.progressive}, {"overlap", overlap},           {"skip_horizon", o.skipHorizon},
                  {"skip_grey", o.skipGrey},     {"skip_unoccluded", o.skipUnoccluded}, {"adaptive", o.adaptive},
                  {"reuse_rays", o.reuseRays},   {"back_faces", backFaceRuleName(o.backFaces)}};
  j["overlap_option"] = o.overlap < 0 ? "auto" : (o.overlap ? "on" : "off");
  j["memory_estimate_bytes"] = estimate;
  j["resumed_from_level"] = result.resumedFromLevel;
  j["levels"] = nlohmann::json::array();
  for (auto& r : result.levels) j["levels"].push_back(levelReportJson(r));
  j["total_ms"] = total.ms();
  j["peak_rss_bytes"] = peakRssBytes();
  result.reportJson = j.dump(2);
  if (result.transport) result.transport->report = result.reportJson;
  return result;
}

void saveTransport(const Transport& t, const std::string& path) {
  TransportFile f = transportFileOf(t.positions, t.normals, t.triangles, t.level, t.channels, t.bounces, t.report);
  // No second copy of the transport in memory.
  t.withHostView([&](const float* data) {
    f.transportView = data;
    f.transportViewCount = t.floatCount();
    writeTransportFile(path, f);
  });
}

void relight(const Transport& t, cl_mem light, size_t lightOffsetFloats, cl_mem out, size_t outOffsetFloats) {
  ClDevice& dev = *t.device;
  std::lock_guard<std::mutex> g(dev.lock());
  cl_context ctx = dev.context();
  cl_command_queue q = dev.queue();
  const uint32_t cellsPadded = uint32_t(roundUp(t.cells, 32));
  ClBuffer planar(ctx, CL_MEM_READ_WRITE, size_t(3) * cellsPadded * sizeof(float));
  cl_kernel kp = dev.kernel("pprt_light_planar");
  setKernelArgs(kp, 0, light, uint32_t(lightOffsetFloats), t.cells, planar.get(), cellsPadded);
  size_t gp = roundUp(cellsPadded, kRowGroup), lp = kRowGroup;
  checkCL(clEnqueueNDRangeKernel(q, kp, 1, nullptr, &gp, &lp, 0, nullptr, nullptr), "pprt_light_planar");
  cl_kernel kr = dev.kernel("pprt_relight");
  setKernelArgs(kr, 0, t.buffer, t.vertices, t.cells, t.channels, planar.get(), cellsPadded, out, uint32_t(outOffsetFloats));
  size_t gr = roundUp(std::max<uint32_t>(t.vertices, 1), kRowGroup), lr = kRowGroup;
  checkCL(clEnqueueNDRangeKernel(q, kr, 1, nullptr, &gr, &lr, 0, nullptr, nullptr), "pprt_relight");
  // The planar buffer is released on return; OpenCL keeps it alive until the kernels finish.
}

std::vector<float> relightHost(const Transport& t, const std::vector<float>& lightCells) {
  if (lightCells.size() != size_t(3) * t.cells)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "light has " + std::to_string(lightCells.size() / 3) + " cells, transport has " +
                                          std::to_string(t.cells));
  cl_context ctx = t.device->context();
  ClBuffer light(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, lightCells.size() * sizeof(float),
                 const_cast<float*>(lightCells.data()));
  ClBuffer out(ctx, CL_MEM_WRITE_ONLY, size_t(3) * t.vertices * sizeof(float));
  relight(t, light.get(), 0, out.get(), 0);
  std::vector<float> rgb(size_t(3) * t.vertices);
  std::lock_guard<std::mutex> g(t.device->lock());
  checkCL(clEnqueueReadBuffer(t.device->queue(), out.get(), CL_TRUE, 0, rgb.size() * sizeof(float), rgb.data(), 0,
                              nullptr, nullptr),
          "read relight output");
  return rgb;
}

} // namespace pprt
