// The one set of OpenCL helpers every stage uses: an error check that names the call and the
// OpenCL error, a buffer that owns its cl_mem, and a kernel argument setter.
#pragma once
#include <CL/cl.h>

#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

namespace pprt {

// Throws pprt::Error(PPRT_ERROR_OPENCL) ("OpenCL: WHAT failed: CL_NAME (code)") on failure; an
// allocation failure throws PPRT_ERROR_OUT_OF_MEMORY instead.
void checkCL(cl_int status, const char* what);
const char* clErrorName(cl_int status);

// Owns one cl_mem (released on destruction). Zero bytes give a 16-byte placeholder without host
// memory, so a kernel still gets a valid argument for an empty input.
class ClBuffer {
public:
  ClBuffer() = default;
  ClBuffer(cl_context context, cl_mem_flags flags, size_t bytes, const void* host = nullptr,
           const char* what = "clCreateBuffer") {
    if (bytes == 0) {
      flags &= ~cl_mem_flags(CL_MEM_USE_HOST_PTR | CL_MEM_COPY_HOST_PTR);
      host = nullptr;
    }
    cl_int status = CL_SUCCESS;
    mem_ = clCreateBuffer(context, flags, std::max<size_t>(bytes, 16), const_cast<void*>(host), &status);
    checkCL(status, what);
  }
  ~ClBuffer() { reset(); }
  ClBuffer(ClBuffer&& other) noexcept : mem_(std::exchange(other.mem_, nullptr)) {}
  ClBuffer& operator=(ClBuffer&& other) noexcept {
    if (this != &other) {
      reset();
      mem_ = std::exchange(other.mem_, nullptr);
    }
    return *this;
  }
  ClBuffer(const ClBuffer&) = delete;
  ClBuffer& operator=(const ClBuffer&) = delete;

  cl_mem get() const { return mem_; }
  void reset() {
    if (mem_) clReleaseMemObject(mem_);
    mem_ = nullptr;
  }

private:
  cl_mem mem_ = nullptr;
};

// A read-only input the device reads in place where it can (PoCL: no copy); v must outlive it.
template <typename T>
ClBuffer inputBuffer(cl_context context, const std::vector<T>& v) {
  return ClBuffer(context, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, v.size() * sizeof(T), v.data());
}

// Sets kernel arguments index, index + 1, ... from the values given (each by its own size).
inline void setKernelArgs(cl_kernel, cl_uint) {}
template <typename A, typename... Rest>
void setKernelArgs(cl_kernel kernel, cl_uint index, const A& a, const Rest&... rest) {
  checkCL(clSetKernelArg(kernel, index, sizeof(A), &a), "clSetKernelArg");
  setKernelArgs(kernel, index + 1, rest...);
}

}  // namespace pprt
