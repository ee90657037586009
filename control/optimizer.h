// The optimizer interface every backend implements (CPU now, CUDA later) and every shell calls
// (lockstep runner, real-time planner thread): hand over a stamped state estimate and the current
// goal, get back a stamped plan. plan() is noexcept, allocation-free and returns a Status; a
// backend is built and sized by a factory (which may allocate and fail) before the loop.
#pragma once

#include <cstdint>
#include <string>

#include "control/pi2_weighting.h"
#include "control/task.h"
#include "control/worker_thread_init.h"
#include "core/status.h"
#include "core/types.h"
#include "models/quad_params.h"

namespace pi2rh {

// Where the rollouts run: the CPU worker pool (control/cpu_optimizer.h) or a CUDA GPU
// (gpu/cuda_optimizer.h; needs a build with nvcc and a usable device at start-up).
enum class Backend : int { kCpu = 0, kCuda };
constexpr const char* to_string(Backend b) { return b == Backend::kCuda ? "cuda" : "cpu"; }
// "cpu" | "cuda"; false (and *out untouched) for anything else.
bool parse_backend(const std::string& name, Backend* out);

// The sigma^2 of a learned model's accelerations that sampled sub-rollouts draw from (models/
// lwpr_accel.h): kMean draws nothing (the mean model); kMixture is the paper's Eq. 1 mixture
// variance, sum_k (w_k / sum w) ((y_k - y)^2 + s2_k), which stays bounded away from the data;
// kConfidence is LWPR's confidence bound squared, the same sum over (sum w)^2, which grows as the
// receptive fields' support thins out (capped at the no-support variance). kAuto: kMean when
// subrollouts == 1 (the LWPR mean model, as before sub-rollouts existed), kMixture when > 1.
enum class SubrolloutVariance : int { kAuto = 0, kMean, kMixture, kConfidence };
const char* to_string(SubrolloutVariance v);
// "auto" | "mean" | "mixture" | "confidence"; false (and *out untouched) for anything else.
bool parse_variance(const std::string& name, SubrolloutVariance* out);

// Which CUDA rollout kernel runs (gpu/cuda_optimizer.h; ignored by the CPU backend): kFast, the
// factored kernel (parallel over steps within a rollout; analytic and LWPR models without velocity
// inputs), kPlain, one thread per sub-rollout (every model), kAuto: kFast where it applies. Both
// compute the CPU backend's function bit for bit.
enum class CudaKernel : int { kAuto = 0, kPlain, kFast };
const char* to_string(CudaKernel k);
bool parse_cuda_kernel(const std::string& name, CudaKernel* out);

// Most iterations per plan() call (validate()): the GPU backend keeps one noise stream each.
inline constexpr int kMaxOptimizerIterations = 100;

// Most sub-rollouts per rollout: the CUDA backend keeps a rollout's sub-rollouts inside one block
// and their cost mean is a fixed tree over at most 32 values; the paper's largest M is 32.
inline constexpr int kMaxSubrollouts = 32;

struct OptimizerConfig {
  Backend backend = Backend::kCpu;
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
  // Run by each CPU worker thread on itself when it starts (priority, affinity, stack prefault
  // from the real-time shell); none by default. Not a tuning value: files and flags never set it.
  WorkerThreadInit worker_init{};
  std::uint64_t seed = 1;
  // kTotal: one weight per rollout from its total cost (MPPI's form); kPerStep: the paper's Eq. 2,
  // step i's perturbation weighed by the cost-to-go from step i (control/pi2_weighting.h). The
  // paper's controller files say per_step; the default stays total (MPPI's form). Every backend
  // and rollout path takes both, the terminal cost and the stall exploration below.
  Weighting weighting = Weighting::kTotal;
  // Terminal cost-to-go: terminal_weight (cost per metre) times the geodesic distance around the
  // poles from a rollout's last state to the active waypoint (control/distance_field.h), on a grid
  // of terminal_grid_m with the poles grown by the vehicle radius plus terminal_clearance_m.
  // 0: the paper's terminal cost 0.
  float terminal_weight = 0.f;
  float terminal_grid_m = 0.05f;
  float terminal_clearance_m = 0.05f;
  // Where progress stalls: once the vehicle has come no closer than stall_progress_m to its best
  // distance to the goal for stall_time_s (state stamps), the noise std is multiplied by
  // stall_noise_scale (capped at each channel's command range: more exploration) and the
  // terminal cost by stall_terminal_scale (a stronger pull around the poles) until it does; a new
  // goal starts afresh. stall_time_s 0: off.
  float stall_time_s = 0.f;
  float stall_progress_m = 0.1f;
  float stall_noise_scale = 2.f;
  float stall_terminal_scale = 1.f;
  // Sub-rollouts (the paper's §3.2; control/subrollout.h): the M sub-rollouts of a rollout fly its
  // sampled control sequence, each drawing its own accelerations from N(mean, sigma^2) of the
  // learned model at every step; the rollout's cost is the mean of theirs. Deterministic models
  // (the analytic one) take M = 1 and no sampling only (the optimizer factories say so).
  int subrollouts = 1;  // M
  SubrolloutVariance variance = SubrolloutVariance::kAuto;
  // The variance actually drawn from (kAuto resolved by subrollouts).
  SubrolloutVariance effective_variance() const {
    if (variance != SubrolloutVariance::kAuto) return variance;
    return subrollouts > 1 ? SubrolloutVariance::kMixture : SubrolloutVariance::kMean;
  }
  // Whether sub-rollouts draw model noise (any M with mixture or confidence, M = 1 included).
  bool samples_model() const { return effective_variance() != SubrolloutVariance::kMean; }
  CudaKernel cuda_kernel = CudaKernel::kAuto;
  // Rollouts per block of the fast CUDA kernel; 0: chosen from K, M and the device's occupancy
  // (gpu/PERF.md). A tuning knob for `pi2rh bench`; results do not depend on it.
  int cuda_rollouts_per_block = 0;
  // Empty when every value lies in its physical range (the ranges and their reasons are in
  // optimizer.cc), else one message naming each bad key and its range. The noise bounds are the
  // vehicle's command limits: the Crazyflie 2.1 defaults (models/quad_params.h) unless given.
  std::string validate() const;
  std::string validate(const QuadParams& vehicle) const;
};

// The exploration of one plan() (OptimizerConfig::stall_time_s): while stalled, the noise std
// noise_std x stall_noise_scale capped at each channel's command range and the terminal cost's
// factor stall_terminal_scale; else noise_std and 1. inv_var[c] = 1 / sd[c]^2 (0 where sd[c] is
// 0), the control-cost term's factor. Shared by the CPU and CUDA backends, so both sample alike.
inline void stall_exploration(const OptimizerConfig& cfg, const QuadParams& qp, bool stalled,
                              float sd[kControlDim], float inv_var[kControlDim],
                              float* terminal_scale) noexcept {
  const float limit[kControlDim] = {qp.max_rate_rp_rad_s, qp.max_rate_rp_rad_s,
                                    qp.max_rate_yaw_rad_s, qp.max_thrust_n()};
  for (int c = 0; c < kControlDim; ++c) {
    const float s = cfg.noise_std[c] * cfg.stall_noise_scale;
    sd[c] = stalled ? (s < limit[c] ? s : limit[c]) : cfg.noise_std[c];
    inv_var[c] = sd[c] > 0.f ? 1.f / (sd[c] * sd[c]) : 0.f;
  }
  *terminal_scale = stalled ? cfg.stall_terminal_scale : 1.f;
}

struct OptimizerStats {
  std::uint64_t plans = 0;          // successful plan() calls
  std::uint64_t failed_plans = 0;   // plan() calls that returned kNonFinite after sampling
  float min_cost = 0.f;             // best finite S in the last iteration (inf if none)
  float mean_cost = 0.f;            // mean of the finite S (NaN if none)
  float effective_samples = 0.f;    // 1 / sum w^2 in the last iteration
  int shift_steps = 0;              // warm-start shift applied at the last plan()
  std::uint64_t device_errors = 0;  // plan() calls that returned kDeviceError (GPU backends)
};

class Optimizer {
 public:
  virtual ~Optimizer() = default;
  // Forget the warm start: the next plan starts from hover.
  virtual void reset() noexcept = 0;
  // Plan from state (measured_ns = the instant it describes). out->value.t0_ns = measured_ns,
  // out->measured_ns = measured_ns; produced_ns is left for the caller (cores have no clock).
  // kOk only for a finite plan; on any other status *out is left untouched. kNonFinite: a
  // non-finite state (the warm start is kept), or no rollout with a finite cost or a non-finite
  // plan (the warm start is reset to hover, so no NaN survives into the next call).
  // kDeviceError (GPU backends): a CUDA call failed; the warm start is reset to hover and the
  // optimizer stays usable (a later plan() retries; a sticky device fault keeps failing the same
  // way), so the caller can fall back to the CPU backend or hover.
  [[nodiscard]] virtual Status plan(const Stamped<State>& state, const Goal& goal,
                                    Stamped<Plan>* out) noexcept = 0;
  virtual const OptimizerStats& stats() const noexcept = 0;
  virtual const char* backend_name() const noexcept = 0;
};

// "per_step" | "total"; false (and *out untouched) for anything else.
bool parse_weighting(const std::string& name, Weighting* out);

// Importance weights of PI^2: w_k = exp(-(S_k - S_min) / lambda), normalized to sum 1 (sum in
// double), S_min the least finite cost. A non-finite S_k (NaN or inf) gets weight exactly 0.
// Returns 1 / sum w^2 (the effective sample count, >= 1), or 0 with every weight 0 when no cost
// is finite or lambda is not a positive float whose reciprocal is finite: the caller must not
// apply an update then. Pure; pi2_normalized_weights (control/pi2_weighting.h) under its old name.
float compute_weights(const float* costs, int n, float lambda, float* weights) noexcept;

}  // namespace pi2rh
