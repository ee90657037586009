// CPU twin check for the shared host/device code: the analytic model step, the navigation cost
// and the flat LWPR prediction evaluated by CUDA threads must equal the host evaluation. Runs on
// the GPU machine only (label "gpu").
#include <cuda_runtime.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <doctest/doctest.h>

#include "control/cost.h"
#include "learning/lwpr_flat_export.h"
#include "models/analytic_model.h"
#include "models/lwpr_model.h"
#include "tests/gpu/small_lwpr.h"

namespace pi2rh {
namespace {

constexpr int kN = 4096;
// next state, cost, LWPR mean[3] and var[3], then the learned model's sampled step (the plain
// kernel's sub-rollout step, LwprModelT::step with noise) under the mixture and the confidence
// sigma^2
constexpr int kNoisy = kStateDim + 1 + 6;
constexpr int kOut = kNoisy + 2 * kStateDim;

struct Sample {
  float x[kStateDim];
  float u[kControlDim];
};

// Every output of one sample, computed the same way on both sides.
PI2RH_HD void evaluate(const AnalyticModel& m, const CostParams& c, const Arena& a,
                       const LwprFlatQuad4& f, const LwprModel4& lm, const Sample& s,
                       float* out) {
  float x[kStateDim];
  for (int i = 0; i < kStateDim; ++i) x[i] = s.x[i];
  float u[kControlDim] = {s.u[0], s.u[1], s.u[2], s.u[3]};
  clamp_control(m.p, u);
  m.step(x, u, 0.02f, nullptr);
  for (int i = 0; i < kStateDim; ++i) out[i] = x[i];
  const float goal[3] = {1.6f, -1.2f, 1.0f};
  int crashed = 0;
  out[kStateDim] = state_cost(c, a, x, goal, &crashed);
  const float in[4] = {s.x[kRoll], s.x[kPitch], s.x[kYaw], u[kThrust]};
  lwpr_flat_predict(f, in, &out[kStateDim + 1], &out[kStateDim + 4]);
  const float g[3] = {0.7f, -1.1f, 0.4f};
  for (int v = 0; v < 2; ++v) {
    LwprModel4 l = lm;
    l.variance = v == 0 ? LwprVariance::kMixture : LwprVariance::kConfidence;
    float xs[kStateDim];
    for (int i = 0; i < kStateDim; ++i) xs[i] = s.x[i];
    l.step(xs, u, 0.02f, g);
    for (int i = 0; i < kStateDim; ++i) out[kNoisy + v * kStateDim + i] = xs[i];
  }
}

__global__ void evaluate_kernel(AnalyticModel m, CostParams c, Arena a, const LwprFlatQuad4* f,
                                LwprModel4 lm, const Sample* s, float* out, int n) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k < n) evaluate(m, c, a, *f, lm, s[k], out + static_cast<size_t>(k) * kOut);
}

#define CUDA_OK(x) REQUIRE((x) == cudaSuccess)

TEST_CASE("GPU and CPU agree on model step, cost and LWPR prediction") {
  int devices = 0;
  REQUIRE_MESSAGE(cudaGetDeviceCount(&devices) == cudaSuccess, "no CUDA device");
  REQUIRE(devices > 0);

  // A small learned model of the analytic accelerations (exact targets).
  auto flat = gpu_test::train_small_flat(0.2f, 0.4f, 0.f);
  AnalyticModel model;
  std::mt19937_64 rng(5);
  rng.discard(5000 * 4);  // the draws of the training: the samples below as they always were
  std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(0.2f, 0.4f), pos(-2.f, 2.f),
      vel(-1.5f, 1.5f);
  Arena arena;
  arena.n_obstacles = 3;
  const float ox[3] = {0.36f, 0.36f, 1.61f}, oy[3] = {-1.92f, -0.48f, 0.23f};
  for (int i = 0; i < 3; ++i) {
    arena.obs_x_m[i] = ox[i];
    arena.obs_y_m[i] = oy[i];
    arena.obs_radius_m[i] = 0.1f;
  }
  const CostParams cost;
  std::vector<Sample> samples(kN);
  for (Sample& s : samples) {
    for (int i = 0; i < 3; ++i) s.x[kPx + i] = pos(rng);
    s.x[kPz] = std::abs(s.x[kPz]);
    for (int i = 0; i < 3; ++i) s.x[kVx + i] = vel(rng);
    for (int i = 0; i < 3; ++i) s.x[kRoll + i] = ang(rng);
    for (int i = 0; i < 3; ++i) s.x[kRateP + i] = 3.f * ang(rng);
    for (int i = 0; i < 3; ++i) s.u[i] = 10.f * ang(rng);  // some beyond the limits: clamped
    s.u[kThrust] = thr(rng);
  }
  std::vector<float> host(static_cast<size_t>(kN) * kOut), dev(host.size());
  LwprModel4 learned;  // the paper's inputs (phi, theta, psi, F)
  learned.flat = flat.get();
  for (int k = 0; k < kN; ++k)
    evaluate(model, cost, arena, *flat, learned, samples[k],
             &host[static_cast<size_t>(k) * kOut]);

  LwprFlatQuad4* d_flat = nullptr;
  Sample* d_s = nullptr;
  float* d_out = nullptr;
  CUDA_OK(cudaMalloc(&d_flat, sizeof(LwprFlatQuad4)));
  CUDA_OK(cudaMalloc(&d_s, sizeof(Sample) * kN));
  CUDA_OK(cudaMalloc(&d_out, sizeof(float) * dev.size()));
  CUDA_OK(cudaMemcpy(d_flat, flat.get(), sizeof(LwprFlatQuad4), cudaMemcpyHostToDevice));
  CUDA_OK(cudaMemcpy(d_s, samples.data(), sizeof(Sample) * kN, cudaMemcpyHostToDevice));
  learned.flat = d_flat;
  evaluate_kernel<<<(kN + 127) / 128, 128>>>(model, cost, arena, d_flat, learned, d_s, d_out, kN);
  CUDA_OK(cudaGetLastError());
  CUDA_OK(cudaMemcpy(dev.data(), d_out, sizeof(float) * dev.size(), cudaMemcpyDeviceToHost));
  cudaFree(d_flat);
  cudaFree(d_s);
  cudaFree(d_out);

  // Same polynomials on both sides for the model and cost; LWPR uses the fused loop and CUDA's
  // expf on the device, the blocked loop and a polynomial exp on the host, and fma contraction
  // differs: allow a few float ulps, relative, with an absolute floor for values near zero.
  double worst[4] = {0, 0, 0, 0};
  for (int k = 0; k < kN; ++k) {
    for (int j = 0; j < kOut; ++j) {
      const double h = host[static_cast<size_t>(k) * kOut + j],
                   d = dev[static_cast<size_t>(k) * kOut + j];
      const double e = std::abs(h - d) / std::max(1.0, std::abs(h));
      const int group = j < kStateDim ? 0 : (j == kStateDim ? 1 : (j < kNoisy ? 2 : 3));
      worst[group] = std::max(worst[group], e);
    }
  }
  MESSAGE("worst relative difference: state " << worst[0] << ", cost " << worst[1] << ", LWPR "
                                              << worst[2] << ", learned sampled step "
                                              << worst[3]);
  CHECK(worst[0] < 1e-5);
  CHECK(worst[1] < 1e-5);
  CHECK(worst[2] < 1e-4);
  CHECK(worst[3] < 1e-5);  // the plain kernel's sub-rollout step (tests/gpu/cuda_subrollout_test.cc)
}

}  // namespace
}  // namespace pi2rh
