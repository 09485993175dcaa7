#include "tools/reference.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <thread>

#include "api/entry.h"
#include "core/sysinfo.h"
#include "io/pprt_file.h"
#include "sphere/cells.h"
#include "tools/pprt_tools.h"

namespace pprt {

namespace {

// SplitMix64's finaliser: a strong 64-bit mix, used both to seed and to step the streams.
inline uint64_t mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// Counter-based stream per (seed, vertex, sample): SplitMix64 from a hashed start.
struct Rng {
  uint64_t state;
  Rng(uint64_t seed, uint64_t vertex, uint64_t sample)
      : state(mix64(seed ^ mix64(vertex * 0x9e3779b97f4a7c15ull + mix64(sample + 0x632be59bd9b4e019ull)))) {}
  double uniform() {  // [0, 1), 53 bits
    state += 0x9e3779b97f4a7c15ull;
    return double(mix64(state) >> 11) * 0x1.0p-53;
  }
};

// Cosine-weighted direction about unit n (Duff et al. 2017 orthonormal basis).
Vec3 sampleCosine(const Vec3& n, double u1, double u2) {
  const double sign = std::copysign(1.0, n.z);
  const double a = -1.0 / (sign + n.z);
  const double b = n.x * n.y * a;
  const Vec3 t(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
  const Vec3 bt(b, sign + n.y * n.y * a, -n.y);
  const double r = std::sqrt(u1), phi = 2.0 * kPi * u2;
  const double z = std::sqrt(std::max(0.0, 1.0 - u1));
  return normalize(t * (r * std::cos(phi)) + bt * (r * std::sin(phi)) + n * z);
}

// Welford accumulators over the samples of one vertex.
struct Moments {
  std::vector<double> mean, m2;
  void reset(size_t n) {
    mean.assign(n, 0.0);
    m2.assign(n, 0.0);
  }
  void add(size_t i, double x, double invCount) {
    const double d = x - mean[i];
    mean[i] += d * invCount;
    m2[i] += d * (x - mean[i]);
  }
};

constexpr size_t kBlock = 16;  // vertices per work item
constexpr int kSamplerLevel = 6;  // 24,576 cells: a few texels of a 256-texel cube face each

// Importance sampling of an environment map by its luminance: a cell of level kSamplerLevel is
// drawn in proportion to (mean luminance x solid angle), plus a floor of 1e-3 of the average so
// every direction stays possible, then a point uniform in the cell's square on its cube face.
// pdf (per steradian) = P(cell) / area(square) x (1 + a^2 + b^2)^(3/2).
class EnvSampler {
public:
  EnvSampler(const EnvironmentMap& env, int level) : n_(1u << level) {
    const std::vector<float> cells = projectEnvironment(env, level);
    const CellLevel& cl = cellLevel(level);
    const size_t count = size_t(6) * n_ * n_;
    std::vector<double> w(count);
    double total = 0;
    for (uint32_t face = 0; face < 6; ++face)
      for (uint32_t iu = 0; iu < n_; ++iu)
        for (uint32_t iv = 0; iv < n_; ++iv) {
          const size_t j = size_t(face) * n_ * n_ + mortonEncode(iu, iv);
          const double y = luminance(cells[3 * j], cells[3 * j + 1], cells[3 * j + 2]);
          const size_t k = (size_t(face) * n_ + iu) * n_ + iv;
          w[k] = std::max(0.0, y) * cl.solidAngle[j];
          total += w[k];
        }
    if (!(total > 0) || !std::isfinite(total)) return;
    const double floorWeight = 1e-3 * total / double(count);
    cdf_.resize(count);
    prob_.resize(count);
    double run = 0;
    for (size_t k = 0; k < count; ++k) {
      run += w[k] + floorWeight;
      cdf_[k] = run;
    }
    total_ = run;
    for (size_t k = 0; k < count; ++k) prob_[k] = (w[k] + floorWeight) / total_;
    invArea_ = double(n_) * double(n_) / 4.0;
  }
  bool usable() const { return !cdf_.empty(); }
  Vec3 sample(double u1, double u2, double u3, double* pdf) const {
    const double target = u1 * total_;
    size_t k = size_t(std::upper_bound(cdf_.begin(), cdf_.end(), target) - cdf_.begin());
    if (k >= cdf_.size()) k = cdf_.size() - 1;
    const uint32_t face = uint32_t(k / (size_t(n_) * n_)), iu = uint32_t(k / n_ % n_), iv = uint32_t(k % n_);
    const double a = -1.0 + (iu + u2) * 2.0 / n_, b = -1.0 + (iv + u3) * 2.0 / n_;
    const double r2 = 1.0 + a * a + b * b;
    *pdf = prob_[k] * invArea_ * r2 * std::sqrt(r2);
    return normalize(faceDirection(int(face), a, b));
  }
  double pdf(const Vec3& d) const {
    int face;
    double a, b;
    directionToFace(d, &face, &a, &b);
    const size_t k = (size_t(face) * n_ + cellOf(a)) * n_ + cellOf(b);
    const double r2 = 1.0 + a * a + b * b;
    return prob_[k] * invArea_ * r2 * std::sqrt(r2);
  }

private:
  uint32_t cellOf(double a) const {
    double f = std::floor((a + 1.0) * 0.5 * double(n_));
    if (!(f >= 0)) f = 0;
    if (f > double(n_ - 1)) f = double(n_ - 1);
    return uint32_t(f);
  }
  uint32_t n_;
  std::vector<double> cdf_, prob_;
  double total_ = 0, invArea_ = 0;
};

// Power heuristic for one sample from each of two strategies.
inline double powerWeight(double p, double other) {
  const double a = p * p, b = other * other;
  return a + b > 0 ? a / (a + b) : 0.0;
}

}  // namespace

std::vector<double> ReferenceResult::point() const {
  return std::vector<double>(mean.begin(), mean.begin() + std::ptrdiff_t(size_t(bounces + 1) * vertices * kRefChannels));
}

std::vector<float> ReferenceResult::rgb(int lighting, int cap) const {
  std::vector<float> out(3 * vertices);
  for (size_t v = 0; v < vertices; ++v)
    for (int c = 0; c < 3; ++c) out[3 * v + size_t(c)] = float(value(lighting, cap, v, c));
  return out;
}

std::vector<float> ReferenceResult::rgbError(int lighting, int cap) const {
  std::vector<float> out(3 * vertices);
  for (size_t v = 0; v < vertices; ++v)
    for (int c = 0; c < 3; ++c) out[3 * v + size_t(c)] = float(error(lighting, cap, v, c));
  return out;
}

ReferenceResult computeReference(const SceneData& scene, const SceneBvh& bvh, const EnvironmentMap* env,
                                 const RadianceFunction& fn, const ReferenceOptions& o) {
  Timer timer;
  if (o.bounces < 0 || o.bounces > 1000) fail(PPRT_ERROR_INVALID_ARGUMENT, "reference bounces must be in 0..1000");
  if (o.samples < 2) fail(PPRT_ERROR_INVALID_ARGUMENT, "reference samples must be at least 2 (for the standard error)");
  if (!env && !fn) fail(PPRT_ERROR_INVALID_ARGUMENT, "reference: no environment");
  if (!o.cellLevels.empty() && !env) fail(PPRT_ERROR_INVALID_ARGUMENT, "reference: cell-mean lighting needs an environment map");
  for (int l : o.cellLevels)
    if (l < 0 || l > kMaxLevel) fail(PPRT_ERROR_INVALID_ARGUMENT, "reference: cell level must be in 0.." + std::to_string(kMaxLevel));

  const size_t nv = scene.vertexCount(), nt = scene.triangleCount();
  const int B = o.bounces, caps = B + 1;
  const int cellSlots = int(o.cellLevels.size());
  const bool interp = o.interpolateFrom != nullptr;
  const int slots = 1 + cellSlots + (interp ? 1 : 0);
  const int interpSlot = interp ? slots - 1 : -1;
  if (interp && o.interpolateFrom->size() < size_t(caps) * nv * kRefChannels)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "reference: interpolateFrom holds fewer than (bounces + 1) x vertices x 4 values");

  ReferenceResult res;
  res.vertices = nv;
  res.bounces = B;
  res.samples = o.samples;
  res.lightings = slots;
  res.cellLevels = o.cellLevels;
  res.interpolated = interp;
  const size_t total = size_t(slots) * size_t(caps) * nv * kRefChannels;
  res.mean.assign(total, 0.0);
  res.stdError.assign(total, 0.0);
  res.diffError.assign(total, 0.0);
  res.valid.assign(nv, 0);

  // Double-precision geometry in the BVH's centred frame.
  const Vec3 centre = bvh.centre();
  std::vector<Vec3> pos(nv), nrm(nv);
  for (size_t v = 0; v < nv; ++v) {
    pos[v] = Vec3(scene.positions[3 * v], scene.positions[3 * v + 1], scene.positions[3 * v + 2]) - centre;
    nrm[v] = Vec3(scene.normals[3 * v], scene.normals[3 * v + 1], scene.normals[3 * v + 2]);
    double l = length(nrm[v]);
    bool referenced = scene.referenced.empty() || scene.referenced[v];
    res.valid[v] = referenced && l > 0 && std::isfinite(l);
    if (res.valid[v]) nrm[v] = nrm[v] / l;
  }
  std::vector<Vec3> faceNormal(nt);
  for (size_t t = 0; t < nt; ++t) {
    const uint32_t* f = &scene.triangles[3 * t];
    faceNormal[t] = normalize(cross(pos[f[1]] - pos[f[0]], pos[f[2]] - pos[f[0]]));
  }
  std::vector<std::vector<float>> cellLight;
  for (int l : o.cellLevels) cellLight.push_back(projectEnvironment(*env, l));
  const double eps = bvh.rayOffset();
  const bool winding = o.backFaces == BackFaceRule::Winding;
  const float* albedo = scene.albedo.data();
  const uint32_t* tri = scene.triangles.data();

  const size_t nblocks = (nv + kBlock - 1) / kBlock;
  std::atomic<size_t> next{0};
  std::atomic<int64_t> done{0}, rays{0}, back{0};
  std::atomic<bool> cancelled{false};
  // Per-sample quantities per vertex: [value | difference][slot][cap][channel].
  const size_t perSet = size_t(slots) * size_t(caps) * kRefChannels;

  // Sampling strategy.
  bool mis = false;
  if (o.sampling == ReferenceSampling::Mis) {
    if (!env || env->layout == EnvLayout::Constant)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "reference: MIS sampling needs an image environment map");
    mis = true;
  } else if (o.sampling == ReferenceSampling::Auto) {
    mis = env && !fn && env->layout != EnvLayout::Constant;
  }
  std::unique_ptr<EnvSampler> sampler;
  if (mis) {
    sampler = std::make_unique<EnvSampler>(*env, kSamplerLevel);
    if (!sampler->usable()) mis = false;  // a black map: nothing to sample
  }
  res.sampling = mis ? ReferenceSampling::Mis : ReferenceSampling::Cosine;

  auto work = [&]() {
    RTCIntersectContext ctx;
    Moments m;
    std::vector<double> contrib(size_t(caps) * size_t(slots) * 3);  // [depth][slot][rgb]: light that reached the path's depth-th surface point
    std::vector<double> interpHit(size_t(caps) * 3);                // [cap][rgb] of the probe's first hit
    std::vector<double> x(perSet);
    int64_t localRays = 0, localBack = 0;
    auto setRay = [](RTCRay& ray, const Vec3& org, const Vec3& dir) {
      ray.org_x = float(org.x);
      ray.org_y = float(org.y);
      ray.org_z = float(org.z);
      ray.dir_x = float(dir.x);
      ray.dir_y = float(dir.y);
      ray.dir_z = float(dir.z);
      ray.tnear = 0.0f;
      ray.tfar = std::numeric_limits<float>::infinity();
      ray.mask = 0xffffffffu;
      ray.flags = 0;
      ray.time = 0.0f;
    };
    auto trace = [&](const Vec3& org, const Vec3& dir, RTCRayHit& rh) {
      setRay(rh.ray, org, dir);
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
      rtcInitIntersectContext(&ctx);
      rtcIntersect1(bvh.handle(), &ctx, &rh);
      ++localRays;
      return rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
    };
    auto occluded = [&](const Vec3& org, const Vec3& dir) {
      RTCRay ray;
      setRay(ray, org, dir);
      rtcInitIntersectContext(&ctx);
      rtcOccluded1(bvh.handle(), &ctx, &ray);
      ++localRays;
      return ray.tfar < 0.0f;  // Embree sets tfar = -inf on a hit
    };
    // Adds factor * beta * L_slot(dir) to every slot that sees the environment, at this depth.
    auto addLight = [&](int depth, const Vec3& dir, const double* beta, double factor) {
      double* c = &contrib[size_t(depth) * size_t(slots) * 3];
      std::array<double, 3> L;
      if (fn) {
        L = fn(dir);
      } else {
        auto f = lookupEnvironment(*env, dir);
        L = {f[0], f[1], f[2]};
      }
      for (int k = 0; k < 3; ++k) c[k] += factor * beta[k] * L[size_t(k)];
      for (int l = 0; l < cellSlots; ++l) {
        const int64_t j = directionToCell(o.cellLevels[size_t(l)], dir);
        for (int k = 0; k < 3; ++k) c[3 * (1 + l) + k] += factor * beta[k] * double(cellLight[size_t(l)][size_t(3 * j + k)]);
      }
    };
    for (;;) {
      const size_t b = next.fetch_add(1);
      if (b >= nblocks || cancelled.load(std::memory_order_relaxed)) break;
      const size_t v0 = b * kBlock, v1 = std::min(nv, v0 + kBlock);
      for (size_t v = v0; v < v1; ++v) {
        if (!res.valid[v]) continue;
        m.reset(2 * perSet);
        const Vec3 origin = bvh.origin(v);
        for (int64_t s = 0; s < o.samples; ++s) {
          Rng rng(o.seed, v, uint64_t(s));
          std::fill(contrib.begin(), contrib.end(), 0.0);
          std::fill(interpHit.begin(), interpHit.end(), 0.0);
          double beta[3] = {albedo[3 * v], albedo[3 * v + 1], albedo[3 * v + 2]};
          Vec3 org = origin, n = nrm[v];
          for (int depth = 0; depth <= B; ++depth) {
            // The continuation direction first, so the probe's first direction does not depend on
            // the strategy's other draws.
            const double u1 = rng.uniform(), u2 = rng.uniform();
            const Vec3 dir = sampleCosine(n, u1, u2);
            if (mis) {
              // Next-event estimation: one environment sample with a shadow ray.
              double pl = 0;
              const double e1 = rng.uniform(), e2 = rng.uniform(), e3 = rng.uniform();
              const Vec3 wl = sampler->sample(e1, e2, e3, &pl);
              const double c = dot(wl, n);
              if (c > 0 && pl > 0 && !occluded(org, wl)) {
                const double pb = c / kPi;
                addLight(depth, wl, beta, pb / pl * powerWeight(pl, pb));
              }
            }
            RTCRayHit rh;
            if (!trace(org, dir, rh)) {
              addLight(depth, dir, beta, mis ? powerWeight(dot(dir, n) / kPi, sampler->pdf(dir)) : 1.0);
              break;
            }
            const uint32_t prim = rh.hit.primID;
            const uint32_t* f = tri + 3 * size_t(prim);
            const double hu = rh.hit.u, hv = rh.hit.v, hw = 1.0 - hu - hv;
            Vec3 sn = nrm[f[0]] * hw + nrm[f[1]] * hu + nrm[f[2]] * hv;
            // One-sided: the way back is below the shading normal (Shading), or the triangle is met
            // from the side its winding faces away from (Winding).
            if (!(dot(winding ? faceNormal[prim] : sn, dir) < 0)) {
              ++localBack;
              break;
            }
            if (interp && depth == 0) {
              // The probe: the blend of the vertex values with one cap fewer.
              const std::vector<double>& V = *o.interpolateFrom;
              for (int cap = 1; cap <= B; ++cap)
                for (int k = 0; k < 3; ++k) {
                  const size_t base = size_t(cap - 1) * nv;
                  double blended = hw * V[(base + f[0]) * kRefChannels + size_t(k)] +
                                   hu * V[(base + f[1]) * kRefChannels + size_t(k)] +
                                   hv * V[(base + f[2]) * kRefChannels + size_t(k)];
                  interpHit[size_t(cap) * 3 + size_t(k)] = beta[k] * blended;
                }
            }
            if (depth == B) break;
            for (int k = 0; k < 3; ++k)
              beta[k] *= hw * albedo[3 * f[0] + k] + hu * albedo[3 * f[1] + k] + hv * albedo[3 * f[2] + k];
            if (beta[0] == 0 && beta[1] == 0 && beta[2] == 0) break;
            Vec3 p = pos[f[0]] * hw + pos[f[1]] * hu + pos[f[2]] * hv;
            Vec3 ng = faceNormal[prim];
            if (dot(ng, dir) > 0) ng = -ng;  // toward the side the ray came from
            org = p + ng * eps;
            n = normalize(sn);
          }
          // Cumulative over depth: cap c counts light that reached surface points 0..c.
          for (int l = 0; l < slots; ++l) {
            double acc[3] = {0, 0, 0};
            for (int cap = 0; cap <= B; ++cap) {
              double* xv = &x[(size_t(l) * size_t(caps) + size_t(cap)) * kRefChannels];
              if (l == interpSlot) {
                // Direct light at the vertex as the point lighting saw it, plus the blended first hit.
                for (int k = 0; k < 3; ++k) xv[k] = contrib[size_t(k)] + interpHit[size_t(cap) * 3 + size_t(k)];
              } else {
                const double* c = &contrib[(size_t(cap) * size_t(slots) + size_t(l)) * 3];
                for (int k = 0; k < 3; ++k) xv[k] = (acc[k] += c[k]);
              }
              xv[3] = luminance(xv[0], xv[1], xv[2]);
            }
          }
          const double invCount = 1.0 / double(s + 1);
          for (size_t i = 0; i < perSet; ++i) m.add(i, x[i], invCount);
          // Differences on the same paths: slot l >= 1 against the point lighting; slot 0's
          // truncation, (0, B) - (0, cap).
          for (int l = 0; l < slots; ++l)
            for (int cap = 0; cap <= B; ++cap)
              for (int k = 0; k < kRefChannels; ++k) {
                const size_t i = (size_t(l) * size_t(caps) + size_t(cap)) * kRefChannels + size_t(k);
                const double d = l == 0 ? x[size_t(B) * kRefChannels + size_t(k)] - x[i]
                                        : x[i] - x[size_t(cap) * kRefChannels + size_t(k)];
                m.add(perSet + i, d, invCount);
              }
        }
        const double ns = double(o.samples);
        for (int l = 0; l < slots; ++l)
          for (int cap = 0; cap <= B; ++cap)
            for (int k = 0; k < kRefChannels; ++k) {
              const size_t i = (size_t(l) * size_t(caps) + size_t(cap)) * kRefChannels + size_t(k);
              const size_t out = res.index(l, cap, v, k);
              res.mean[out] = m.mean[i];
              res.stdError[out] = std::sqrt(std::max(0.0, m.m2[i]) / (ns - 1.0) / ns);
              res.diffError[out] = std::sqrt(std::max(0.0, m.m2[perSet + i]) / (ns - 1.0) / ns);
            }
      }
      done.fetch_add(int64_t(v1 - v0));
    }
    rays.fetch_add(localRays);
    back.fetch_add(localBack);
  };

  const int threads = std::max(1, o.threads > 0 ? o.threads : hardwareThreads());
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  if (o.progress) {
    std::atomic<bool> finished{false};
    std::thread last([&] {
      work();
      finished = true;
    });
    while (!finished.load()) {
      if (!o.progress(done.load(), int64_t(nv))) {
        cancelled = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    last.join();
  } else {
    work();
  }
  for (auto& t : pool) t.join();
  if (cancelled) fail(PPRT_ERROR_CANCELLED, "reference cancelled");
  if (o.progress) o.progress(int64_t(nv), int64_t(nv));
  res.raysTraced = rays.load();
  res.backFaceHits = back.load();
  res.ms = timer.ms();
  return res;
}

ReferenceResult computeReference(RTCDevice device, const SceneData& scene, const EnvironmentMap& env,
                                 const ReferenceOptions& options) {
  SceneBvh bvh(device, scene);
  return computeReference(scene, bvh, &env, RadianceFunction(), options);
}

ErrorStats errorStats(const std::vector<double>& error, const std::vector<double>& noiseVariance,
                      const std::vector<double>& sigma, const std::vector<uint8_t>& valid, double meanReference) {
  ErrorStats s;
  s.meanReference = meanReference;
  std::vector<double> absErr;
  double sq = 0, noise = 0, sum = 0;
  size_t outside = 0;
  for (size_t v = 0; v < error.size(); ++v) {
    if (!valid[v]) continue;
    const double e = error[v];
    sq += e * e;
    sum += e;
    noise += noiseVariance[v];
    absErr.push_back(std::fabs(e));
    if (std::fabs(e) > 3.0 * sigma[v] + 1e-4 * meanReference) ++outside;
  }
  s.vertices = absErr.size();
  if (s.vertices == 0) return s;
  const double n = double(s.vertices);
  const double mse = sq / n;
  s.noiseVariance = noise / n;
  s.rmse = std::sqrt(mse);
  s.rmseCorrected = std::sqrt(std::max(0.0, mse - s.noiseVariance));
  s.relRmse = meanReference > 0 ? s.rmseCorrected / meanReference : 0.0;
  s.relRmseRaw = meanReference > 0 ? s.rmse / meanReference : 0.0;
  s.bias = meanReference > 0 ? sum / n / meanReference : 0.0;
  s.outside3Sigma = double(outside) / n;
  std::sort(absErr.begin(), absErr.end());
  s.max = absErr.back();
  s.p99 = absErr[std::min(absErr.size() - 1, size_t(std::ceil(0.99 * n)) - 1)];
  return s;
}

namespace {
double meanLuminance(const ReferenceResult& ref, int lighting, int cap) {
  double sum = 0;
  size_t n = 0;
  for (size_t v = 0; v < ref.vertices; ++v)
    if (ref.valid[v]) {
      sum += ref.value(lighting, cap, v, 3);
      ++n;
    }
  return n ? sum / double(n) : 0.0;
}
}  // namespace

ErrorStats compareToReference(const std::vector<float>& estimate, const ReferenceResult& ref, int lighting, int cap) {
  if (estimate.size() != 3 * ref.vertices)
    fail(PPRT_ERROR_INVALID_ARGUMENT, "compareToReference: the estimate has " + std::to_string(estimate.size()) +
                                          " values, expected 3 x " + std::to_string(ref.vertices));
  std::vector<double> err(ref.vertices), var(ref.vertices), sigma(ref.vertices);
  for (size_t v = 0; v < ref.vertices; ++v) {
    double y = luminance(estimate[3 * v], estimate[3 * v + 1], estimate[3 * v + 2]);
    err[v] = y - ref.value(lighting, cap, v, 3);
    sigma[v] = ref.error(lighting, cap, v, 3);
    var[v] = sigma[v] * sigma[v];
  }
  return errorStats(err, var, sigma, ref.valid, meanLuminance(ref, lighting, cap));
}

ErrorStats referenceDifference(const ReferenceResult& ref, int lighting, int cap) {
  std::vector<double> err(ref.vertices), var(ref.vertices), sigma(ref.vertices);
  for (size_t v = 0; v < ref.vertices; ++v) {
    err[v] = lighting == 0 ? ref.value(0, cap, v, 3) - ref.value(0, ref.bounces, v, 3)
                           : ref.value(lighting, cap, v, 3) - ref.value(0, cap, v, 3);
    sigma[v] = ref.diffError[ref.index(lighting, cap, v, 3)];
    var[v] = sigma[v] * sigma[v];
  }
  return errorStats(err, var, sigma, ref.valid, meanLuminance(ref, 0, ref.bounces));
}

}  // namespace pprt

using namespace pprt;
using pprt::api::committedMap;
using pprt::api::guard;
using pprt::api::requireNonNull;

extern "C" {

PPRTError pprtReferenceRadiance(PPRTScene scene, PPRTEnvironment env, int bounces, int64_t samples, uint64_t seed,
                                PPRTReferenceSampling sampling, int threads, float* rgb, float* stdError, size_t count) {
  // A C caller may pass any int: read it as one (a load of an out-of-range enum is undefined).
  int samplingValue = 0;
  static_assert(sizeof samplingValue == sizeof sampling, "PPRTReferenceSampling is an int");
  std::memcpy(&samplingValue, &sampling, sizeof samplingValue);
  return guard(scene ? scene->device : nullptr, [&] {
    requireNonNull(scene, "scene");
    requireNonNull(env, "environment");
    requireNonNull(rgb, "rgb (out)");
    if (env->device != scene->device) fail(PPRT_ERROR_INVALID_ARGUMENT, "environment and scene belong to different devices");
    const std::shared_ptr<const SceneData> snapshot = scene->snapshot();  // a concurrent albedo change swaps, never mutates
    const SceneData& s = *snapshot;
    if (count != size_t(3) * s.vertexCount())
      fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected 3 * vertices = " +
                                            std::to_string(size_t(3) * s.vertexCount()));
    if (bounces < 0 || bounces > 1000) fail(PPRT_ERROR_INVALID_ARGUMENT, "bounces must be in 0..1000");
    if (samples < 2) fail(PPRT_ERROR_INVALID_ARGUMENT, "samples must be at least 2");
    if (threads < 0 || threads > 1024) fail(PPRT_ERROR_INVALID_ARGUMENT, "threads must be in 0..1024");
    if (samplingValue != PPRT_REFERENCE_SAMPLING_AUTO && samplingValue != PPRT_REFERENCE_SAMPLING_COSINE &&
        samplingValue != PPRT_REFERENCE_SAMPLING_MIS)
      fail(PPRT_ERROR_INVALID_ARGUMENT, "unknown sampling " + std::to_string(samplingValue) + " (AUTO, COSINE or MIS)");
    const std::shared_ptr<const EnvironmentMap> map = committedMap(env);
    ReferenceOptions o;
    o.sampling = samplingValue == PPRT_REFERENCE_SAMPLING_COSINE ? ReferenceSampling::Cosine
                 : samplingValue == PPRT_REFERENCE_SAMPLING_MIS  ? ReferenceSampling::Mis
                                                            : ReferenceSampling::Auto;
    o.bounces = bounces;
    o.samples = samples;
    o.seed = seed;
    o.threads = threads > 0 ? threads : scene->device->device->threads();
    ReferenceResult r = computeReference(scene->device->device->embree(), s, *map, o);
    std::string embreeError = scene->device->device->takeEmbreeError();
    if (!embreeError.empty()) fail(PPRT_ERROR_EMBREE, embreeError);
    std::vector<float> mean = r.rgb(0, bounces);
    std::memcpy(rgb, mean.data(), mean.size() * sizeof(float));
    if (stdError) {
      std::vector<float> se = r.rgbError(0, bounces);
      std::memcpy(stdError, se.data(), se.size() * sizeof(float));
    }
  });
}

PPRTError pprtSaveSceneRadiancePLY(PPRTScene scene, const float* rgb, size_t count, const char* path) {
  return guard(scene ? scene->device : nullptr, [&] {
    requireNonNull(scene, "scene");
    requireNonNull(rgb, "rgb");
    requireNonNull(path, "path");
    const std::shared_ptr<const SceneData> snapshot = scene->snapshot();  // a concurrent albedo change swaps, never mutates
    const SceneData& s = *snapshot;
    if (count != size_t(3) * s.vertexCount())
      fail(PPRT_ERROR_INVALID_ARGUMENT, "count is " + std::to_string(count) + ", expected " + std::to_string(size_t(3) * s.vertexCount()));
    for (size_t i = 0; i < count; ++i)
      if (!std::isfinite(rgb[i])) fail(PPRT_ERROR_INVALID_ARGUMENT, "radiance of vertex " + std::to_string(i / 3) + " is not finite");
    writeRadiancePly(path, s.positions, s.normals, s.triangles, std::vector<float>(rgb, rgb + count));
  });
}

}  // extern "C"
