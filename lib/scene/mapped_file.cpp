// MappedFile (detail/mapped_file.h): open, stat and mmap, each failure a specific error.
#include "scene/detail/mapped_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "scene/detail/build.h"

namespace pprt {
namespace detail {

MappedFile::MappedFile(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) ioFail(path, std::string("cannot open: ") + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    int e = errno;
    ::close(fd);
    ioFail(path, std::string("cannot stat: ") + std::strerror(e));
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd);
    ioFail(path, "is a directory, not a mesh file");
  }
  size_ = size_t(st.st_size);
  if (size_ == 0) {
    ::close(fd);
    ioFail(path, "empty file");
  }
  void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
  int e = errno;
  ::close(fd);
  if (p == MAP_FAILED) ioFail(path, std::string("cannot read: ") + std::strerror(e));
  data_ = static_cast<const char*>(p);
}

MappedFile::~MappedFile() { ::munmap(const_cast<char*>(data_), size_); }

} // namespace detail
} // namespace pprt
