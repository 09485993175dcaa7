// The .pprt transport file and the radiance PLY (docs/design.md, ".pprt files"). The reader trusts nothing: every size
// in the file is checked against the file's length (and zlib's largest possible expansion) before
// anything is allocated, so a corrupt or hostile file costs an error message, not gigabytes.
#include "io/pprt_file.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <limits>
#include <thread>
#include <vector>
#include <new>

#include "core/common.h"
#include "io/testing.h"

namespace pprt {

namespace {

constexpr char kMagic[8] = {'P', 'P', 'R', 'T', '\0', '\r', '\n', '\x1a'};
constexpr uint32_t kVersionDense = 1, kVersionCompact = 2;  // dense files stay readable by 1.0.0
constexpr uint32_t kHeaderBytes = 52;         // magic + 10 u32 fields + CRC
constexpr uint32_t kMaxHeaderBytes = 4096;    // room for later fields; larger is corruption
constexpr uint64_t kMaxBlockBytes = 64ull << 20;
constexpr uint64_t kBlockHeaderBytes = 24;    // tag, raw, compressed, CRC
constexpr uint64_t kMinZlibStream = 8;        // 2-byte header, 1-byte empty block (padded), Adler-32
constexpr uint32_t kMaxLevel = 14;            // 6 * 4^14 cells still fit the u32 cell count
// dtype 0: float32, blocks hold the floats as they are. dtype 1 (written): transport blocks hold
// them byte-planed (see deflatePlanes); other sections as in dtype 0.
constexpr uint32_t kDtypeFloat32 = 0, kDtypeFloat32Planes = 1, kDtypeHaar = 2;
// Deflate cannot expand more than ~1032:1, so a block of c compressed bytes holds at most this.
uint64_t maxInflated(uint64_t compressed) { return compressed * 1032 + 1024; }

// 8 MiB blocks (the format allows 64): small enough to compress several in parallel cheaply.
std::atomic<size_t> gBlockBytes{size_t(8) << 20};

constexpr uint32_t tag(const char (&s)[5]) {
  return uint32_t(uint8_t(s[0])) | uint32_t(uint8_t(s[1])) << 8 | uint32_t(uint8_t(s[2])) << 16 |
         uint32_t(uint8_t(s[3])) << 24;  // little-endian: the file shows the four letters in order
}
constexpr uint32_t kTagTransport = tag("TRNS"), kTagPositions = tag("POSN"), kTagNormals = tag("NRML"),
                   kTagTriangles = tag("TRIS"), kTagReport = tag("RPRT"), kTagHaarScales = tag("HSCL"),
                   kTagHaarMasks = tag("HMSK"), kTagHaarValues = tag("HVAL");

std::string tagName(uint32_t t) {
  std::string s;
  for (int k = 0; k < 4; ++k) {
    char c = char((t >> (8 * k)) & 0xff);
    s += (c >= 32 && c < 127) ? c : '?';
  }
  return s;
}

constexpr bool kBigEndianHost = __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__;

void swap2(void* data, size_t bytes) {
  auto* b = static_cast<unsigned char*>(data);
  for (size_t i = 0; i + 1 < bytes; i += 2) std::swap(b[i], b[i + 1]);
}

void swap4(void* data, size_t bytes) {
  auto* b = static_cast<unsigned char*>(data);
  for (size_t i = 0; i + 3 < bytes; i += 4) {
    std::swap(b[i], b[i + 3]);
    std::swap(b[i + 1], b[i + 2]);
  }
}

void putU32(unsigned char* p, uint32_t v) {
  for (int k = 0; k < 4; ++k) p[k] = uint8_t(v >> (8 * k));
}
void putU64(unsigned char* p, uint64_t v) {
  for (int k = 0; k < 8; ++k) p[k] = uint8_t(v >> (8 * k));
}
uint32_t getU32(const unsigned char* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}
uint64_t getU64(const unsigned char* p) { return uint64_t(getU32(p)) | uint64_t(getU32(p + 4)) << 32; }

uint32_t crc(const void* data, size_t bytes) {
  // zlib's crc32 takes uInt lengths; blocks are <= 64 MiB, but stay general.
  uLong c = crc32(0L, Z_NULL, 0);
  const auto* p = static_cast<const Bytef*>(data);
  while (bytes > 0) {
    uInt n = uInt(std::min<size_t>(bytes, 1u << 30));
    c = crc32(c, p, n);
    p += n;
    bytes -= n;
  }
  return uint32_t(c);
}

[[noreturn]] void ioFail(const std::string& path, const std::string& what) { fail(PPRT_ERROR_IO, path + ": " + what); }
[[noreturn]] void argFail(const std::string& path, const std::string& what) {
  fail(PPRT_ERROR_INVALID_ARGUMENT, path + ": " + what);
}

// The temporary being written; errors name the target (what the user asked for). Written with
// O_DIRECT where the file system allows it, from an aligned staging buffer: the data goes to the
// disk without first filling newly allocated page-cache pages, each of which costs a page fault
// and a clear. Elsewhere (tmpfs) it is buffered.
class OutFile {
public:
  OutFile(const std::string& tmp, const std::string& target) : target_(target) {
#ifdef O_DIRECT
    fd_ = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_DIRECT, 0644);
    direct_ = fd_ >= 0;
    if (fd_ < 0 && errno == EINVAL)
#endif
      fd_ = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd_ < 0) ioFail(target_, std::string("cannot write: ") + std::strerror(errno));
    buf_ = static_cast<unsigned char*>(std::aligned_alloc(kAlign, kBufferBytes));
    if (!buf_) {
      ::close(fd_);
      fail(PPRT_ERROR_OUT_OF_MEMORY, target_ + ": no memory for the write buffer");
    }
  }
  ~OutFile() {
    if (fd_ >= 0) ::close(fd_);
    std::free(buf_);
  }
  OutFile(const OutFile&) = delete;
  OutFile& operator=(const OutFile&) = delete;
  void write(const void* data, size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    while (bytes > 0) {
      const size_t n = std::min(bytes, kBufferBytes - used_);
      std::memcpy(buf_ + used_, p, n);
      used_ += n;
      p += n;
      bytes -= n;
      if (used_ == kBufferBytes) flush(kBufferBytes);
    }
  }
  // Writes the tail (padded to the alignment when direct, then cut back) and fsyncs, so the file
  // is complete on disk before the rename.
  void close() {
    const uint64_t size = offset_ + used_;
    if (used_ > 0) {
      const size_t n = direct_ ? (used_ + kAlign - 1) / kAlign * kAlign : used_;
      std::memset(buf_ + used_, 0, n - used_);
      flush(n);
    }
    if (offset_ != size && ::ftruncate(fd_, off_t(size)) != 0) failed();
    if (::fsync(fd_) != 0) failed();
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0) failed();
  }

private:
  static constexpr size_t kAlign = 4096, kBufferBytes = size_t(8) << 20;
  void flush(size_t n) {
    size_t done = 0;
    while (done < n) {
      const ssize_t w = ::write(fd_, buf_ + done, n - done);
      if (w < 0) {
        if (errno == EINTR) continue;
#ifdef O_DIRECT
        // A device that wants another alignment: go on buffered.
        const int flags = direct_ && errno == EINVAL ? ::fcntl(fd_, F_GETFL) : -1;
        if (flags >= 0 && ::fcntl(fd_, F_SETFL, flags & ~O_DIRECT) == 0) {
          direct_ = false;
          continue;
        }
#endif
        failed();
      }
      done += size_t(w);
    }
    offset_ += n;
    used_ = 0;
  }
  [[noreturn]] void failed() { ioFail(target_, std::string("write failed: ") + std::strerror(errno)); }
  int fd_ = -1;
  bool direct_ = false;
  unsigned char* buf_ = nullptr;
  size_t used_ = 0;
  uint64_t offset_ = 0;
  std::string target_;
};

struct Section {
  uint32_t tag;
  const char* what;
  unsigned char* data;  // reader: destination; writer: source (const in spirit)
  uint64_t bytes;       // expected (reader) or actual (writer) size
  uint64_t filled = 0;
};

uint64_t checkedMul(uint64_t a, uint64_t b, bool& overflow) {
  uint64_t r;
  if (__builtin_mul_overflow(a, b, &r)) overflow = true;
  return r;
}

void validateShape(const std::string& path, const TransportFile& t) {
  if (t.channels != 1 && t.channels != 3) argFail(path, "channels must be 1 or 3, not " + std::to_string(t.channels));
  if (t.level > kMaxLevel) argFail(path, "level " + std::to_string(t.level) + " is too large");
  if (t.cellCount != 6u << (2 * t.level))
    argFail(path, "cell count " + std::to_string(t.cellCount) + " does not match level " + std::to_string(t.level));
  bool overflow = false;
  uint64_t n = checkedMul(checkedMul(t.channels, t.vertexCount, overflow), t.cellCount, overflow);
  const size_t have = t.transportView ? t.transportViewCount : t.transport.size();
  if (t.haar) {
    const std::string problem = haarTransportProblem(*t.haar);
    if (!problem.empty()) argFail(path, "compact transport: " + problem);
    if (t.haar->vertices != t.vertexCount || t.haar->level != t.level || t.haar->channels != t.channels)
      argFail(path, "compact transport does not match the header's vertices, level or channels");
  } else if (overflow || have != n)
    argFail(path, "transport has " + std::to_string(have) + " floats, expected channels * vertices * cells = " +
                      std::to_string(n));
  if (t.positions.size() != 3 * uint64_t(t.vertexCount))
    argFail(path, "positions has " + std::to_string(t.positions.size()) + " floats, expected " +
                      std::to_string(3 * uint64_t(t.vertexCount)));
  if (t.normals.size() != 3 * uint64_t(t.vertexCount))
    argFail(path, "normals has " + std::to_string(t.normals.size()) + " floats, expected " +
                      std::to_string(3 * uint64_t(t.vertexCount)));
  if (t.triangles.size() % 3 != 0 || t.triangles.size() / 3 > std::numeric_limits<uint32_t>::max())
    argFail(path, "bad triangle index count " + std::to_string(t.triangles.size()));
  for (size_t i = 0; i < t.triangles.size(); ++i)
    if (t.triangles[i] >= t.vertexCount)
      argFail(path, "triangle " + std::to_string(i / 3) + " references vertex " + std::to_string(t.triangles[i]) +
                        " (" + std::to_string(t.vertexCount) + " vertices)");
}

// Byte planes of n bytes of little-endian floats: plane b holds byte b of every float (a tail of
// n % 4 bytes follows as it is). The inverse is unplane.
void plane(const unsigned char* src, size_t n, unsigned char* dst) {
  const size_t q = n / 4;
  for (size_t i = 0; i < q; ++i) {
    uint32_t w;
    std::memcpy(&w, src + 4 * i, 4);
    if (kBigEndianHost) w = __builtin_bswap32(w);
    dst[i] = uint8_t(w);
    dst[q + i] = uint8_t(w >> 8);
    dst[2 * q + i] = uint8_t(w >> 16);
    dst[3 * q + i] = uint8_t(w >> 24);
  }
  std::memcpy(dst + 4 * q, src + 4 * q, n - 4 * q);
}

void unplane(const unsigned char* src, size_t n, unsigned char* dst) {
  const size_t q = n / 4;
  for (size_t i = 0; i < q; ++i) {
    dst[4 * i] = src[i];
    dst[4 * i + 1] = src[q + i];
    dst[4 * i + 2] = src[2 * q + i];
    dst[4 * i + 3] = src[3 * q + i];
  }
  std::memcpy(dst + 4 * q, src + 4 * q, n - 4 * q);
}

// One zlib stream for a byte-planed transport block. The three low planes (mantissa bits) are
// close to noise: deflate finds ~12% in them at ~120 MB/s, so they go into stored blocks at memcpy
// speed. The top plane (sign, exponent) shrinks ~3.6x with run-length deflate. The file ends up as
// small as level-1 deflate of the plain floats, written ~8x faster. Returns a zlib status.
int deflatePlanes(const unsigned char* planes, size_t n, unsigned char* out, size_t outBytes, uLongf* written) {
  z_stream z{};
  int rc = deflateInit2(&z, 0, Z_DEFLATED, 15, 8, Z_DEFAULT_STRATEGY);
  if (rc != Z_OK) return rc;
  const size_t low = 3 * (n / 4);
  z.next_in = const_cast<unsigned char*>(planes);
  z.avail_in = uInt(low);
  z.next_out = out;
  z.avail_out = uInt(outBytes);
  rc = deflate(&z, Z_NO_FLUSH);
  if (rc == Z_OK && z.avail_in == 0) rc = deflateParams(&z, 1, Z_RLE);
  if (rc == Z_OK && z.avail_in == 0) {
    z.next_in = const_cast<unsigned char*>(planes + low);
    z.avail_in = uInt(n - low);
    rc = deflate(&z, Z_FINISH);
    rc = rc == Z_STREAM_END ? Z_OK : Z_BUF_ERROR;
  } else if (rc == Z_OK) {
    rc = Z_BUF_ERROR;
  }
  *written = uLongf(z.total_out);
  deflateEnd(&z);
  return rc;
}

// Inflates exactly `compressed` bytes into exactly `raw` bytes. Done with z_stream rather than
// uncompress() to tell zlib's own checksum failure (reported as ours: the data is corrupt) from a
// malformed stream, and to notice stray bytes after the stream.
void inflateBlock(const std::string& path, const std::string& name, unsigned char* src, uint64_t compressed,
                  unsigned char* dst, uint64_t raw) {
  z_stream z{};
  int rc = inflateInit(&z);
  if (rc != Z_OK) fail(PPRT_ERROR_OUT_OF_MEMORY, path + ": zlib inflateInit failed for " + name);
  unsigned char dummy;
  z.next_in = src;
  z.avail_in = uInt(compressed);  // <= compressBound(64 MiB), checked by the caller
  z.next_out = raw ? dst : &dummy;
  z.avail_out = uInt(raw);
  rc = inflate(&z, Z_FINISH);
  std::string msg = z.msg ? z.msg : zError(rc);
  const uint64_t out = z.total_out, left = z.avail_in;
  inflateEnd(&z);
  if (rc == Z_MEM_ERROR) fail(PPRT_ERROR_OUT_OF_MEMORY, path + ": out of memory decompressing " + name);
  if (rc == Z_DATA_ERROR && msg == "incorrect data check") ioFail(path, name + " checksum mismatch (zlib Adler-32)");
  if (rc == Z_BUF_ERROR && out == raw && left > 0)
    ioFail(path, name + " holds more than the " + std::to_string(raw) + " bytes its header says");
  if (rc != Z_STREAM_END) ioFail(path, name + " is corrupt (zlib: " + msg + ")");
  if (out != raw) ioFail(path, name + " holds " + std::to_string(out) + " bytes, its header says " + std::to_string(raw));
  if (left != 0) ioFail(path, name + " has " + std::to_string(left) + " stray bytes after its data");
}

}  // namespace

size_t setTransportBlockBytes(size_t bytes) {
  bytes = std::max<size_t>(1, std::min<size_t>(bytes, size_t(kMaxBlockBytes)));
  return gBlockBytes.exchange(bytes);
}

namespace {

// Whether process pid still runs on this host: it exists and is not a zombie (a killed writer whose
// parent died too may stay a zombie for a long time if nobody reaps orphans).
bool processRuns(long pid) {
  if (::kill(pid_t(pid), 0) != 0) return errno != ESRCH;
  FILE* f = std::fopen(("/proc/" + std::to_string(pid) + "/stat").c_str(), "r");
  if (!f) return true;
  char buf[512] = {0};
  const size_t n = std::fread(buf, 1, sizeof buf - 1, f);
  std::fclose(f);
  const char* paren = std::strrchr(buf, ')');  // "pid (comm) S ...": the state follows the name
  if (!paren || paren + 2 >= buf + n) return true;
  return paren[2] != 'Z' && paren[2] != 'X';
}

// This host's name as it appears in temporary names (dots, which separate the fields, replaced).
std::string hostTag() {
  char host[256] = {0};
  if (::gethostname(host, sizeof host - 1) != 0 || !host[0]) return "host";
  std::string h = host;
  std::replace(h.begin(), h.end(), '.', '_');
  std::replace(h.begin(), h.end(), '/', '_');
  return h;
}

// Temporary files of this target left by a writer on this host that was killed (SIGKILL cannot be
// caught): "<name>.tmp.<host>.<pid>.<n>" whose pid no longer runs. Removed before the next write,
// so a killed bake leaves no half-written file behind once it is rerun or resumed. Other hosts'
// temporaries (a shared file system) are left alone: their pids mean nothing here.
void removeStaleTemporaries(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  const std::string prefix = (slash == std::string::npos ? path : path.substr(slash + 1)) + ".tmp." + hostTag() + ".";
  DIR* d = ::opendir(dir.c_str());
  if (!d) return;
  while (dirent* e = ::readdir(d)) {
    const std::string name = e->d_name;
    if (name.compare(0, prefix.size(), prefix) != 0) continue;
    const char* p = name.c_str() + prefix.size();
    char* end = nullptr;
    const long pid = std::strtol(p, &end, 10);
    if (end == p || *end != '.' || pid <= 0 || pid == long(::getpid())) continue;
    if (!processRuns(pid)) ::unlink((dir + "/" + name).c_str());
  }
  ::closedir(d);
}

}  // namespace

void writeAtomically(const std::string& path, const std::function<void(const std::string& tmpPath)>& write) {
  static std::atomic<uint64_t> counter{0};
  removeStaleTemporaries(path);
  // Same folder as the target, so the rename is atomic (one file system); host + pid + counter keep
  // concurrent writers (threads, processes, MPI ranks, nodes) apart.
  const std::string tmp =
      path + ".tmp." + hostTag() + "." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  try {
    write(tmp);
    // The writer may be anyone's callback: make its data durable before it gets the name.
    int fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) ioFail(path, std::string("the writer left no file: ") + std::strerror(errno));
    int rc = ::fsync(fd);
    int e = errno;
    ::close(fd);
    if (rc != 0) ioFail(path, std::string("fsync failed: ") + std::strerror(e));
    if (std::rename(tmp.c_str(), path.c_str()) != 0) ioFail(path, std::string("cannot rename into place: ") + std::strerror(errno));
  } catch (...) {
    ::unlink(tmp.c_str());
    throw;
  }
  // Best effort: persist the directory entry too (the data is already safe under one name or the other).
  size_t slash = path.find_last_of('/');
  std::string dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

void writeTransportFile(const std::string& path, const TransportFile& file) {
  validateShape(path, file);
  const uint64_t triangleCount = file.triangles.size() / 3;
  const HaarTransport* haar = file.haar.get();
  std::vector<Section> sections;
  if (haar) {
    sections.push_back({kTagHaarScales, "scales", (unsigned char*)haar->scales.data(), 4 * uint64_t(haar->scales.size())});
    sections.push_back({kTagHaarMasks, "masks", (unsigned char*)haar->masks.data(), 4 * uint64_t(haar->masks.size())});
    sections.push_back({kTagHaarValues, "values", (unsigned char*)haar->values.data(), 2 * uint64_t(haar->values.size())});
  } else {
    sections.push_back({kTagTransport, "transport",
                        (unsigned char*)(file.transportView ? file.transportView : file.transport.data()),
                        4 * uint64_t(file.transportView ? file.transportViewCount : file.transport.size())});
  }
  const Section common[] = {
      {kTagPositions, "positions", (unsigned char*)file.positions.data(), 4 * uint64_t(file.positions.size())},
      {kTagNormals, "normals", (unsigned char*)file.normals.data(), 4 * uint64_t(file.normals.size())},
      {kTagTriangles, "triangles", (unsigned char*)file.triangles.data(), 4 * uint64_t(file.triangles.size())},
      {kTagReport, "report", (unsigned char*)file.report.data(), uint64_t(file.report.size())},
  };
  sections.insert(sections.end(), std::begin(common), std::end(common));
  const uint64_t blockBytes = gBlockBytes.load();
  uint64_t blocks = 0;
  for (const auto& s : sections) blocks += (s.bytes + blockBytes - 1) / blockBytes;
  if (blocks > std::numeric_limits<uint32_t>::max()) argFail(path, "too many blocks");

  unsigned char header[kHeaderBytes];
  std::memcpy(header, kMagic, 8);
  const uint32_t fields[10] = {haar ? kVersionCompact : kVersionDense, kHeaderBytes, file.vertexCount, file.level,
                               file.cellCount, file.channels, haar ? kDtypeHaar : kDtypeFloat32Planes, file.bounces,
                               uint32_t(triangleCount), uint32_t(blocks)};
  for (int k = 0; k < 10; ++k) putU32(header + 8 + 4 * k, fields[k]);
  putU32(header + kHeaderBytes - 4, crc(header, kHeaderBytes - 4));

  // Every block, in file order.
  struct BlockJob {
    const Section* section;
    uint64_t offset;
    size_t raw;
  };
  std::vector<BlockJob> jobs;
  for (const auto& s : sections)
    for (uint64_t off = 0; off < s.bytes; off += blockBytes) jobs.push_back({&s, off, size_t(std::min(blockBytes, s.bytes - off))});

  writeAtomically(path, [&](const std::string& tmp) {
    OutFile out(tmp, path);
    out.write(header, kHeaderBytes);
    // Blocks are compressed by a pool of threads, each taking the next block as it finishes one,
    // and written here in file order as they complete (so the file does not depend on the thread
    // count). At most `ring` blocks are in flight, which bounds the buffers.
    const size_t workers = std::max<size_t>(1, std::min<size_t>(4, std::thread::hardware_concurrency()));
    const size_t ring = 2 * workers;
    struct Slot {
      std::vector<unsigned char> packed, swapped;
      uLongf packedBytes = 0;
      uint32_t crc = 0;
      int rc = Z_OK;
      bool ready = false;
    };
    std::vector<Slot> slots(ring);
    std::mutex lock;
    std::condition_variable changed;
    size_t nextJob = 0, writtenJobs = 0;
    bool stop = false;
    auto compressOne = [&](const BlockJob& job, Slot& slot) {
      const unsigned char* src = job.section->data + job.offset;
      slot.packed.resize(static_cast<size_t>(compressBound(uLong(job.raw))));
      slot.packedBytes = uLongf(slot.packed.size());
      if (job.section->tag == kTagTransport) {
        // plane() also puts the bytes in little-endian order.
        slot.swapped.resize(job.raw);
        plane(src, job.raw, slot.swapped.data());
        // Small blocks (where the extra stored-block headers could overrun compressBound, the
        // reader's limit) and the unlikely overrun take plain level-1 deflate of the planes.
        slot.rc = job.raw >= (size_t(1) << 20)
                      ? deflatePlanes(slot.swapped.data(), job.raw, slot.packed.data(), slot.packed.size(), &slot.packedBytes)
                      : Z_BUF_ERROR;
        if (slot.rc == Z_BUF_ERROR) {
          slot.packedBytes = uLongf(slot.packed.size());
          slot.rc = compress2(slot.packed.data(), &slot.packedBytes, slot.swapped.data(), uLong(job.raw), 1);
        }
        // The CRC is of the little-endian floats, as in dtype 0.
        if (kBigEndianHost) {
          std::vector<unsigned char> le(src, src + job.raw);
          swap4(le.data(), job.raw);
          slot.crc = crc(le.data(), job.raw);
        } else {
          slot.crc = crc(src, job.raw);
        }
      } else {
        if (kBigEndianHost && job.section->tag != kTagReport) {
          slot.swapped.assign(src, src + job.raw);
          if (job.section->tag == kTagHaarValues) swap2(slot.swapped.data(), job.raw);
          else swap4(slot.swapped.data(), job.raw);
          src = slot.swapped.data();
        }
        slot.rc = compress2(slot.packed.data(), &slot.packedBytes, src, uLong(job.raw), 1);
        slot.crc = crc(src, job.raw);
      }
    };
    auto work = [&] {
      for (;;) {
        size_t k;
        {
          std::unique_lock<std::mutex> g(lock);
          changed.wait(g, [&] { return stop || nextJob >= jobs.size() || nextJob < writtenJobs + ring; });
          if (stop || nextJob >= jobs.size()) return;
          k = nextJob++;
        }
        Slot& slot = slots[k % ring];
        try {
          compressOne(jobs[k], slot);
        } catch (const std::bad_alloc&) {
          slot.rc = Z_MEM_ERROR;
        }
        {
          std::lock_guard<std::mutex> g(lock);
          slot.ready = true;
        }
        changed.notify_all();
      }
    };
    // Joins the pool on every exit, an error included.
    struct Pool {
      std::vector<std::thread> threads;
      std::mutex& lock;
      std::condition_variable& changed;
      bool& stop;
      ~Pool() {
        {
          std::lock_guard<std::mutex> g(lock);
          stop = true;
        }
        changed.notify_all();
        for (auto& t : threads) t.join();
      }
    } pool{{}, lock, changed, stop};
    for (size_t w = 0; w < workers; ++w) pool.threads.emplace_back(work);
    for (size_t k = 0; k < jobs.size(); ++k) {
      Slot& slot = slots[k % ring];
      {
        std::unique_lock<std::mutex> g(lock);
        changed.wait(g, [&] { return slot.ready; });
      }
      if (slot.rc != Z_OK)
        fail(slot.rc == Z_MEM_ERROR ? PPRT_ERROR_OUT_OF_MEMORY : PPRT_ERROR_IO,
             path + ": zlib compression failed (" + std::to_string(slot.rc) + ")");
      unsigned char bh[kBlockHeaderBytes];
      putU32(bh, jobs[k].section->tag);
      putU64(bh + 4, jobs[k].raw);
      putU64(bh + 12, slot.packedBytes);
      putU32(bh + 20, slot.crc);
      out.write(bh, sizeof bh);
      out.write(slot.packed.data(), slot.packedBytes);
      {
        std::lock_guard<std::mutex> g(lock);
        slot.ready = false;
        ++writtenJobs;
      }
      changed.notify_all();
    }
    out.close();
  });
}

TransportFile readTransportFile(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) ioFail(path, std::string("cannot open: ") + std::strerror(errno));
  struct Closer {
    FILE* f;
    ~Closer() { std::fclose(f); }
  } closer{f};
  struct stat st {};
  if (::fstat(fileno(f), &st) != 0) ioFail(path, std::string("cannot stat: ") + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) ioFail(path, "is a directory");
  const uint64_t size = uint64_t(st.st_size);
  uint64_t pos = 0;
  auto read = [&](void* dst, uint64_t bytes, const std::string& what) {
    if (bytes > size - pos) ioFail(path, "truncated (" + what + ")");
    if (bytes && std::fread(dst, 1, size_t(bytes), f) != bytes) {
      if (std::ferror(f)) ioFail(path, std::string("read failed: ") + std::strerror(errno));
      ioFail(path, "truncated (" + what + ")");
    }
    pos += bytes;
  };

  // Header: magic and version first, so a foreign or future file gets the right message.
  unsigned char header[kMaxHeaderBytes];
  const uint64_t head = std::min<uint64_t>(size, 16);
  read(header, head, "header");
  if (head < 8 || std::memcmp(header, kMagic, 8) != 0) {
    if (head < 8 && std::memcmp(header, kMagic, size_t(head)) == 0) ioFail(path, "truncated (header)");
    ioFail(path, "not a pprt file (bad magic)");
  }
  if (head < 16) ioFail(path, "truncated (header)");
  const uint32_t version = getU32(header + 8);
  if (version != kVersionDense && version != kVersionCompact)
    ioFail(path, "unsupported version " + std::to_string(version) + " (this build reads 1 and 2)");
  const uint32_t headerBytes = getU32(header + 12);
  if (headerBytes < kHeaderBytes || headerBytes > kMaxHeaderBytes || headerBytes % 4 != 0)
    ioFail(path, "bad header (header size " + std::to_string(headerBytes) + ")");
  read(header + 16, headerBytes - 16, "header");
  if (crc(header, headerBytes - 4) != getU32(header + headerBytes - 4)) ioFail(path, "header checksum mismatch");

  TransportFile t;
  t.vertexCount = getU32(header + 16);
  t.level = getU32(header + 20);
  t.cellCount = getU32(header + 24);
  t.channels = getU32(header + 28);
  const uint32_t dtype = getU32(header + 32);
  t.bounces = getU32(header + 36);
  const uint64_t triangleCount = getU32(header + 40);
  const uint64_t blockCount = getU32(header + 44);
  // A header whose CRC matches was written this way; these catch a writer bug, not bit rot.
  if (dtype != kDtypeFloat32 && dtype != kDtypeFloat32Planes && !(dtype == kDtypeHaar && version == kVersionCompact))
    ioFail(path, "unsupported dtype " + std::to_string(dtype) + " in a version " + std::to_string(version) +
                     " file (this build reads 0 and 1 = float32, plain or byte-planed, and 2 = Haar in version 2)");
  const bool compact = dtype == kDtypeHaar;
  if (t.channels != 1 && t.channels != 3) ioFail(path, "bad header (channels " + std::to_string(t.channels) + ")");
  if (t.level > kMaxLevel || t.cellCount != 6u << (2 * t.level))
    ioFail(path, "bad header (level " + std::to_string(t.level) + " with " + std::to_string(t.cellCount) + " cells)");

  bool overflow = false;
  const uint64_t rows = checkedMul(t.channels, t.vertexCount, overflow);
  const uint64_t words = (uint64_t(t.cellCount) + 31) / 32;
  // Compact: scales and masks are known; the values (2 bytes each) grow per block up to one per cell.
  const uint64_t transportBytes =
      compact ? checkedMul(rows, 4 + 4 * words, overflow)
              : checkedMul(checkedMul(rows, t.cellCount, overflow), 4, overflow);
  const uint64_t vertexBytes = 12 * uint64_t(t.vertexCount), triangleBytes = 12 * triangleCount;
  // Before allocating: the data must fit in what follows the header, even at zlib's best ratio.
  const uint64_t body = size - pos, bound = maxInflated(body);
  if (overflow || blockCount > body / (kBlockHeaderBytes + kMinZlibStream) || transportBytes > bound ||
      transportBytes + 2 * vertexBytes + triangleBytes > bound)
    ioFail(path, "truncated or corrupt: the header declares more data than the " + std::to_string(size) +
                     "-byte file can hold");

  std::shared_ptr<HaarTransport> haar;
  try {
    if (compact) {
      haar = std::make_shared<HaarTransport>();
      haar->vertices = t.vertexCount;
      haar->level = t.level;
      haar->cells = t.cellCount;
      haar->channels = t.channels;
      haar->scales.resize(size_t(rows));
      haar->masks.resize(size_t(rows * words));
    } else {
      t.transport.resize(size_t(transportBytes / 4));
    }
    t.positions.resize(size_t(vertexBytes / 4));
    t.normals.resize(size_t(vertexBytes / 4));
    t.triangles.resize(size_t(triangleBytes / 4));
  } catch (const std::bad_alloc&) {
    fail(PPRT_ERROR_OUT_OF_MEMORY, path + ": not enough memory for " + std::to_string(transportBytes) + " bytes of transport");
  }
  std::vector<Section> sections;
  if (compact) {
    sections.push_back({kTagHaarScales, "scales", reinterpret_cast<unsigned char*>(haar->scales.data()), 4 * rows});
    sections.push_back({kTagHaarMasks, "masks", reinterpret_cast<unsigned char*>(haar->masks.data()), 4 * rows * words});
    sections.push_back({kTagHaarValues, "values", nullptr, 2 * checkedMul(rows, t.cellCount, overflow)});  // grows per block
  } else {
    sections.push_back({kTagTransport, "transport", reinterpret_cast<unsigned char*>(t.transport.data()), transportBytes});
  }
  const Section common[] = {
      {kTagPositions, "positions", reinterpret_cast<unsigned char*>(t.positions.data()), vertexBytes},
      {kTagNormals, "normals", reinterpret_cast<unsigned char*>(t.normals.data()), vertexBytes},
      {kTagTriangles, "triangles", reinterpret_cast<unsigned char*>(t.triangles.data()), triangleBytes},
      {kTagReport, "report", nullptr, std::numeric_limits<uint64_t>::max()},  // any size; grows per block
  };
  sections.insert(sections.end(), std::begin(common), std::end(common));

  std::vector<unsigned char> packed, planes;
  for (uint64_t b = 0; b < blockCount; ++b) {
    const std::string block = "block " + std::to_string(b);
    unsigned char bh[kBlockHeaderBytes];
    read(bh, sizeof bh, block + " header");
    const uint32_t tg = getU32(bh);
    const uint64_t raw = getU64(bh + 4), compressed = getU64(bh + 12);
    const uint32_t sum = getU32(bh + 20);
    Section* s = nullptr;
    for (auto& c : sections)
      if (c.tag == tg) s = &c;
    if (!s) ioFail(path, block + " has an unknown tag '" + tagName(tg) + "'");
    const std::string name = block + " (" + tagName(tg) + ")";
    if (raw > kMaxBlockBytes) ioFail(path, name + " declares " + std::to_string(raw) + " bytes, more than a block may hold");
    if (raw > s->bytes - s->filled)
      ioFail(path, name + " overruns the " + s->what + " section (" + std::to_string(s->filled + raw) + " of " +
                       std::to_string(s->bytes) + " bytes)");
    if (compressed > size - pos) ioFail(path, "truncated (" + name + " data)");
    if (compressed > compressBound(uLong(raw)) || raw > maxInflated(compressed))
      ioFail(path, name + " has inconsistent sizes (" + std::to_string(raw) + " raw, " + std::to_string(compressed) +
                       " compressed)");
    packed.resize(size_t(compressed));
    read(packed.data(), compressed, name + " data");
    unsigned char* dst;
    if (s->tag == kTagReport) {
      t.report.resize(size_t(s->filled + raw));
      dst = reinterpret_cast<unsigned char*>(&t.report[0]) + s->filled;
    } else if (s->tag == kTagHaarValues) {
      if (raw % 2) ioFail(path, name + " holds an odd number of bytes");
      if (raw > maxInflated(compressed)) ioFail(path, name + " has inconsistent sizes");
      haar->values.resize(size_t((s->filled + raw) / 2));
      dst = reinterpret_cast<unsigned char*>(haar->values.data()) + s->filled;
    } else {
      dst = s->data + s->filled;
    }
    if (dtype == kDtypeFloat32Planes && s->tag == kTagTransport) {
      planes.resize(size_t(raw));
      inflateBlock(path, name, packed.data(), compressed, planes.data(), raw);
      unplane(planes.data(), size_t(raw), dst);
    } else {
      inflateBlock(path, name, packed.data(), compressed, dst, raw);
    }
    if (crc(dst, size_t(raw)) != sum) ioFail(path, name + " checksum mismatch");
    if (kBigEndianHost && s->tag == kTagHaarValues) swap2(dst, size_t(raw));
    else if (kBigEndianHost && s->tag != kTagReport) swap4(dst, size_t(raw));
    s->filled += raw;
  }
  if (pos != size) ioFail(path, std::to_string(size - pos) + " bytes of trailing data after the last block");
  for (const auto& s : sections)
    if (s.tag != kTagReport && s.tag != kTagHaarValues && s.filled != s.bytes)
      ioFail(path, "truncated: the " + std::string(s.what) + " section holds " + std::to_string(s.filled) + " of " +
                       std::to_string(s.bytes) + " bytes");
  for (size_t i = 0; i < t.triangles.size(); ++i)
    if (t.triangles[i] >= t.vertexCount)
      ioFail(path, "triangle " + std::to_string(i / 3) + " references vertex " + std::to_string(t.triangles[i]) + " (" +
                       std::to_string(t.vertexCount) + " vertices)");
  if (compact) {
    haar->offsets.assign(size_t(rows) + 1, 0);
    for (size_t r = 0; r < rows; ++r) {
      uint64_t n = 0;
      for (size_t w = 0; w < words; ++w) n += uint64_t(__builtin_popcount(haar->masks[r * words + w]));
      haar->offsets[r + 1] = haar->offsets[r] + n;
    }
    const std::string problem = haarTransportProblem(*haar);
    if (!problem.empty()) ioFail(path, "corrupt compact transport: " + problem);
    t.haar = std::move(haar);
  }
  return t;
}

void writeRadiancePly(const std::string& path, const std::vector<float>& positions, const std::vector<float>& normals,
                      const std::vector<uint32_t>& triangles, const std::vector<float>& rgb) {
  const size_t nv = positions.size() / 3, nt = triangles.size() / 3;
  if (positions.size() % 3 != 0) argFail(path, "positions is not a multiple of 3 floats");
  if (normals.size() != positions.size()) argFail(path, "normals and positions differ in size");
  if (rgb.size() != positions.size()) argFail(path, "rgb has " + std::to_string(rgb.size()) + " floats, expected " +
                                                     std::to_string(positions.size()));
  if (triangles.size() % 3 != 0) argFail(path, "triangles is not a multiple of 3 indices");
  if (nv > size_t(std::numeric_limits<int32_t>::max())) argFail(path, "too many vertices for a PLY int index");
  for (size_t i = 0; i < triangles.size(); ++i)
    if (triangles[i] >= nv)
      argFail(path, "triangle " + std::to_string(i / 3) + " references vertex " + std::to_string(triangles[i]) + " (" +
                        std::to_string(nv) + " vertices)");
  const std::string header = "ply\nformat binary_little_endian 1.0\ncomment pprt radiance (linear)\n"
                             "element vertex " + std::to_string(nv) +
                             "\nproperty float x\nproperty float y\nproperty float z\n"
                             "property float red\nproperty float green\nproperty float blue\n"
                             "property float nx\nproperty float ny\nproperty float nz\n"
                             "element face " + std::to_string(nt) +
                             "\nproperty list uchar int vertex_indices\nend_header\n";
  writeAtomically(path, [&](const std::string& tmp) {
    OutFile out(tmp, path);
    out.write(header.data(), header.size());
    // Records are packed into a chunk and written in one go; values go out little-endian.
    std::vector<unsigned char> chunk;
    chunk.reserve(1 << 20);
    auto flush = [&]() {
      out.write(chunk.data(), chunk.size());
      chunk.clear();
    };
    auto put = [&](const void* v) {
      unsigned char b[4];
      std::memcpy(b, v, 4);
      if (kBigEndianHost) swap4(b, 4);
      chunk.insert(chunk.end(), b, b + 4);
    };
    for (size_t v = 0; v < nv; ++v) {
      for (int k = 0; k < 3; ++k) put(&positions[3 * v + k]);
      for (int k = 0; k < 3; ++k) put(&rgb[3 * v + k]);
      for (int k = 0; k < 3; ++k) put(&normals[3 * v + k]);
      if (chunk.size() >= (1 << 20)) flush();
    }
    for (size_t f = 0; f < nt; ++f) {
      chunk.push_back(3);
      for (int k = 0; k < 3; ++k) {
        int32_t i = int32_t(triangles[3 * f + k]);
        put(&i);
      }
      if (chunk.size() >= (1 << 20)) flush();
    }
    flush();
    out.close();
  });
}

}  // namespace pprt
