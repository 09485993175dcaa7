// Byte-level serialisation for cluster messages: plain little-endian copies of PODs and vectors,
// with bounds checks on read so a truncated or corrupt message is an error naming what was short
// (a "bad task"), never a crash.
#pragma once
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "core/common.h"

namespace pprt::cluster {

using Bytes = std::vector<uint8_t>;

class ByteWriter {
public:
  Bytes& bytes() { return out_; }
  Bytes take() { return std::move(out_); }
  template <typename T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable<T>::value, "POD only");
    append(&v, sizeof(T));
  }
  template <typename T>
  void putVec(const std::vector<T>& v) {
    putVec(v.data(), v.size());
  }
  template <typename T>
  void putVec(const T* data, size_t n) {
    static_assert(std::is_trivially_copyable<T>::value, "POD only");
    put<uint64_t>(n);
    append(data, n * sizeof(T));
  }
  void putString(const std::string& s) { putVec(s.data(), s.size()); }
  void append(const void* p, size_t n) {
    if (n == 0) return;
    size_t at = out_.size();
    out_.resize(at + n);
    std::memcpy(out_.data() + at, p, n);
  }

private:
  Bytes out_;
};

class ByteReader {
public:
  ByteReader(const uint8_t* data, size_t n, const char* what) : p_(data), n_(n), what_(what) {}
  explicit ByteReader(const Bytes& b, const char* what = "message") : ByteReader(b.data(), b.size(), what) {}
  template <typename T>
  T get() {
    T v;
    take(&v, sizeof(T));
    return v;
  }
  template <typename T>
  std::vector<T> getVec() {
    uint64_t n = get<uint64_t>();
    if (n > (n_ - at_) / (sizeof(T) ? sizeof(T) : 1)) short_("a vector of " + std::to_string(n) + " items");
    std::vector<T> v(static_cast<size_t>(n));
    take(v.data(), size_t(n) * sizeof(T));
    return v;
  }
  std::string getString() {
    std::vector<char> c = getVec<char>();
    return std::string(c.begin(), c.end());
  }
  void take(void* dst, size_t n) {
    if (n > n_ - at_) short_(std::to_string(n) + " bytes");
    if (n) std::memcpy(dst, p_ + at_, n);
    at_ += n;
  }
  size_t left() const { return n_ - at_; }

private:
  [[noreturn]] void short_(const std::string& want) {
    fail(PPRT_ERROR_INVALID_ARGUMENT, std::string(what_) + " is truncated or corrupt: wanted " + want + " at byte " +
                                          std::to_string(at_) + " of " + std::to_string(n_));
  }
  const uint8_t* p_;
  size_t n_, at_ = 0;
  const char* what_;
};

}  // namespace pprt::cluster
