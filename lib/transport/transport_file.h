// The one place a level's .pprt contents are put together (docs/design.md, ".pprt files"): the
// header fields and the geometry the transport belongs to. The transport floats are the caller's
// to attach (host floats moved in, or a view of a mapped device buffer), so T is not copied here.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "io/pprt_file.h"

namespace pprt {

TransportFile transportFileOf(const std::vector<float>& positions, const std::vector<float>& normals,
                              const std::vector<uint32_t>& triangles, uint32_t level, uint32_t channels,
                              uint32_t bounces, std::string report);

}  // namespace pprt
