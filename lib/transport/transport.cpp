#include "transport/transport.h"

#include <algorithm>

#include "device/opencl.h"
#include "sphere/cells.h"
#include "transport/launch.h"
#include "transport/transport_file.h"

namespace pprt {

namespace {
const uint32_t kZeros[4] = {0, 0, 0, 0};  // what an empty buffer holds
}  // namespace

Transport::Transport(std::shared_ptr<ClDevice> dev, uint32_t v, uint32_t lvl, uint32_t ch)
    : device(std::move(dev)), vertices(v), cells(uint32_t(cellCount(int(lvl)))), level(lvl), channels(ch) {
  cl_int s = CL_SUCCESS;
  const size_t size = std::max<size_t>(bytes(), 16);
  // PoCL's own allocation: it reuses the pages the trace just released, which are far cheaper to
  // touch than fresh ones (transparent huge pages, which take fresh memory, slow the DS pass).
  buffer = clCreateBuffer(device->context(), CL_MEM_READ_WRITE | CL_MEM_ALLOC_HOST_PTR, size, nullptr, &s);
  checkCL(s, "clCreateBuffer (transport)");
}

Transport::Transport(std::shared_ptr<ClDevice> dev, std::shared_ptr<const HaarTransport> h)
    : device(std::move(dev)), haar(std::move(h)) {
  vertices = haar->vertices;
  cells = haar->cells;
  level = haar->level;
  channels = haar->channels;
  // The host arrays are immutable: the device reads them in place (no copy on a CPU device).
  auto view = [&](const void* data, size_t bytes, const char* what) {
    cl_int s = CL_SUCCESS;
    cl_mem m = clCreateBuffer(device->context(), CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, bytes ? bytes : 16,
                              const_cast<void*>(bytes ? data : static_cast<const void*>(kZeros)), &s);
    checkCL(s, (std::string("clCreateBuffer (Haar ") + what + ")").c_str());
    return m;
  };
  try {
    haarBuffers[0] = view(haar->masks.data(), haar->masks.size() * 4, "masks");
    haarBuffers[1] = view(haar->values.data(), haar->values.size() * 2, "values");
    haarBuffers[2] = view(haar->offsets.data(), haar->offsets.size() * 8, "offsets");
    haarBuffers[3] = view(haar->scales.data(), haar->scales.size() * 4, "scales");
  } catch (...) {
    for (cl_mem m : haarBuffers)
      if (m) clReleaseMemObject(m);
    throw;
  }
}

Transport::~Transport() {
  if (buffer) clReleaseMemObject(buffer);
  if (haarIndexBuffer) clReleaseMemObject(haarIndexBuffer);
  for (cl_mem m : haarBuffers)
    if (m) clReleaseMemObject(m);
}

void Transport::read(float* dst) const {
  if (compact()) {
    std::vector<float> scratch(size_t(1) << (2 * level));
    for (size_t r = 0; r < haar->rows(); ++r) decompressHaarRow(*haar, r, dst + r * cells, scratch.data());
    return;
  }
  std::lock_guard<std::mutex> g(device->lock());
  checkCL(clEnqueueReadBuffer(device->queue(), buffer, CL_TRUE, 0, bytes(), dst, 0, nullptr, nullptr),
          "clEnqueueReadBuffer (transport)");
}

void Transport::write(const float* src) {
  if (compact()) fail(PPRT_ERROR_INVALID_OPERATION, "a compact transport cannot be overwritten");
  std::lock_guard<std::mutex> g(device->lock());
  checkCL(clEnqueueWriteBuffer(device->queue(), buffer, CL_TRUE, 0, bytes(), src, 0, nullptr, nullptr),
          "clEnqueueWriteBuffer (transport)");
}

void Transport::withHostView(const std::function<void(const float*)>& f) const {
  if (compact()) {
    std::vector<float> dense(floatCount());
    read(dense.data());
    f(dense.data());
    return;
  }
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

std::shared_ptr<Transport> compressTransport(const Transport& t, const HaarBudget& budget) {
  std::shared_ptr<HaarTransport> h;
  t.withHostView([&](const float* dense) {
    h = std::make_shared<HaarTransport>(compressHaar(dense, t.vertices, t.level, t.channels, budget));
  });
  auto c = std::make_shared<Transport>(t.device, std::shared_ptr<const HaarTransport>(std::move(h)));
  c->bounces = t.bounces;
  c->positions = t.positions;
  c->normals = t.normals;
  c->triangles = t.triangles;
  c->report = t.report;
  return c;
}

void saveTransport(const Transport& t, const std::string& path) {
  TransportFile f = transportFileOf(t.positions, t.normals, t.triangles, t.level, t.channels, t.bounces, t.report);
  if (t.compact()) {
    f.haar = t.haar;
    writeTransportFile(path, f);
    return;
  }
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
  if (t.compact()) {
    const bool wide = t.cells - 1 > 0xffffu;
    if (!t.haarIndexBuffer) {
      auto upload = [&](const auto& index) {
        cl_int s = CL_SUCCESS;
        using Index = typename std::decay_t<decltype(index)>::value_type;
        const void* src = index.empty() ? static_cast<const void*>(kZeros) : index.data();
        cl_mem m = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                  std::max<size_t>(index.size() * sizeof(Index), 16), const_cast<void*>(src), &s);
        checkCL(s, "clCreateBuffer (Haar indices)");
        return m;
      };
      t.haarIndexBuffer = wide ? upload(haarIndices<uint32_t>(*t.haar)) : upload(haarIndices<uint16_t>(*t.haar));
    }
    ClBuffer coefficients(ctx, CL_MEM_READ_WRITE, size_t(t.cells) * 4 * sizeof(float));
    ClBuffer scratch(ctx, CL_MEM_READ_WRITE, size_t(3) * t.cells * sizeof(float));
    cl_kernel kl = dev.kernel("pprt_light_haar");
    setKernelArgs(kl, 0, light, uint32_t(lightOffsetFloats), t.level, coefficients.get(), scratch.get());
    size_t gl = 18;
    checkCL(clEnqueueNDRangeKernel(q, kl, 1, nullptr, &gl, nullptr, 0, nullptr, nullptr), "pprt_light_haar");
    cl_kernel kh = dev.kernel(wide ? "pprt_relight_haar_wide" : "pprt_relight_haar");
    setKernelArgs(kh, 0, t.haarIndexBuffer, t.haarBuffers[1], t.haarBuffers[2], t.haarBuffers[3], t.vertices,
                  t.channels, coefficients.get(), out, uint32_t(outOffsetFloats));
    size_t gr = roundUp(std::max<uint32_t>(t.vertices, 1), kRowGroup), lr = kRowGroup;
    checkCL(clEnqueueNDRangeKernel(q, kh, 1, nullptr, &gr, &lr, 0, nullptr, nullptr), "pprt_relight_haar");
    return;
  }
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

}  // namespace pprt
