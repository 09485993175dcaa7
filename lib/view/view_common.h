// Shared by lib/view: the library's error message, and the one place that reads pprt's messages (so
// a change of pprt's error API is adapted here only).
#pragma once
#include <string>

#include "pprt/pprt.h"

namespace pprt_view {

// Records code and message as the calling thread's error (unless one is pending: the first is kept,
// for pprtGetViewError) and returns code.
PPRTError fail(PPRTError code, const std::string& message);
// The device's last message for a failed pprt call on it, as this library's message.
PPRTError failFromDevice(PPRTError code, PPRTDevice device);
// The device's last message, for errors reported another way (the page's bake status).
std::string deviceMessage(PPRTDevice device);

PPRTError newDefaultScene(PPRTDevice device, PPRTScene* scene);

}  // namespace pprt_view
