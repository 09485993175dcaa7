// Test hook of the .pprt writer (io/pprt_file.h): for tests only, not a product option.
#pragma once
#include <cstddef>

namespace pprt {

// Raw bytes per block the writer uses: default 8 MiB, at most 64 MiB (the format's limit, which the reader
// enforces). Tests lower it to get many-block files cheaply. Returns the previous value.
size_t setTransportBlockBytes(size_t bytes);

}  // namespace pprt
