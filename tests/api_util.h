// Devices and error messages of the public C API, for the tests that use it.
#pragma once
#include <catch2/catch.hpp>

#include <string>

#include "pprt/pprt.h"

namespace pprt_test {

// A new device with default options, committed; nullptr (with the message) on failure.
inline PPRTError newCommittedDevice(PPRTDevice* dev, const char* selector = nullptr) {
  PPRTError e = pprtNewDevice(dev);
  if (e != PPRT_ERROR_NONE) return e;
  if (selector) e = pprtSetDeviceString(*dev, "device", selector);
  if (e == PPRT_ERROR_NONE) e = pprtCommitDevice(*dev);
  if (e != PPRT_ERROR_NONE) {
    pprtReleaseDevice(*dev);
    *dev = nullptr;
  }
  return e;
}

// The calling thread's pending error message on dev (taken: the next query sees later errors only).
inline std::string errorMessage(PPRTDevice dev) {
  const char* m = nullptr;
  pprtGetDeviceError(dev, &m);
  return m ? m : "";
}

}  // namespace pprt_test
