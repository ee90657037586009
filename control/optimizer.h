// The optimizer interface every backend implements (CPU now, CUDA later) and every shell calls
// (lockstep runner, real-time planner thread): hand over a stamped state estimate and the current
// goal, get back a stamped plan. plan() is noexcept, allocation-free and returns a Status; a
// backend is built and sized by a factory (which may allocate and fail) before the loop.
#pragma once

#include <cstdint>
#include <string>

#include "control/task.h"
#include "core/status.h"
#include "core/types.h"

namespace pi2rh {

struct OptimizerConfig {
  int rollouts = 1000;  // K (the paper: 1000 with the analytic model)
  int horizon = 50;     // T steps (the paper: 50 steps = 1 s)
  float dt_s = 0.02f;   // rollout step (the paper: 50 Hz explicit Euler)
  int iterations = 2;   // per plan() call (the paper's Table 2: 2 for the analytic model)
  float lambda = 1.0f;  // temperature, in units of the summed rollout cost S
  // Exploration noise std per control channel: roll, pitch, yaw rate (rad/s), thrust (N).
  float noise_std[kControlDim] = {1.0f, 1.0f, 0.5f, 0.05f};
  // Each sampled perturbation is held for this many steps (piecewise-constant noise): white noise
  // on body rates at 50 Hz averages out before it moves the vehicle, so held noise explores more.
  int noise_hold_steps = 5;
  int threads = 2;  // CPU worker threads, caller included
  std::uint64_t seed = 1;
  std::string validate() const;
};

struct OptimizerStats {
  std::uint64_t plans = 0;
  float min_cost = 0.f;  // best rollout's S in the last iteration
  float mean_cost = 0.f;
  float effective_samples = 0.f;  // 1 / sum w^2 in the last iteration
  int shift_steps = 0;            // warm-start shift applied at the last plan()
};

class Optimizer {
 public:
  virtual ~Optimizer() = default;
  // Forget the warm start: the next plan starts from hover.
  virtual void reset() noexcept = 0;
  // Plan from state (measured_ns = the instant it describes). out->value.t0_ns = measured_ns,
  // out->measured_ns = measured_ns; produced_ns is left for the caller (cores have no clock).
  [[nodiscard]] virtual Status plan(const Stamped<State>& state, const Goal& goal,
                                    Stamped<Plan>* out) noexcept = 0;
  virtual const OptimizerStats& stats() const noexcept = 0;
  virtual const char* backend_name() const noexcept = 0;
};

// Importance weights of PI^2: w_k = exp(-(S_k - S_min) / lambda), normalized to sum 1 (sum in
// double). Returns 1 / sum w^2 (effective sample count). Pure; used by every backend's host side.
float compute_weights(const float* costs, int n, float lambda, float* weights) noexcept;

}  // namespace pi2rh
