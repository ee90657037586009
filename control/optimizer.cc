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
constexpr int kMaxRollouts = 1'000'000, kMaxIterations = kMaxOptimizerIterations,
              kMaxThreads = 256;
// Sub-rollout noise is counter-based (control/subrollout.h): sub-rollout step i = (k M + m) T + t
// hashes the counters 4 i .. 4 i + 3, which must stay below 2^32 to be distinct.
constexpr double kMaxSubrolloutSteps = 1073741824.0;  // 2^30

}  // namespace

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
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

float compute_weights(const float* costs, int n, float lambda, float* weights) noexcept {
  float s_min = INFINITY;
  for (int k = 0; k < n; ++k)
    s_min = std::isfinite(costs[k]) && costs[k] < s_min ? costs[k] : s_min;
  const float inv_lambda = 1.0f / lambda;
  if (!std::isfinite(s_min) || !(lambda > 0.f) || !std::isfinite(inv_lambda)) {
    for (int k = 0; k < n; ++k) weights[k] = 0.f;
    return 0.f;
  }
  double sum = 0.0;
  for (int k = 0; k < n; ++k) {
    // Finite costs give a finite argument <= 0 (inv_lambda finite): fast_exp saturates, never NaN.
    const float w = std::isfinite(costs[k]) ? fast_exp(-(costs[k] - s_min) * inv_lambda) : 0.f;
    weights[k] = w;
    sum += w;
  }
  // The best rollout has w = 1, so sum >= 1 here.
  const float inv_sum = static_cast<float>(1.0 / sum);
  double sum_sq = 0.0;
  for (int k = 0; k < n; ++k) {
    weights[k] *= inv_sum;
    sum_sq += static_cast<double>(weights[k]) * weights[k];
  }
  return static_cast<float>(1.0 / sum_sq);
}

}  // namespace pi2rh
