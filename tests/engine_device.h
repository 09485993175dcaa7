// The OpenCL + Embree device the engine-level tests share: one per test process, default options.
#pragma once
#include <map>
#include <memory>
#include <string>

#include "device/cl_device.h"

namespace pprt_test {

inline std::shared_ptr<pprt::ClDevice> engineDevice() {
  static std::shared_ptr<pprt::ClDevice> dev =
      std::make_shared<pprt::ClDevice>(std::map<std::string, std::string>{}, nullptr);
  return dev;
}

}  // namespace pprt_test
