// The reference solver (ground truth for the time-error benchmark, issue 7): per-vertex exitant
// radiance under a distant environment by Monte Carlo path tracing over the continuous sphere, in
// double precision, with a per-vertex standard error. It is independent of the transport code path:
// no cells, no visibility matrix, no interpolation of vertex values at hit points. It shares only
// scene loading, the environment lookup and Embree (through SceneBvh, for the BVH and the vertex
// ray origins).
//
// Model (docs/design.md, "What is computed", the same physics the bake discretises): diffuse, one-sided surfaces. For vertex
// x with normal N and albedo rho, L(x) = rho/pi * integral over the upper hemisphere of N of
// Li(w) (w.N) dw, sampled cosine-weighted. Li(w) is the environment when the ray escapes; at a hit
// the shading normal is the barycentric blend of the hit triangle's vertex normals, and the hit
// reflects only if the direction back to the ray's origin lies in its upper hemisphere (else it is
// black, as in the bake, Mitsuba and pbrt); a reflecting hit's radiance is computed recursively at
// the true hit point (albedo = barycentric blend of vertex albedo), up to `bounces` surface
// reflections. Secondary rays start at the hit point lifted along the geometric normal (toward the
// side the ray came from) by the scene-relative offset SceneBvh::rayOffset().
//
// One run gives every bounce cap 0..bounces at once: a path's escape after k reflections counts
// toward every cap >= k (the estimates share their samples, so their differences are low-noise).
// It can also evaluate, on the same paths, the piecewise-constant cell-mean lighting of chosen
// levels (what the bake sees), which isolates the lighting-resolution part of the bake's error.
//
// Determinism: sample s of vertex v draws from its own counter-based stream seeded by (seed, v, s);
// vertices are independent, so results are bit-identical for any thread count.
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "envmap/envmap.h"
#include "scene/scene.h"
#include "visibility/visibility.h"

namespace pprt {

// Escaping radiance of a direction (world frame), RGB, for analytic environments in tests.
using RadianceFunction = std::function<std::array<double, 3>(const Vec3&)>;

// How directions are drawn. Continuation directions are always cosine-weighted about the shading
// normal. Cosine: that is all (escaping rays see the environment), the estimator. Mis: at
// every surface point also one environment sample (next-event estimation with a shadow ray) drawn
// in proportion to the map's luminance (level-6 cell means, uniform in each cell's face square),
// the two combined by multiple importance sampling (power heuristic): the same expectation, far
// less variance under light probes with small bright sources. Auto: Mis for an image map, Cosine
// for a constant map or a radiance function (where the cosine estimator is exact or adequate).
enum class ReferenceSampling { Auto, Cosine, Mis };

struct ReferenceOptions {
  int bounces = 2;         // surface reflections after the first (0 = direct lighting only)
  int64_t samples = 256;   // paths per vertex
  uint64_t seed = 1;
  int threads = 0;         // 0 = all cores this process may use
  ReferenceSampling sampling = ReferenceSampling::Auto;
  // Also estimate the radiance under the cell-mean lighting of these levels (projectEnvironment),
  // on the same paths. Only with an environment map.
  std::vector<int> cellLevels;
  // The vertex-interpolation probe (the benchmark's error split): when set, one more lighting slot
  // in which, on the same paths, the radiance at the first hit is not traced on but the barycentric
  // blend of these per-vertex values with one cap fewer (what the bake's IR does with T_{b-1}).
  // Layout [cap 0..bounces][vertex][R, G, B, Y], e.g. point() of an earlier run with the same options.
  const std::vector<double>* interpolateFrom = nullptr;
  // Which side of a hit reflects (the bake's BakeOptions::backFaces): Shading, the side of the
  // shading normal at the hit (the model above); Winding, the side the hit triangle's winding faces
  // (its geometric normal), the energy-conserving rule. Under either, a reflecting hit continues
  // about its shading normal.
  BackFaceRule backFaces = BackFaceRule::Shading;
  // Progress: (vertices done, total); return false to cancel (throws CANCELLED).
  std::function<bool(int64_t, int64_t)> progress;
};

// Channels of every estimate: R, G, B and the luminance Y = 0.2126 R + 0.7152 G + 0.0722 B (its
// standard error comes from the per-sample luminance, so it carries the channels' correlation).
constexpr int kRefChannels = 4;
inline double luminance(double r, double g, double b) { return 0.2126 * r + 0.7152 * g + 0.0722 * b; }

struct ReferenceResult {
  size_t vertices = 0;
  int bounces = 0;
  int64_t samples = 0;
  // Lighting slots: 0 = point lookup (or the function); 1 + k = cell means of cellLevels[k];
  // the last one = the interpolation probe when interpolated is true.
  int lightings = 1;
  std::vector<int> cellLevels;
  bool interpolated = false;
  // [lighting][cap 0..bounces][vertex][R, G, B, Y]: the mean, its standard error, and the standard
  // error of a difference on the same paths: for lighting l >= 1, of (l, cap) - (0, cap); for
  // lighting 0, of (0, bounces) - (0, cap) (what the cap truncates). Vertices that are unreferenced
  // or have no normal are 0 with error 0 (valid[v] = 0).
  std::vector<double> mean, stdError, diffError;
  std::vector<uint8_t> valid;
  ReferenceSampling sampling = ReferenceSampling::Cosine;  // the one used
  int64_t raysTraced = 0;            // including shadow rays
  int64_t backFaceHits = 0;          // hits that reflected nothing (one-sided surfaces)
  double ms = 0;

  size_t index(int lighting, int cap, size_t v, int c) const {
    return ((size_t(lighting) * size_t(bounces + 1) + size_t(cap)) * vertices + v) * kRefChannels + size_t(c);
  }
  double value(int lighting, int cap, size_t v, int c) const { return mean[index(lighting, cap, v, c)]; }
  double error(int lighting, int cap, size_t v, int c) const { return stdError[index(lighting, cap, v, c)]; }
  int interpolationSlot() const { return interpolated ? lightings - 1 : -1; }
  // The point-lighting block, [cap][vertex][R, G, B, Y] (for interpolateFrom).
  std::vector<double> point() const;
  // 3 floats per vertex (RGB) of one lighting and cap: the mean and its standard error.
  std::vector<float> rgb(int lighting, int cap) const;
  std::vector<float> rgbError(int lighting, int cap) const;
};

// Path-traces every referenced vertex of the scene. env: the map (its rotation and scale apply);
// fn, when set, replaces the map's point lookup (cellLevels then still need the map).
ReferenceResult computeReference(const SceneData& scene, const SceneBvh& bvh, const EnvironmentMap* env,
                                 const RadianceFunction& fn, const ReferenceOptions& options);
// Builds the BVH on the given Embree device.
ReferenceResult computeReference(RTCDevice device, const SceneData& scene, const EnvironmentMap& env,
                                 const ReferenceOptions& options);

// Scene-relative error statistics of per-vertex luminance errors: the benchmark's columns.
struct ErrorStats {
  size_t vertices = 0;
  double meanReference = 0;      // mean reference luminance
  double rmse = 0;               // raw, radiance units
  double noiseVariance = 0;      // mean variance of the noise in the errors (the reference's)
  double rmseCorrected = 0;      // sqrt(max(0, MSE - noiseVariance)): the reference's noise removed
  double relRmse = 0;            // rmseCorrected / meanReference
  double relRmseRaw = 0;         // rmse / meanReference
  double p99 = 0, max = 0;       // absolute error, radiance units (raw)
  double outside3Sigma = 0;      // fraction of vertices with |error| > 3 sigma + 1e-4 of the mean (float
                                 // rounding: an exact, noise-free reference must not count it)
  double bias = 0;               // mean signed error / meanReference
};
// error, noiseVariance, sigma: per vertex; only vertices with valid[v] count.
ErrorStats errorStats(const std::vector<double>& error, const std::vector<double>& noiseVariance,
                      const std::vector<double>& sigma, const std::vector<uint8_t>& valid, double meanReference);
// estimate (3 floats per vertex, RGB) against (lighting, cap) of ref, by luminance.
ErrorStats compareToReference(const std::vector<float>& estimate, const ReferenceResult& ref, int lighting, int cap);
// (lighting, cap) - (0, cap) for lighting >= 1, or (0, cap) - (0, bounces) for lighting 0, with
// the noise of that difference on the same paths (diffError); relative to the mean of (0, bounces).
ErrorStats referenceDifference(const ReferenceResult& ref, int lighting, int cap);

}  // namespace pprt
