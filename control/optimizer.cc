#include "control/optimizer.h"

#include <cfloat>
#include <cmath>
#include <sstream>

#include "core/fast_math.h"

namespace pi2rh {
namespace {

// The ranges validate() enforces, each with the reason it is the physical one.
//
// dt_s: rollouts integrate the rate loop r' = 25 (r_des - r) (the paper, QuadParams::
// rate_gain_per_s) by explicit Euler, whose per-step factor 1 - 25 dt is stable only for
// dt < 2/25 = 0.08 s; at most 0.05 s keeps it >= -0.25 (an error shrinks 4x a step instead of
// ringing near the stability edge). At least 1 ms: the longest horizon (kMaxHorizon = 128 steps)
// must span more than the rate loop's few time constants (1/25 s each) to plan anything.
constexpr float kMinDtS = 1e-3f, kMaxDtS = 0.05f;
// lambda, in units of the summed cost S: at least 1e-6, so 1/lambda <= 1e6 and
// (S_k - S_min)/lambda stays finite for any cost spread below FLT_MAX/1e6; smaller values weight
// by float rounding of S (ulp ~6e-8 S) and, below ~2.9e-39, make 1/lambda inf and every weight
// NaN. At most 1e6: above it exp(-dS/lambda) rounds to 1 for every cost spread dS < 0.06, and the
// update degenerates into an unweighted average of the noise.
constexpr float kMinLambda = 1e-6f, kMaxLambda = 1e6f;
// rollouts: 1e6 x 50 steps x 4 channels of float perturbations is 800 MB, the most a ground
// station holds. iterations: 100 iterations of the smallest problem already exceed a 20 ms
// control period. threads: far above any ground station's core count.
constexpr int kMaxRollouts = 1'000'000, kMaxIterations = kMaxOptimizerIterations, kMaxThreads = 256;
// Sub-rollout noise is counter-based (control/subrollout.h): sub-rollout step i = (k M + m) T + t
// hashes the counters 4 i .. 4 i + 3, which must stay below 2^32 to be distinct.
constexpr double kMaxSubrolloutSteps = 1073741824.0;  // 2^30
// terminal_weight, per metre of geodesic distance: 1e4 x an arena's 100 m stays far below float
// overflow and leaves the weights' exp() meaningful at lambda >= 1e-6 (as the task's cost weights).
constexpr float kMaxTerminalWeight = 1e4f;
// terminal_grid_m: below 5 mm the field's 16 MB node limit is hit by a 10 m arena already; above
// 0.5 m a grid cell is wider than the narrowest gap the layouts draw.
constexpr float kMinGridM = 0.005f, kMaxGridM = 0.5f;
// stall_time_s: at most a minute (a trial's whole budget is two); stall_progress_m: at least 1 cm
// (mocap noise is a millimetre), at most 5 m (an arena); stall_noise_scale: at most 10, beyond it
// every draw lands on the command limits.
constexpr float kMaxStallS = 60.f, kMinStallProgressM = 0.01f, kMaxStallProgressM = 5.f,
                kMaxStallScale = 10.f;
// stall_terminal_scale: at most 100, so terminal_weight (<= 1e4) times it stays <= 1e6 per metre,
// the bound every task cost weight keeps (control/task.cc).
constexpr float kMaxStallTerminalScale = 100.f;

}  // namespace

bool parse_weighting(const std::string& name, Weighting* out) {
  if (name == "per_step") {
    *out = Weighting::kPerStep;
  } else if (name == "total") {
    *out = Weighting::kTotal;
  } else {
    return false;
  }
  return true;
}

const char* to_string(SubrolloutVariance v) {
  switch (v) {
    case SubrolloutVariance::kAuto: return "auto";
    case SubrolloutVariance::kMean: return "mean";
    case SubrolloutVariance::kMixture: return "mixture";
    case SubrolloutVariance::kConfidence: return "confidence";
  }
  return "?";
}

bool parse_variance(const std::string& name, SubrolloutVariance* out) {
  for (SubrolloutVariance v : {SubrolloutVariance::kAuto, SubrolloutVariance::kMean,
                               SubrolloutVariance::kMixture, SubrolloutVariance::kConfidence}) {
    if (name == to_string(v)) {
      *out = v;
      return true;
    }
  }
  return false;
}

const char* to_string(CudaKernel k) {
  switch (k) {
    case CudaKernel::kAuto: return "auto";
    case CudaKernel::kPlain: return "plain";
    case CudaKernel::kFast: return "fast";
  }
  return "?";
}

bool parse_cuda_kernel(const std::string& name, CudaKernel* out) {
  for (CudaKernel k : {CudaKernel::kAuto, CudaKernel::kPlain, CudaKernel::kFast}) {
    if (name == to_string(k)) {
      *out = k;
      return true;
    }
  }
  return false;
}

bool parse_backend(const std::string& name, Backend* out) {
  if (name == "cpu") {
    *out = Backend::kCpu;
  } else if (name == "cuda") {
    *out = Backend::kCuda;
  } else {
    return false;
  }
  return true;
}

std::string OptimizerConfig::validate() const { return validate(QuadParams{}); }

std::string OptimizerConfig::validate(const QuadParams& vehicle) const {
  std::ostringstream e;
  if (rollouts < 1 || rollouts > kMaxRollouts)
    e << "rollouts must be in [1, " << kMaxRollouts << "] (got " << rollouts << "); ";
  // Plan holds at most kMaxHorizon controls (core/types.h).
  if (horizon < 1 || horizon > kMaxHorizon)
    e << "horizon must be in [1, " << kMaxHorizon << "] (got " << horizon << "); ";
  if (!(dt_s >= kMinDtS && dt_s <= kMaxDtS))
    e << "dt_s must be in [" << kMinDtS << ", " << kMaxDtS
      << "] s (explicit Euler of the 25/s rate loop diverges above 0.08 s) (got " << dt_s << "); ";
  if (iterations < 1 || iterations > kMaxIterations)
    e << "iterations must be in [1, " << kMaxIterations << "] (got " << iterations << "); ";
  if (!(lambda >= kMinLambda && lambda <= kMaxLambda))
    e << "lambda must be in [" << kMinLambda << ", " << kMaxLambda << "] (got " << lambda << "); ";
  // Noise std: at most the channel's command range. At the limit a third of the draws from a
  // centred nominal already land on the clamp (P(|g| > 1) = 0.32); beyond it the clamped noise
  // turns bang-bang and explores no more.
  const float limit[kControlDim] = {vehicle.max_rate_rp_rad_s, vehicle.max_rate_rp_rad_s,
                                    vehicle.max_rate_yaw_rad_s, vehicle.max_thrust_n()};
  static const char* const kUnit[kControlDim] = {"rad/s", "rad/s", "rad/s", "N"};
  for (int c = 0; c < kControlDim; ++c) {
    if (!(noise_std[c] >= 0.f && noise_std[c] <= limit[c]))
      e << "noise_std[" << c << "] must be in [0, " << limit[c] << "] " << kUnit[c]
        << ", the command range (got " << noise_std[c] << "); ";
  }
  if (noise_hold_steps < 1 || noise_hold_steps > horizon)
    e << "noise_hold_steps must be in [1, horizon] (got " << noise_hold_steps << "); ";
  if (backend != Backend::kCpu && backend != Backend::kCuda)
    e << "backend must be cpu or cuda (got " << static_cast<int>(backend) << "); ";
  if (threads < 1 || threads > kMaxThreads)
    e << "threads must be in [1, " << kMaxThreads << "] (got " << threads << "); ";
  if (weighting != Weighting::kTotal && weighting != Weighting::kPerStep)
    e << "weighting must be per_step or total (got " << static_cast<int>(weighting) << "); ";
  if (!(terminal_weight >= 0.f && terminal_weight <= kMaxTerminalWeight))
    e << "terminal_weight must be in [0, " << kMaxTerminalWeight << "] per m (got "
      << terminal_weight << "); ";
  if (!(terminal_grid_m >= kMinGridM && terminal_grid_m <= kMaxGridM))
    e << "terminal_grid_m must be in [" << kMinGridM << ", " << kMaxGridM << "] m (got "
      << terminal_grid_m << "); ";
  if (!(terminal_clearance_m >= 0.f && terminal_clearance_m <= 1.f))
    e << "terminal_clearance_m must be in [0, 1] m (got " << terminal_clearance_m << "); ";
  if (!(stall_time_s >= 0.f && stall_time_s <= kMaxStallS))
    e << "stall_time_s must be in [0, " << kMaxStallS << "] s (got " << stall_time_s << "); ";
  if (!(stall_progress_m >= kMinStallProgressM && stall_progress_m <= kMaxStallProgressM))
    e << "stall_progress_m must be in [" << kMinStallProgressM << ", " << kMaxStallProgressM
      << "] m (got " << stall_progress_m << "); ";
  if (!(stall_noise_scale >= 1.f && stall_noise_scale <= kMaxStallScale))
    e << "stall_noise_scale must be in [1, " << kMaxStallScale << "] (got " << stall_noise_scale
      << "); ";
  if (!(stall_terminal_scale >= 1.f && stall_terminal_scale <= kMaxStallTerminalScale))
    e << "stall_terminal_scale must be in [1, " << kMaxStallTerminalScale << "] (got "
      << stall_terminal_scale << "); ";
  if (subrollouts < 1 || subrollouts > kMaxSubrollouts) {
    e << "subrollouts must be in [1, " << kMaxSubrollouts << "] (got " << subrollouts << "); ";
  } else if (static_cast<double>(rollouts) * subrollouts * horizon > kMaxSubrolloutSteps) {
    e << "rollouts x subrollouts x horizon must be at most 2^30 (the sub-rollout noise counter) "
         "(got "
      << static_cast<double>(rollouts) * subrollouts * horizon << "); ";
  }
  if (variance != SubrolloutVariance::kAuto && variance != SubrolloutVariance::kMean &&
      variance != SubrolloutVariance::kMixture && variance != SubrolloutVariance::kConfidence)
    e << "variance must be auto, mean, mixture or confidence (got " << static_cast<int>(variance)
      << "); ";
  else if (variance == SubrolloutVariance::kMean && subrollouts > 1)
    e << "variance mean with subrollouts > 1 flies " << subrollouts
      << " identical copies of each rollout: use subrollouts 1, or mixture or confidence; ";
  if (cuda_kernel != CudaKernel::kAuto && cuda_kernel != CudaKernel::kPlain &&
      cuda_kernel != CudaKernel::kFast)
    e << "cuda_kernel must be auto, plain or fast (got " << static_cast<int>(cuda_kernel) << "); ";
  if (cuda_rollouts_per_block < 0 || cuda_rollouts_per_block > 64)
    e << "cuda_rollouts_per_block must be in [0, 64] (0: automatic; got " << cuda_rollouts_per_block
      << "); ";
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

float compute_weights(const float* costs, int n, float lambda, float* weights) noexcept {
  return pi2_normalized_weights(costs, n, lambda, weights);
}

}  // namespace pi2rh
