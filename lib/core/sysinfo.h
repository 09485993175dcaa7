// Machine facts and timing used by reports and memory budgets.
#pragma once
#include <chrono>
#include <cstdint>

namespace pprt {

int64_t peakRssBytes();         // VmHWM of this process
int64_t currentRssBytes();      // VmRSS of this process
int64_t physicalMemoryBytes();
int hardwareThreads();          // cores this process may use (affinity-aware)
// Hands freed heap pages back to the system (glibc keeps them otherwise, and a bake's big
// temporaries would count against the next stage's peak).
void releaseFreedMemory();

class Timer {
public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  double ms() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_).count();
  }
  void reset() { start_ = std::chrono::steady_clock::now(); }

private:
  std::chrono::steady_clock::time_point start_;
};

} // namespace pprt
