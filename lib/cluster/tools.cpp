// pprt-cluster's helper commands: compare two transports, write procedural test scenes, self-test
// the MPI transport layer, and predict another cluster's times from a run's report.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cluster/cluster.h"
#include "cluster/comm.h"
#include "cluster/model.h"
#include "io/pprt_file.h"
#include "scene/scene.h"

namespace pprt::cluster {

int compareTransports(const std::string& pa, const std::string& pb, double tolerance) {
  TransportFile a = readTransportFile(pa), b = readTransportFile(pb);
  if (a.vertexCount != b.vertexCount || a.level != b.level || a.cellCount != b.cellCount || a.channels != b.channels)
    fail(PPRT_ERROR_INVALID_ARGUMENT, pa + " and " + pb + " differ in shape (vertices " + std::to_string(a.vertexCount) +
                                          "/" + std::to_string(b.vertexCount) + ", level " + std::to_string(a.level) +
                                          "/" + std::to_string(b.level) + ", channels " + std::to_string(a.channels) +
                                          "/" + std::to_string(b.channels) + ")");
  double maxRel = 0, maxAbs = 0, maxB = 0;
  size_t differ = 0;
  for (size_t i = 0; i < a.transport.size(); ++i) {
    double x = a.transport[i], y = b.transport[i];
    double d = std::fabs(x - y), m = std::max(std::fabs(x), std::fabs(y));
    maxB = std::max(maxB, std::fabs(y));
    maxAbs = std::max(maxAbs, d);
    if (d > 0) {
      ++differ;
      maxRel = std::max(maxRel, m > 0 ? d / m : 0.0);
    }
    if (std::isnan(x) != std::isnan(y)) maxRel = INFINITY;
  }
  std::printf("max relative difference %.3g (max |a-b| %.3g, max |b| %.3g; %zu of %zu values differ; bounces %u/%u)\n",
              maxRel, maxAbs, maxB, differ, a.transport.size(), a.bounces, b.bounces);
  return maxRel <= tolerance ? 0 : 1;
}

namespace {

struct Mesh {
  std::vector<float> p;
  std::vector<uint32_t> t;
  // A grid of (nu x nv) quads from o along u and v; its normal is v x u. skip(i, j) drops quads.
  template <typename Skip>
  void grid(const float o[3], const float u[3], const float v[3], int nu, int nv, Skip skip) {
    uint32_t base = uint32_t(p.size() / 3);
    for (int j = 0; j <= nv; ++j)
      for (int i = 0; i <= nu; ++i)
        for (int k = 0; k < 3; ++k) p.push_back(o[k] + u[k] * float(i) / float(nu) + v[k] * float(j) / float(nv));
    auto at = [&](int i, int j) { return base + uint32_t(j * (nu + 1) + i); };
    for (int j = 0; j < nv; ++j)
      for (int i = 0; i < nu; ++i) {
        if (skip(i, j)) continue;
        t.insert(t.end(), {at(i, j), at(i, j + 1), at(i + 1, j)});
        t.insert(t.end(), {at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)});
      }
  }
  void grid(const float o[3], const float u[3], const float v[3], int nu, int nv) {
    grid(o, u, v, nu, nv, [](int, int) { return false; });
  }
  void sphere(float cx, float cy, float cz, float r, int rings, int segs) {
    uint32_t base = uint32_t(p.size() / 3);
    for (int i = 0; i <= rings; ++i) {
      double th = M_PI * i / rings;
      for (int j = 0; j < segs; ++j) {
        double ph = 2 * M_PI * j / segs;
        p.insert(p.end(), {cx + r * float(std::sin(th) * std::cos(ph)), cy + r * float(std::cos(th)),
                           cz + r * float(std::sin(th) * std::sin(ph))});
        if (i == 0 || i == rings) break;  // one vertex per pole
      }
    }
    auto at = [&](int i, int j) -> uint32_t {
      if (i == 0) return base;
      if (i == rings) return base + 1 + uint32_t((rings - 1) * segs);
      return base + 1 + uint32_t((i - 1) * segs + (j % segs));
    };
    for (int i = 0; i < rings; ++i)
      for (int j = 0; j < segs; ++j) {
        // Outward winding: (a, c, b) with a above b on the same meridian.
        uint32_t a = at(i, j), b = at(i + 1, j), c = at(i, j + 1), d = at(i + 1, j + 1);
        if (i > 0) t.insert(t.end(), {a, c, b});
        if (i < rings - 1) t.insert(t.end(), {c, d, b});
      }
  }
};

void writePly(const std::string& path, const Mesh& m) {
  writeAtomically(path, [&](const std::string& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f << "ply\nformat binary_little_endian 1.0\nelement vertex " << m.p.size() / 3
      << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << m.t.size() / 3
      << "\nproperty list uchar int vertex_indices\nend_header\n";
    f.write(reinterpret_cast<const char*>(m.p.data()), std::streamsize(m.p.size() * 4));
    for (size_t i = 0; i < m.t.size(); i += 3) {
      unsigned char three = 3;
      f.write(reinterpret_cast<const char*>(&three), 1);
      int32_t idx[3] = {int32_t(m.t[i]), int32_t(m.t[i + 1]), int32_t(m.t[i + 2])};
      f.write(reinterpret_cast<const char*>(idx), 12);
    }
    if (!f) fail(PPRT_ERROR_IO, "cannot write " + path);
  });
}

}  // namespace

void makeScene(const std::string& kind, const std::string& path, int detail) {
  detail = std::max(1, detail);
  Mesh m;
  if (kind == "sphere") {
    m.sphere(0, 0, 0, 1, 12 * detail, 24 * detail);
  } else if (kind == "sphere-plane") {
    m.sphere(0, 0.5f, 0, 0.5f, 10 * detail, 20 * detail);
    const float o[3] = {-2, 0, -2}, u[3] = {4, 0, 0}, v[3] = {0, 0, 4};
    m.grid(o, u, v, 12 * detail, 12 * detail);
  } else if (kind == "box") {
    // [-1, 1]^3 seen from inside (normals inward), a square opening of 1/16 of the lid's area.
    const int n = 8 * detail;
    const float X[3] = {2, 0, 0}, Y[3] = {0, 2, 0}, Z[3] = {0, 0, 2};
    const float floor[3] = {-1, -1, -1}, lid[3] = {-1, 1, -1}, west[3] = {-1, -1, -1}, east[3] = {1, -1, -1},
                south[3] = {-1, -1, -1}, north[3] = {-1, -1, 1};
    m.grid(floor, X, Z, n, n);  // normal Z x X = +Y
    m.grid(lid, Z, X, n, n, [&](int i, int j) {  // normal X x Z = -Y
      double a = (i + 0.5) / n - 0.5, b = (j + 0.5) / n - 0.5;
      return std::fabs(a) < 0.125 && std::fabs(b) < 0.125;
    });
    m.grid(west, Z, Y, n, n);   // Y x Z = +X
    m.grid(east, Y, Z, n, n);   // Z x Y = -X
    m.grid(south, Y, X, n, n);  // X x Y = +Z
    m.grid(north, X, Y, n, n);  // Y x X = -Z
    // A block on the floor, so the interior has something to shadow and reflect.
    const float bx[3] = {0.6f, 0, 0}, by[3] = {0, 0.6f, 0}, bz[3] = {0, 0, 0.6f};
    const float b0[3] = {-0.3f, -1, -0.3f}, b1[3] = {-0.3f, -0.4f, -0.3f}, b2[3] = {0.3f, -1, -0.3f},
                b3[3] = {-0.3f, -1, 0.3f};
    const int k = 3 * detail;
    m.grid(b1, bx, bz, k, k);  // top: bz x bx = +Y
    m.grid(b0, by, bz, k, k);  // x = -0.3: bz x by = -X
    m.grid(b2, bz, by, k, k);  // x = +0.3: by x bz = +X
    m.grid(b0, bx, by, k, k);  // z = -0.3: by x bx = -Z
    m.grid(b3, by, bx, k, k);  // z = +0.3: bx x by = +Z
  } else if (kind.rfind("bunny-plane:", 0) == 0 || kind.rfind("mesh-plane:", 0) == 0) {
    SceneData s = loadScene(kind.substr(kind.find(':') + 1));
    m.p = s.positions;
    m.t = s.triangles;
    float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
    for (size_t i = 0; i < s.vertexCount(); ++i) {
      if (!s.referenced.empty() && !s.referenced[i]) continue;
      for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], s.positions[3 * i + size_t(k)]), hi[k] = std::max(hi[k], s.positions[3 * i + size_t(k)]);
    }
    float ext = std::max({hi[0] - lo[0], hi[2] - lo[2], hi[1] - lo[1]});
    float cx = 0.5f * (lo[0] + hi[0]), cz = 0.5f * (lo[2] + hi[2]);
    const float o[3] = {cx - 1.5f * ext, lo[1] + 0.001f * ext, cz - 1.5f * ext}, u[3] = {3 * ext, 0, 0}, v[3] = {0, 0, 3 * ext};
    m.grid(o, u, v, 24 * detail, 24 * detail);
  } else {
    fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown scene '" + kind + "' (sphere, sphere-plane, box, bunny-plane:PATH)");
  }
  writePly(path, m);
}

int selfTestComm(uint64_t bytes, size_t blockBytes, size_t maxMessage) {
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  MPI_Comm comm;
  MPI_Comm_dup(MPI_COMM_WORLD, &comm);
  // Data like a transport: smooth floats with runs of zeros (compressible), then noise (not).
  auto fill = [&](Bytes& d) {
    d.resize(size_t(bytes));
    size_t nf = d.size() / 8;
    for (size_t i = 0; i < nf; ++i) {
      float f = (i / 64) % 3 == 0 ? 0.0f : float(std::sin(double(i) * 1e-3) * 0.25 + 0.3);
      std::memcpy(d.data() + 4 * i, &f, 4);
    }
    uint64_t x = 0x2545F4914F6CDD1Dull;
    for (size_t i = 4 * nf; i < d.size(); ++i) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;
      d[i] = uint8_t(x >> 24);
    }
  };
  auto hash = [](const Bytes& d) {
    uint64_t h = 14695981039346656037ull;
    for (uint8_t c : d) h = (h ^ c) * 1099511628211ull;
    return h;
  };
  Bytes want;
  fill(want);
  const uint64_t wantHash = hash(want);
  int bad = 0;
  BcastStats z, raw;
  for (int compress = 1; compress >= 0; --compress) {
    Bytes d;
    if (rank == 0) d = want;
    BcastStats st = broadcastBlocks(comm, 0, d, bytes, compress != 0, blockBytes, nullptr);
    if (hash(d) != wantHash || d.size() != want.size()) bad = 1;
    (compress ? z : raw) = st;
  }
  // Point to point, chunked: rank 1 sends the data to rank 0 in messages of at most maxMessage bytes.
  Link link(comm, maxMessage);
  if (rank == 1) {
    Header h;
    h.kind = 1;
    link.send(0, kTagTest, h, want);
    link.flush(60, nullptr);
  } else if (rank == 0 && size > 1) {
    Header h;
    int from = -1;
    while (!link.probe(kTagTest, 1, &h, &from)) nap();
    Bytes got = link.receive(from, kTagTest, h, nullptr);
    if (hash(got) != wantHash) bad = 1;
  }
  int anyBad = 0;
  MPI_Allreduce(&bad, &anyBad, 1, MPI_INT, MPI_MAX, comm);
  if (rank == 0) {
    std::printf("broadcast round trip, %d ranks: %llu bytes -> %llu with zlib (ratio %.2f, %zu blocks, compress %.1f ms, "
                "%.1f ms); raw %.1f ms; chunked p2p of %llu bytes in messages <= %zu bytes: %s\n",
                size, (unsigned long long)bytes, (unsigned long long)z.sentBytes,
                double(z.rawBytes) / double(std::max<uint64_t>(1, z.sentBytes)), z.blocks, z.compressMs, z.wallMs,
                raw.wallMs, (unsigned long long)bytes, maxMessage, anyBad ? "MISMATCH" : "identical on every rank");
    std::fflush(stdout);
  }
  MPI_Comm_free(&comm);
  return anyBad ? 1 : 0;
}

std::string predictSetup(const std::string& reportPath, int nodes, double linkMBs, double threadsPerNode, int fromLevel,
                         int toLevel) {
  std::ifstream f(reportPath);
  if (!f) fail(PPRT_ERROR_IO, "cannot read " + reportPath);
  nlohmann::json j = nlohmann::json::parse(f);
  const nlohmann::json& cj = j.at("costs");
  const double threadsHere = j.value("threads_per_rank", 1.0);
  const double scale = threadsHere / std::max(1.0, threadsPerNode);  // compute costs per rank, linear in threads
  Costs c;
  c.rayMs = cj.value("ray_ms", 0.0) * scale;
  c.cellMs = cj.value("cell_ms", 0.0) * scale;
  c.dsFixedMs = cj.value("ds_fixed_ms", 0.0);
  c.chunkBounceMs = cj.value("chunk_bounce_ms", 0.0);
  c.nzMsWorker = cj.value("nz_ms_worker", 0.0) * scale;
  c.chunkBounceMsWorker = cj.value("chunk_bounce_ms_worker", 0.0);
  c.publishFixedMs = cj.value("publish_fixed_ms", 0.0);
  c.dsMs = cj.value("ds_ms_per_vertex_cell", 0.0) * scale;
  c.nzMs = cj.value("nz_ms", 0.0) * scale;
  c.taskMs = cj.value("task_ms", 0.0) + 0.2;  // plus a Gigabit round trip and framing
  c.compressBytesPerMs = cj.value("compress_mb_per_s", 0.0) * 1e3;
  c.decompressBytesPerMs = cj.value("decompress_mb_per_s", 0.0) * 1e3;
  c.ratioA = cj.value("ratio_A", 1.0);
  c.ratioT0 = cj.value("ratio_T0", 1.0);
  c.ratioTb = cj.value("ratio_Tb", 1.0);
  c.publishBytesPerMs = cj.value("publish_mb_per_s", 0.0) * 1e3;
  // "compress": "auto" | "on" | "off" (older reports: a bool). Auto: the faster way per broadcast.
  const nlohmann::json& cz = j.contains("compress") ? j["compress"] : nlohmann::json(true);
  c.compress = cz.is_boolean() ? cz.get<bool>() : cz.is_string() && cz.get<std::string>() == "on";
  c.compressAuto = cz.is_string() && cz.get<std::string>() == "auto";
  // Gigabit: a large MPICH broadcast (scatter + ring allgather) costs about 2 n / link per rank;
  // the gather into the master shares its one link.
  c.bcastBytesPerMs = linkMBs * 1e3 / 2;
  c.p2pBytesPerMs = linkMBs * 1e3;
  Setup s;
  s.workers = std::max(1, nodes - 1);
  std::vector<LevelShape> shapes;
  for (const auto& sj : j.at("shapes")) {
    LevelShape L;
    L.level = sj.value("level", 0);
    L.vertices = sj.value("vertices", 0.0);
    L.cells = sj.value("cells", 0.0);
    L.channels = sj.value("channels", 1.0);
    L.raysTraced = sj.value("rays_traced", 0.0);
    L.raysTested = sj.value("rays_tested", 0.0);
    L.occludedFraction = sj.value("occluded_fraction", 0.0);
    L.rowsA = sj.value("rows_A", 0.0);
    L.nnz = sj.value("nnz", 0.0);
    L.chunks = sj.value("chunks", 0.0);
    L.chunkBounces = sj.value("chunk_bounces", 0.0);
    L.activePerBounce = sj.value("active_per_bounce", std::vector<double>());
    L.visBytes = sj.value("vis_bytes", 0.0);
    shapes.push_back(L);
  }
  if (shapes.empty()) fail(PPRT_ERROR_INVALID_ARGUMENT, reportPath + " has no level shapes");
  nlohmann::json out = nlohmann::json::array();
  double v1 = 0, traceEnd = 0, masterEnd = 0;
  std::printf("prediction for %d nodes (%d workers), %.0f MB/s links, %.0f threads per node, from %s\n", nodes,
              s.workers, linkMBs, threadsPerNode, reportPath.c_str());
  std::printf("level  directions      V1 (ms)      V2 (ms)   shape\n");
  for (int r = fromLevel; r <= toLevel; ++r) {
    LevelShape L;
    auto it = std::find_if(shapes.begin(), shapes.end(), [&](const LevelShape& x) { return x.level == r; });
    bool measured = it != shapes.end();
    if (measured) {
      L = *it;
    } else {
      std::vector<LevelShape> before;
      for (const LevelShape& x : shapes)
        if (x.level < r) before.push_back(x);
      if (before.empty()) continue;
      L = forecastShape(before, r);
    }
    // V1: levels one after the other. V2: workers trace level r while the master shades r-1.
    Prediction p1 = predictV1(L, c, s, 0);
    v1 += p1.totalMs;
    Prediction p2 = predictV2(L, c, s, 0);
    traceEnd += p2.traceMs;
    masterEnd = std::max(traceEnd, masterEnd) + p2.irMs + p2.publishMs;
    // One level alone (not progressive: every ray traced, nothing to wait for), as the paper's Figures 3-5.
    LevelShape alone = L;
    alone.raysTraced = L.raysTested;
    const double s1 = predictV1(alone, c, s, 0).totalMs, s2 = predictV2(alone, c, s, 0).totalMs;
    std::printf("%5d  %10.0f  %11.0f  %11.0f   %s (one level alone: V1 %.0f, V2 %.0f)\n", r, L.cells, v1, masterEnd,
                measured ? "measured" : "forecast", s1, s2);
    out.push_back({{"level", r}, {"directions", L.cells}, {"v1_ms", v1}, {"v2_ms", masterEnd},
                   {"v1_level", p1.json()}, {"v2_level", p2.json()}, {"v1_alone_ms", s1}, {"v2_alone_ms", s2},
                   {"shape", measured ? "measured" : "forecast"}});
  }
  std::fflush(stdout);
  return out.dump(2);
}

}  // namespace pprt::cluster
