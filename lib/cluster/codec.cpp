#include "cluster/codec.h"

#include <zlib.h>

#include <cstring>
#include <string>

#include "core/common.h"

namespace pprt::cluster {

Block encodeBlock(const uint8_t* data, size_t n, bool compress, int level) {
  Block b;
  b.rawBytes = n;
  if (compress && n > 0) {
    uLongf bound = compressBound(uLong(n));
    b.payload.resize(bound);
    if (compress2(b.payload.data(), &bound, data, uLong(n), level) != Z_OK)
      fail(PPRT_ERROR_OUT_OF_MEMORY, "zlib compress2 failed on a block of " + std::to_string(n) + " bytes");
    if (bound < n) {
      b.payload.resize(bound);
      b.payloadBytes = bound;
      b.compressed = 1;
      return b;
    }
  }
  b.payload.assign(data, data + n);
  b.payloadBytes = n;
  b.compressed = 0;
  return b;
}

void decodeBlock(const uint8_t* payload, size_t payloadBytes, bool compressed, uint8_t* dst, size_t rawBytes) {
  if (!compressed) {
    if (payloadBytes != rawBytes)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "broadcast block: raw block of " + std::to_string(payloadBytes) +
                                            " bytes where " + std::to_string(rawBytes) + " were announced");
    if (rawBytes) std::memcpy(dst, payload, rawBytes);
    return;
  }
  uLongf out = uLongf(rawBytes);
  int rc = uncompress(dst, &out, payload, uLong(payloadBytes));
  if (rc != Z_OK || out != rawBytes)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "broadcast block: zlib uncompress failed (" + std::to_string(rc) + ", " +
                                          std::to_string(out) + " of " + std::to_string(rawBytes) + " bytes)");
}

size_t blockCount(size_t bytes, size_t blockBytes) { return blockBytes ? (bytes + blockBytes - 1) / blockBytes : 0; }

}  // namespace pprt::cluster
