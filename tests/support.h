// Helpers shared by the Catch2 tests: the procedural meshes (shapes.h), data paths, temporary files.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "scene/scene.h"
#include "shapes.h"

namespace pprt_test {

// The real-data suite (cases tagged [data], run by tests/data_suite.sh): PPRT_DATA_DIR, else the
// build-time default ../shared/data. dataFile fails the test (REQUIRE) when the file is missing, or
// when called outside the data suite: a core test must make what it reads.
std::string dataDir();
std::string dataFile(const std::string& relative);
// A fresh empty temporary directory for this test process.
std::string tempDir();

}  // namespace pprt_test
