// Rows split into contiguous ranges, one per hardware thread (at least minRows rows each):
// f(begin, end, thread). The first exception a range throws is rethrown here after all join.
#pragma once
#include <algorithm>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace pprt {

template <class F>
void forRowRanges(size_t rows, size_t minRows, F f) {
  const size_t threads =
      std::max<size_t>(1, std::min<size_t>(std::thread::hardware_concurrency(), (rows + minRows - 1) / minRows));
  if (threads == 1) return f(size_t(0), rows, size_t(0));
  std::vector<std::thread> pool;
  std::exception_ptr error;
  std::mutex lock;
  for (size_t k = 0; k < threads; ++k)
    pool.emplace_back([&, k] {
      try {
        f(rows * k / threads, rows * (k + 1) / threads, k);
      } catch (...) {
        std::lock_guard<std::mutex> g(lock);
        if (!error) error = std::current_exception();
      }
    });
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace pprt
