#include "progressive/checkpoint.h"

#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <vector>

#include "io/pprt_file.h"
#include "sphere/cells.h"

namespace pprt {

namespace {

constexpr char kMagic[8] = {'P', 'P', 'R', 'T', 'C', 'K', 'P', '1'};

struct Header {
  char magic[8];
  uint64_t fingerprint;
  uint32_t level, reserved;
  uint64_t vertices, entries;
  uint64_t compressedBytes;
  uint32_t dataCrc, headerCrc;
};

uint64_t fnv(uint64_t h, const void* data, size_t n) {
  const unsigned char* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

}  // namespace

std::string checkpointPath(const std::string& prefix, int level) { return prefix + ".L" + std::to_string(level) + ".ckpt"; }

uint64_t checkpointFingerprint(const SceneData& s, bool skipHorizon, BackFaceRule backFaces) {
  uint64_t h = 14695981039346656037ull;
  h = fnv(h, s.positions.data(), s.positions.size() * sizeof(float));
  h = fnv(h, s.triangles.data(), s.triangles.size() * sizeof(uint32_t));
  h = fnv(h, s.normals.data(), s.normals.size() * sizeof(float));
  uint8_t flag = skipHorizon;
  h = fnv(h, &flag, 1);
  if (backFaces != BackFaceRule::Shading) {
    const uint8_t rule = uint8_t(backFaces);
    h = fnv(h, &rule, 1);
  }
  return h;
}

void writeCheckpoint(const std::string& path, const Visibility& vis, uint64_t fingerprint) {
  // Payload: rowStart then entries, one zlib stream, stored (level 0): a checkpoint lives only
  // until the bake completes, and deflating I (tens of MiB) would take the cores from the next
  // level's trace for longer than the write takes. Streamed in pieces straight from I: copying I
  // and its stream whole (twice its size, ~48 MiB for the bunny's level 3) raised the CLI's peak,
  // which comes during the next level. The header, which needs the stream's size and CRC, is
  // written last over a placeholder.
  Header h{};
  std::memcpy(h.magic, kMagic, 8);
  h.fingerprint = fingerprint;
  h.level = uint32_t(vis.level);
  h.vertices = vis.rowStart.size() - 1;
  h.entries = vis.entries.size();
  writeAtomically(path, [&](const std::string& tmp) {
    FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) fail(PPRT_ERROR_IO, path + ": cannot write checkpoint");
    z_stream z{};
    bool ok = deflateInit(&z, 0) == Z_OK;
    if (!ok) {
      std::fclose(f);
      fail(PPRT_ERROR_IO, path + ": checkpoint compression failed");
    }
    ok = std::fwrite(&h, sizeof h, 1, f) == 1;
    uint32_t crc = uint32_t(crc32(0, nullptr, 0));
    uint64_t written = 0;
    std::vector<unsigned char> out(size_t(1) << 20);
    const struct {
      const void* data;
      size_t bytes;
    } parts[] = {{vis.rowStart.data(), vis.rowStart.size() * sizeof(uint64_t)},
                 {vis.entries.data(), vis.entries.size() * sizeof(OccludedEntry)}};
    for (size_t p = 0; p < 2 && ok; ++p) {
      const unsigned char* data = static_cast<const unsigned char*>(parts[p].data);
      for (size_t done = 0; done < parts[p].bytes && ok;) {
        const size_t piece = std::min<size_t>(parts[p].bytes - done, size_t(1) << 20);
        crc = uint32_t(crc32(crc, data + done, uInt(piece)));
        z.next_in = const_cast<Bytef*>(data + done);
        z.avail_in = uInt(piece);
        const bool last = p == 1 && done + piece == parts[p].bytes;
        int status = Z_OK;
        do {
          z.next_out = out.data();
          z.avail_out = uInt(out.size());
          status = deflate(&z, last ? Z_FINISH : Z_NO_FLUSH);
          const size_t n = out.size() - z.avail_out;
          ok = ok && status != Z_STREAM_ERROR && std::fwrite(out.data(), 1, n, f) == n;
          written += n;
        } while (ok && (z.avail_out == 0 || (last && status != Z_STREAM_END)));
        done += piece;
      }
    }
    if (ok && parts[1].bytes == 0) {  // no entries: finish the stream after rowStart
      int status = Z_OK;
      do {
        z.next_out = out.data();
        z.avail_out = uInt(out.size());
        status = deflate(&z, Z_FINISH);
        const size_t n = out.size() - z.avail_out;
        ok = status != Z_STREAM_ERROR && std::fwrite(out.data(), 1, n, f) == n;
        written += n;
      } while (ok && status != Z_STREAM_END);
    }
    deflateEnd(&z);
    h.compressedBytes = written;
    h.dataCrc = crc;
    h.headerCrc = uint32_t(crc32(0, reinterpret_cast<const Bytef*>(&h), uInt(offsetof(Header, headerCrc))));
    ok = ok && std::fseek(f, 0, SEEK_SET) == 0 && std::fwrite(&h, sizeof h, 1, f) == 1;
    ok = (std::fclose(f) == 0) && ok;
    if (!ok) fail(PPRT_ERROR_IO, path + ": checkpoint write failed");
  });
}

bool readCheckpoint(const std::string& path, uint64_t fingerprint, size_t vertexCount, Visibility* vis) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  Header h{};
  if (!in.read(reinterpret_cast<char*>(&h), sizeof h)) return false;
  if (std::memcmp(h.magic, kMagic, 8) != 0) return false;
  if (h.headerCrc != uint32_t(crc32(0, reinterpret_cast<const Bytef*>(&h), uInt(offsetof(Header, headerCrc))))) return false;
  if (h.fingerprint != fingerprint || h.vertices != vertexCount || h.level > uint32_t(kMaxLevel)) return false;
  const uint64_t cells = uint64_t(cellCount(int(h.level)));
  if (h.entries > h.vertices * cells || h.compressedBytes > (uint64_t(1) << 40)) return false;
  in.seekg(0, std::ios::end);
  if (uint64_t(in.tellg()) != sizeof h + h.compressedBytes) return false;
  in.seekg(sizeof h);
  std::vector<unsigned char> packed(h.compressedBytes);
  if (!in.read(reinterpret_cast<char*>(packed.data()), std::streamsize(packed.size()))) return false;
  uLongf rawBytes = uLongf((h.vertices + 1) * sizeof(uint64_t) + h.entries * sizeof(OccludedEntry));
  std::vector<unsigned char> raw(rawBytes);
  uLongf got = rawBytes;
  if (uncompress(raw.data(), &got, packed.data(), uLong(packed.size())) != Z_OK || got != rawBytes) return false;
  if (h.dataCrc != uint32_t(crc32(0, raw.data(), uInt(raw.size())))) return false;
  Visibility v;
  v.level = int(h.level);
  v.cells = int64_t(cells);
  v.rowStart.resize(h.vertices + 1);
  std::memcpy(v.rowStart.data(), raw.data(), v.rowStart.size() * sizeof(uint64_t));
  v.entries.resize(h.entries);
  if (h.entries)
    std::memcpy(v.entries.data(), raw.data() + v.rowStart.size() * sizeof(uint64_t), h.entries * sizeof(OccludedEntry));
  // Structural checks, so a reused row can never index out of range.
  if (v.rowStart[0] != 0 || v.rowStart.back() != h.entries) return false;
  for (size_t i = 0; i < h.vertices; ++i)
    if (v.rowStart[i + 1] < v.rowStart[i]) return false;
  for (const OccludedEntry& e : v.entries)
    if (e.cell >= cells) return false;
  *vis = std::move(v);
  return true;
}

int readNewestCheckpoint(const std::string& prefix, int before, uint64_t fingerprint, const SceneData& scene,
                         Visibility* vis) {
  for (int r = before - 1; r >= 0; --r) {
    Visibility v;
    if (!readCheckpoint(checkpointPath(prefix, r), fingerprint, scene.vertexCount(), &v)) continue;
    bool primsValid = true;
    for (const OccludedEntry& e : v.entries)
      if (e.prim != kBackFace && e.prim >= scene.triangleCount()) primsValid = false;
    if (!primsValid) continue;
    *vis = std::move(v);
    return r;
  }
  return -1;
}

void removeCheckpoints(const std::string& prefix, int before) {
  for (int r = 0; r < before; ++r) std::remove(checkpointPath(prefix, r).c_str());
}

} // namespace pprt
