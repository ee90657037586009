#include "control/optimizer.h"

#include <cmath>
#include <sstream>

#include "core/fast_math.h"

namespace pi2rh {

std::string OptimizerConfig::validate() const {
  std::ostringstream e;
  if (rollouts < 1 || rollouts > 1'000'000)
    e << "rollouts must be in [1, 1000000] (got " << rollouts << "); ";
  if (horizon < 1 || horizon > kMaxHorizon)
    e << "horizon must be in [1, " << kMaxHorizon << "] (got " << horizon << "); ";
  if (!(dt_s > 0.f && dt_s <= 1.f)) e << "dt_s must be in (0, 1] (got " << dt_s << "); ";
  if (iterations < 1 || iterations > 100)
    e << "iterations must be in [1, 100] (got " << iterations << "); ";
  if (!(lambda > 0.f) || !std::isfinite(lambda)) e << "lambda must be > 0 (got " << lambda << "); ";
  for (int c = 0; c < kControlDim; ++c) {
    if (!(noise_std[c] >= 0.f) || !std::isfinite(noise_std[c]))
      e << "noise_std[" << c << "] must be >= 0; ";
  }
  if (noise_hold_steps < 1 || noise_hold_steps > horizon)
    e << "noise_hold_steps must be in [1, horizon] (got " << noise_hold_steps << "); ";
  if (threads < 1 || threads > 256) e << "threads must be in [1, 256] (got " << threads << "); ";
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

float compute_weights(const float* costs, int n, float lambda, float* weights) noexcept {
  float s_min = costs[0];
  for (int k = 1; k < n; ++k) s_min = costs[k] < s_min ? costs[k] : s_min;
  const float inv_lambda = 1.0f / lambda;
  double sum = 0.0;
  for (int k = 0; k < n; ++k) {
    const float w = fast_exp(-(costs[k] - s_min) * inv_lambda);
    weights[k] = w;
    sum += w;
  }
  // The best rollout has w = 1, so sum >= 1 whenever costs are finite.
  const float inv_sum = static_cast<float>(1.0 / sum);
  double sum_sq = 0.0;
  for (int k = 0; k < n; ++k) {
    weights[k] *= inv_sum;
    sum_sq += static_cast<double>(weights[k]) * weights[k];
  }
  return static_cast<float>(1.0 / sum_sq);
}

}  // namespace pi2rh
