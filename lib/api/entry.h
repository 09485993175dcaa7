// For C entry points defined outside api.cpp (the tools library, lib/tools): they report errors
// through the same machinery as api.cpp's own (the calling thread's message for the device, the
// device's error callback) and read the same handles.
#pragma once
#include <memory>
#include <string>

#include "api/handles.h"
#include "core/common.h"
#include "pprt/pprt.h"

namespace pprt::api {

// Call inside a catch block: records the exception being handled for device exactly as api.cpp's
// entry points do and returns its PPRTError.
PPRTError recordCurrentException(PPRTDevice device);

// The environment's committed map, shared (a later commit swaps in a new one without touching it);
// INVALID_OPERATION before pprtCommitEnvironment.
std::shared_ptr<const EnvironmentMap> committedMap(PPRTEnvironment env);

// Runs body as the body of a C entry point: PPRT_ERROR_NONE, or the error it threw, recorded for device.
template <typename Body>
PPRTError guard(PPRTDevice device, Body&& body) {
  try {
    body();
    return PPRT_ERROR_NONE;
  } catch (...) {
    return recordCurrentException(device);
  }
}

inline void requireNonNull(const void* pointer, const char* what) {
  if (!pointer) fail(PPRT_ERROR_INVALID_ARGUMENT, std::string(what) + " is NULL");
}

}  // namespace pprt::api
