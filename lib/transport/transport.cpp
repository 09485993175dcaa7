#include "transport/transport.h"

#include <algorithm>

#include "device/opencl.h"
#include "sphere/cells.h"
#include "transport/launch.h"
#include "transport/transport_file.h"

namespace pprt {

Transport::Transport(std::shared_ptr<ClDevice> dev, uint32_t v, uint32_t lvl, uint32_t ch)
    : device(std::move(dev)), vertices(v), cells(uint32_t(cellCount(int(lvl)))), level(lvl), channels(ch) {
  cl_int s = CL_SUCCESS;
  const size_t size = std::max<size_t>(bytes(), 16);
  // PoCL's own allocation: it reuses the pages the trace just released, which are far cheaper to
  // touch than fresh ones (transparent huge pages, which take fresh memory, slow the DS pass).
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

}  // namespace pprt
