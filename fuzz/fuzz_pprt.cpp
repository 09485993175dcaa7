// libFuzzer harness: the .pprt reader (pprt::readTransportFile). A file it accepts must be
// self-consistent (sizes match the header, indices in range) and must survive a write/read round trip.
#include <zlib.h>

#include <cstring>
#include <vector>

#include "common.h"
#include "io/pprt_file.h"

namespace {

uint32_t get32(const uint8_t* p) { return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24; }
uint64_t get64(const uint8_t* p) { return uint64_t(get32(p)) | uint64_t(get32(p + 4)) << 32; }
void put32(uint8_t* p, uint32_t v) {
  for (int k = 0; k < 4; ++k) p[k] = uint8_t(v >> (8 * k));
}

// Mutations almost never keep the checksums right, which would keep the fuzzer at the CRC checks:
// the copy gets a recomputed header CRC, and every block whose zlib stream inflates gets the CRC of
// what it inflates to, so the size and section logic behind the checks is fuzzed too.
std::vector<uint8_t> fixChecksums(const uint8_t* data, size_t size) {
  std::vector<uint8_t> f(data, data + size);
  if (size < 16) return f;
  const uint32_t hb = get32(&f[12]);
  if (hb < 52 || hb > 4096 || hb % 4 != 0 || hb > size) return f;
  put32(&f[hb - 4], uint32_t(crc32(0, f.data(), uInt(hb - 4))));
  size_t pos = hb;
  std::vector<uint8_t> raw;
  while (pos + 24 <= size) {
    const uint64_t rawBytes = get64(&f[pos + 4]), packed = get64(&f[pos + 12]);
    if (packed > size - pos - 24 || rawBytes > (1u << 20)) break;
    raw.resize(size_t(rawBytes) + 1);
    uLongf n = uLongf(raw.size());
    if (uncompress(raw.data(), &n, &f[pos + 24], uLong(packed)) == Z_OK && n == rawBytes)
      put32(&f[pos + 20], uint32_t(crc32(0, raw.data(), uInt(n))));
    pos += 24 + size_t(packed);
  }
  return f;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::vector<uint8_t> fixed = fixChecksums(data, size);
  const bool same = size == 0 || std::memcmp(fixed.data(), data, size) == 0;
  for (int pass = 0; pass < (same ? 1 : 2); ++pass) {
  const std::string path = pass == 0 ? pprt_fuzz::writeInput(data, size, "input.pprt")
                                     : pprt_fuzz::writeInput(fixed.data(), size, "fixed.pprt");
  pprt_fuzz::guarded([&] {
    pprt::TransportFile t = pprt::readTransportFile(path);
    if (t.transport.size() != size_t(t.channels) * t.vertexCount * t.cellCount) std::abort();
    if (t.positions.size() != size_t(3) * t.vertexCount || t.normals.size() != t.positions.size()) std::abort();
    for (uint32_t i : t.triangles)
      if (i >= t.vertexCount) std::abort();
    static const size_t previous = pprt::setTransportBlockBytes(1 << 16);  // small blocks: cheap writes
    (void)previous;
    const std::string copy = pprt_fuzz::folder() + "/copy.pprt";
    pprt::writeTransportFile(copy, t);
    pprt::TransportFile u = pprt::readTransportFile(copy);
    if (u.transport.size() != t.transport.size() || u.report != t.report || u.triangles != t.triangles) std::abort();
  });
  }
  return 0;
}
