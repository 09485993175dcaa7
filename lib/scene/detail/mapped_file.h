// Internal to lib/scene: a mesh file mapped read-only, for the format scans (detail/scan.h).
#pragma once
#include <cstddef>
#include <string>

namespace pprt {
namespace detail {

// The whole file, mapped read-only: the scans touch every byte once, without a copy. Throws
// PPRT_ERROR_IO for a file that is missing, unreadable, a directory or empty.
class MappedFile {
public:
  explicit MappedFile(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  const char* data() const { return data_; }
  size_t size() const { return size_; }

private:
  const char* data_ = nullptr;
  size_t size_ = 0;
};

} // namespace detail
} // namespace pprt
