#include "support.h"

#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <unistd.h>


namespace fs = std::filesystem;

namespace pprt_test {

std::string dataDir() {
  const char* env = std::getenv("PPRT_DATA_DIR");
  std::string dir = env && *env ? env : PPRT_TEST_DATA_DIR;
  return fs::is_directory(dir) ? dir : std::string();
}

std::string dataFile(const std::string& relative) {
  const char* suite = std::getenv("PPRT_DATA_SUITE");
  INFO("a core test read the real data (" << relative << "): tag it [data] or make the file");
  REQUIRE((suite && std::string(suite) == "1"));
  std::string dir = dataDir();
  INFO("PPRT_DATA_DIR must point at the shared test data (../shared/data)");
  REQUIRE(!dir.empty());
  std::string path = dir + "/" + relative;
  INFO("missing data file " << path);
  REQUIRE(fs::exists(path));
  return path;
}

std::string tempDir() {
  static std::atomic<int> counter{0};
  fs::path p = fs::temp_directory_path() /
               ("pprt-test-" + std::to_string(getpid()) + "-" + std::to_string(counter++));
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

}  // namespace pprt_test
