// zlib blocks for broadcasts (docs/cluster.md): data is cut into blocks of at most blockBytes raw bytes,
// each compressed on its own (compress2, level 1: the paper's choice of zlib, at the speed level,
// which pays for itself on Gigabit Ethernet), so a broadcast is a pipeline of messages that each stay
// far below MPI's int count limit, and the receiver can decompress block k while k+1 is in flight.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace pprt::cluster {

constexpr size_t kDefaultBlockBytes = size_t(4) << 20;

// A block as sent: raw size, payload size, and whether the payload is zlib data or the raw bytes
// (kept raw when compression does not shrink it, or when compression is off).
struct Block {
  uint64_t rawBytes = 0;
  uint64_t payloadBytes = 0;
  uint64_t compressed = 0;
  std::vector<uint8_t> payload;
};

Block encodeBlock(const uint8_t* data, size_t n, bool compress, int level = 1);
// Writes rawBytes bytes to dst; throws INVALID_ARGUMENT on corrupt data or a size mismatch.
void decodeBlock(const uint8_t* payload, size_t payloadBytes, bool compressed, uint8_t* dst, size_t rawBytes);

size_t blockCount(size_t bytes, size_t blockBytes);

}  // namespace pprt::cluster
