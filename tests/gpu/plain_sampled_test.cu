// The plain kernel's sampled sub-rollouts (gpu/cuda_kernels.cuh sampled_kernel) against the host
// evaluation of the same per-thread functions (gpu/plain_rollout.h), one phase at a time: phase 1
// (plain_sub_rollout, one thread per sub-rollout) in a kernel of its own, then the whole
// sampled_kernel (phase 1, the block's barrier, plain_sub_finish). When the optimizer-level
// comparison (tests/gpu/cuda_subrollout_test.cc) fails, this says which part of the kernel is at
// fault. Runs on the GPU machine only (label "gpu").
#include <cuda_runtime.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include <doctest/doctest.h>

#include "control/noise.h"
#include "control/optimizer.h"
#include "gpu/cuda_kernels.cuh"
#include "models/lwpr_model.h"
#include "tests/gpu/small_lwpr.h"

namespace pi2rh {
namespace {

#define CUDA_OK(x) REQUIRE((x) == cudaSuccess)

__global__ void phase1_kernel(LwprModel4 model, NavigationCost cost, cuda::RolloutArgs a, int p,
                              cuda::DevBlock* blk, float* eps, float* out, int n) {
  const int g = blockIdx.x * blockDim.x + threadIdx.x;
  if (g >= n) return;
  cuda::plan_cost(&cost, blk);
  out[g] = cuda::plain_sub_rollout(model, cost, a, p, blk, 0, g, eps, nullptr);
}

__global__ void normals_kernel(std::uint32_t sub, int k_n, int m_n, int t_n, float* out) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;  // (k m_n + m) t_n + t
  if (i >= k_n * m_n * t_n) return;
  const int t = i % t_n, m = (i / t_n) % m_n, k = i / (t_n * m_n);
  subrollout_normals(sub, k, m, t, m_n, t_n, &out[static_cast<size_t>(i) * 3]);
}

struct Diff {
  double worst = 0;
  int mismatches = 0;  // beyond 1e-4 relative
  int inexact = 0;     // not bit-identical
};

Diff compare(const char* what, const std::vector<float>& host, const std::vector<float>& dev,
             int stride_print) {
  Diff d;
  int printed = 0;
  for (size_t i = 0; i < host.size(); ++i) {
    const double h = host[i], g = dev[i];
    d.inexact += host[i] != dev[i];
    const double e = std::abs(h - g) / std::max(1e-30, std::abs(h));
    d.worst = std::max(d.worst, std::isfinite(e) ? e : 1e30);
    if (!(e <= 1e-4)) {
      ++d.mismatches;
      if (printed++ < 6)
        MESSAGE(what << " [" << i << "] (rollout " << i / static_cast<size_t>(stride_print)
                     << ", lane " << i % static_cast<size_t>(stride_print) << "): host " << h
                     << ", device " << g);
    }
  }
  MESSAGE(what << ": worst relative difference " << d.worst << ", beyond 1e-4: " << d.mismatches
               << ", not bit-identical: " << d.inexact << " of " << host.size());
  return d;
}

void check_plain_sampled(const LwprFlatQuad4& flat, const LwprFlatQuad4* d_flat, int m,
                         LwprVariance variance) {
  CAPTURE(m);
  const int k_n = 1000, t_n = 50;
  int p = 1;
  while (p < m) p *= 2;  // the lanes per rollout, as the optimizer sizes them
  OptimizerConfig cfg;
  cfg.rollouts = k_n;
  cfg.horizon = t_n;
  cfg.subrollouts = m;
  LwprModel4 model;
  model.flat = &flat;
  model.variance = variance;
  Arena arena;
  arena.n_obstacles = 3;
  const float ox[3] = {0.36f, 0.36f, 1.61f}, oy[3] = {-1.92f, -0.48f, 0.23f};
  for (int i = 0; i < 3; ++i) {
    arena.obs_x_m[i] = ox[i];
    arena.obs_y_m[i] = oy[i];
    arena.obs_radius_m[i] = 0.1f;
  }
  CostParams cp;
  cp.control_cost_scale = 0.5f;
  const NavigationCost cost{cp, arena, Goal{}};

  cuda::DevBlock blk{};
  blk.x0[kPx] = -1.f;
  blk.x0[kPy] = -1.f;
  blk.x0[kPz] = 1.f;
  blk.x0[kVx] = 0.5f;
  blk.x0[kVy] = 0.3f;
  blk.x0[kRoll] = 0.05f;
  blk.x0[kPitch] = -0.04f;
  blk.x0[kRateP] = 0.2f;
  const float goal[3] = {1.5f, 1.0f, 1.2f};
  for (int i = 0; i < 3; ++i) blk.goal[i] = goal[i];
  stall_exploration(cfg, model.params(), false, blk.sd, blk.inv_var, &blk.terminal_scale);
  blk.stream[0] = noise_stream(21, 0);
  for (int t = 0; t < kMaxHorizon; ++t) blk.nominal[t][kThrust] = model.params().hover_thrust_n();
  cuda::RolloutArgs a{};
  a.k = k_n;
  a.t_n = t_n;
  a.hold = cfg.noise_hold_steps;
  a.m_n = m;
  a.dt = cfg.dt_s;
  a.hover[kThrust] = model.params().hover_thrust_n();
  a.lam_ctrl = cfg.lambda * cost.control_cost_scale();

  // Host: phase 1 per sub-rollout, then each block's phase 2 over its threads.
  const int n = k_n * p, bd = cuda::kRolloutBlock, blocks = (n + bd - 1) / bd;
  const size_t eps_n = static_cast<size_t>(t_n) * kControlDim * static_cast<size_t>(k_n);
  std::vector<float> eps_h(eps_n), sub_h(static_cast<size_t>(n)), cost_h(static_cast<size_t>(k_n));
  NavigationCost hc = cost;
  cuda::plan_cost(&hc, &blk);
  for (int g = 0; g < n; ++g)
    sub_h[static_cast<size_t>(g)] =
        cuda::plain_sub_rollout(model, hc, a, p, &blk, 0, g, eps_h.data(), nullptr);
  for (int b = 0; b < blocks; ++b)
    for (int tid = 0; tid < bd; ++tid) {
      if (b * bd + tid >= n) break;
      cuda::plain_sub_finish(a, p, b, bd, tid, &sub_h[static_cast<size_t>(b * bd)], nullptr,
                             cost_h.data(), nullptr);
    }

  // Device.
  model.flat = d_flat;
  cuda::DevBlock* d_blk = nullptr;
  float *d_eps = nullptr, *d_sub = nullptr, *d_cost = nullptr;
  CUDA_OK(cudaMalloc(&d_blk, sizeof(blk)));
  CUDA_OK(cudaMalloc(&d_eps, eps_n * sizeof(float)));
  CUDA_OK(cudaMalloc(&d_sub, static_cast<size_t>(n) * sizeof(float)));
  CUDA_OK(cudaMalloc(&d_cost, static_cast<size_t>(k_n) * sizeof(float)));
  CUDA_OK(cudaMemcpy(d_blk, &blk, sizeof(blk), cudaMemcpyHostToDevice));
  phase1_kernel<<<blocks, bd>>>(model, cost, a, p, d_blk, d_eps, d_sub, n);
  CUDA_OK(cudaGetLastError());
  CUDA_OK(cudaDeviceSynchronize());
  std::vector<float> sub_d(sub_h.size()), eps_d(eps_n), cost_d(cost_h.size());
  CUDA_OK(cudaMemcpy(sub_d.data(), d_sub, sub_d.size() * sizeof(float), cudaMemcpyDeviceToHost));
  CUDA_OK(cudaMemcpy(eps_d.data(), d_eps, eps_n * sizeof(float), cudaMemcpyDeviceToHost));
  CUDA_OK(cudaMemset(d_eps, 0, eps_n * sizeof(float)));
  cuda::sampled_kernel<LwprModel4><<<blocks, bd>>>(model, cost, a, p, 0, d_blk, d_eps, d_cost,
                                                   nullptr, nullptr);
  CUDA_OK(cudaGetLastError());
  CUDA_OK(cudaDeviceSynchronize());
  CUDA_OK(cudaMemcpy(cost_d.data(), d_cost, cost_d.size() * sizeof(float), cudaMemcpyDeviceToHost));
  std::vector<float> eps_d2(eps_n);
  CUDA_OK(cudaMemcpy(eps_d2.data(), d_eps, eps_n * sizeof(float), cudaMemcpyDeviceToHost));
  cudaFree(d_blk);
  cudaFree(d_eps);
  cudaFree(d_sub);
  cudaFree(d_cost);

  const Diff eps1 = compare("phase 1 perturbations", eps_h, eps_d, k_n);
  const Diff sub = compare("phase 1 sub-rollout costs", sub_h, sub_d, p);
  const Diff full = compare("sampled_kernel rollout costs", cost_h, cost_d, 1);
  const Diff eps2 = compare("sampled_kernel perturbations", eps_h, eps_d2, k_n);
  CHECK(eps1.mismatches == 0);
  CHECK(sub.mismatches == 0);
  CHECK(full.mismatches == 0);
  CHECK(eps2.mismatches == 0);
}

TEST_CASE("sub-rollout normals: the device draws the host's, bit for bit") {
  int devices = 0;
  REQUIRE_MESSAGE(cudaGetDeviceCount(&devices) == cudaSuccess, "no CUDA device");
  const int k_n = 64, m_n = 5, t_n = 50, n = k_n * m_n * t_n;
  const std::uint32_t sub = subrollout_stream(noise_stream(21, 3));
  std::vector<float> host(static_cast<size_t>(n) * 3), dev(host.size());
  for (int k = 0; k < k_n; ++k)
    for (int m = 0; m < m_n; ++m)
      for (int t = 0; t < t_n; ++t)
        subrollout_normals(sub, k, m, t, m_n, t_n,
                           &host[static_cast<size_t>((k * m_n + m) * t_n + t) * 3]);
  float* d = nullptr;
  CUDA_OK(cudaMalloc(&d, host.size() * sizeof(float)));
  normals_kernel<<<(n + 127) / 128, 128>>>(sub, k_n, m_n, t_n, d);
  CUDA_OK(cudaGetLastError());
  CUDA_OK(cudaMemcpy(dev.data(), d, dev.size() * sizeof(float), cudaMemcpyDeviceToHost));
  cudaFree(d);
  int differ = 0;
  for (size_t i = 0; i < host.size(); ++i) differ += host[i] != dev[i];
  MESSAGE("normals differing: " << differ << " of " << host.size());
  CHECK(differ == 0);
}

TEST_CASE("the plain sampled kernel's phases on the device equal their host evaluation") {
  int devices = 0;
  REQUIRE_MESSAGE(cudaGetDeviceCount(&devices) == cudaSuccess, "no CUDA device");
  REQUIRE(devices > 0);
  // Noisy targets, so that the receptive fields carry a predictive variance to sample.
  const auto flat = gpu_test::train_small_flat(0.15f, 0.45f, 0.2f);
  LwprFlatQuad4* d_flat = nullptr;
  CUDA_OK(cudaMalloc(&d_flat, sizeof(LwprFlatQuad4)));
  CUDA_OK(cudaMemcpy(d_flat, flat.get(), sizeof(LwprFlatQuad4), cudaMemcpyHostToDevice));
  for (int m : {1, 4, 5, 32}) check_plain_sampled(*flat, d_flat, m, LwprVariance::kMixture);
  check_plain_sampled(*flat, d_flat, 4, LwprVariance::kConfidence);
  cudaFree(d_flat);
}

}  // namespace
}  // namespace pi2rh
