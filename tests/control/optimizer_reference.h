// Test helpers for the optimizer tests: a 1-D double integrator (per-rollout and tile-stepping
// variants, so both rollout paths of SamplingOptimizer are exercised), a quadratic cost with an
// optional PI^2 control-cost term and an injected NaN, and an independent re-implementation of one
// PI^2 iteration in double built only from the documented contracts (the noise indices of
// control/sampling_optimizer.h, control/noise.h, clamp_control of models/dynamics.h, and the
// weighting of Williams et al. 2014 Alg. 1).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "control/noise.h"
#include "control/optimizer.h"
#include "models/dynamics.h"

namespace pi2rh::test {

// A 1-D double integrator in the quadrotor's state layout: p = x[kPx], v = x[kVx], a = u[kCmdP].
// The other control channels do not act (they only enter the control-cost term).
struct DoubleIntegrator {
  static constexpr int kNoiseDim = 0;
  QuadParams p;
  const QuadParams& params() const { return p; }
  void step(float* x, const float* u, float dt, const float*) const noexcept {
    x[kPx] += dt * x[kVx];
    x[kVx] += dt * u[kCmdP];
  }
};

// The same model with a tile step: SamplingOptimizer then takes its learned-model rollout path.
struct TileDoubleIntegrator : DoubleIntegrator {
  bool is_tile_capable() const { return true; }
  template <int W>
  void step_tile(float (&x)[kStateDim][W], const float (&u)[kControlDim][W],
                 float dt) const noexcept {
    for (int j = 0; j < W; ++j) {
      x[kPx][j] += dt * x[kVx][j];
      x[kVx][j] += dt * u[kCmdP][j];
    }
  }
};

// wp p^2 + qv v^2 + r a^2 per step (after the step); NaN where u[kCmdP] > nan_above.
struct QuadraticCost {
  float wp = 1.f, qv = 0.1f, r = 0.01f;
  float scale = 0.f;  // control_cost_scale
  float nan_above = std::numeric_limits<float>::infinity();
  void set_goal(const Goal&) noexcept {}
  float running(const float* x, const float* u, int*) const {
    if (u[kCmdP] > nan_above) return std::numeric_limits<float>::quiet_NaN();
    return wp * x[kPx] * x[kPx] + qv * x[kVx] * x[kVx] + r * u[kCmdP] * u[kCmdP];
  }
  float control_cost_scale() const { return scale; }
};

// The four standard normals of rollout k at step t in the iteration with noise stream `stream`,
// by the contract in control/sampling_optimizer.h: i = k T + floor(t / hold), (g0, g1) from
// gaussian_pair(stream, 2i), (g2, g3) from gaussian_pair(stream, 2i + 1).
inline void rollout_draws(std::uint32_t stream, int k, int t, int horizon, int hold, float g[4]) {
  const std::uint32_t i = static_cast<std::uint32_t>(k * horizon + t / hold);
  gaussian_pair(stream, 2U * i, &g[0], &g[1]);
  gaussian_pair(stream, 2U * i + 1U, &g[2], &g[3]);
}

// The clamped control of rollout k (float, as flown) and its perturbation u - nom.
inline void rollout_control(const OptimizerConfig& c, std::uint32_t stream, int k, int t,
                            const Control& nom, const QuadParams& p, float u[4], float eps[4]) {
  float g[4];
  rollout_draws(stream, k, t, c.horizon, c.noise_hold_steps, g);
  for (int ch = 0; ch < kControlDim; ++ch)
    u[ch] = k == 0 ? nom[ch] : nom[ch] + c.noise_std[ch] * g[ch];
  clamp_control(p, u);
  for (int ch = 0; ch < kControlDim; ++ch) eps[ch] = u[ch] - nom[ch];
}

// One PI^2 iteration of the double integrator under QuadraticCost, in double.
struct ReferenceIteration {
  std::vector<double> cost;      // S_k (NaN where the cost was NaN)
  std::vector<double> abs_cost;  // sum of |terms| of S_k: the scale of its float rounding
  std::vector<double> step_cost;  // [k][t], the terms of step t of S_k (NaN where u > nan_above)
  std::vector<double> eps;       // [k][t][c], clamped perturbations
  std::vector<double> weight;    // normalized; 0 for NaN rollouts
  std::vector<double> update;    // [t][c] = sum_k w_k eps_t,k
  double& e(int k, int t, int c, int horizon) {
    return eps[(static_cast<size_t>(k) * horizon + t) * kControlDim + c];
  }
  double e(int k, int t, int c, int horizon) const {
    return eps[(static_cast<size_t>(k) * horizon + t) * kControlDim + c];
  }
};

inline ReferenceIteration reference_iteration(const OptimizerConfig& c, std::uint32_t stream,
                                              const Control* nominal, const QuadParams& p,
                                              const QuadraticCost& q, double p0, double v0) {
  const int K = c.rollouts, T = c.horizon;
  ReferenceIteration r;
  r.cost.assign(K, 0.0);
  r.abs_cost.assign(K, 0.0);
  r.eps.assign(static_cast<size_t>(K) * T * kControlDim, 0.0);
  r.step_cost.assign(static_cast<size_t>(K) * T, 0.0);
  const double ref[kControlDim] = {0.0, 0.0, 0.0, p.hover_thrust_n()};  // the control-cost origin
  for (int k = 0; k < K; ++k) {
    double x = p0, v = v0, s = 0.0, a_s = 0.0;
    bool nan = false;
    for (int t = 0; t < T; ++t) {
      float u[4], eps[4];
      rollout_control(c, stream, k, t, nominal[t], p, u, eps);
      for (int ch = 0; ch < kControlDim; ++ch) r.e(k, t, ch, T) = eps[ch];
      x += c.dt_s * v;  // explicit Euler, position first (DoubleIntegrator::step)
      v += c.dt_s * static_cast<double>(u[kCmdP]);
      nan |= u[kCmdP] > q.nan_above;
      const double a = u[kCmdP];
      const double terms[3] = {q.wp * x * x, q.qv * v * v, q.r * a * a};
      double& step = r.step_cost[static_cast<size_t>(k) * T + t];
      step = u[kCmdP] > q.nan_above ? std::numeric_limits<double>::quiet_NaN() : 0.0;
      for (double term : terms) {
        s += term;
        step += term;
        a_s += std::abs(term);
      }
      for (int ch = 0; ch < kControlDim; ++ch) {
        if (!(c.noise_std[ch] > 0.f)) continue;
        const double sd = c.noise_std[ch];
        const double term = c.lambda * q.scale * (nominal[t][ch] - ref[ch]) * eps[ch] / (sd * sd);
        s += term;
        step += term;
        a_s += std::abs(term);
      }
    }
    r.cost[k] = nan ? std::numeric_limits<double>::quiet_NaN() : s;
    r.abs_cost[k] = a_s;
  }
  double s_min = std::numeric_limits<double>::infinity();
  for (double s : r.cost) s_min = std::isnan(s) ? s_min : std::min(s_min, s);
  r.weight.assign(K, 0.0);
  double sum = 0.0;
  for (int k = 0; k < K; ++k) {
    r.weight[k] = std::isnan(r.cost[k]) ? 0.0 : std::exp(-(r.cost[k] - s_min) / c.lambda);
    sum += r.weight[k];
  }
  for (double& w : r.weight) w /= sum;
  r.update.assign(static_cast<size_t>(T) * kControlDim, 0.0);
  for (int k = 0; k < K; ++k)
    for (int t = 0; t < T; ++t)
      for (int ch = 0; ch < kControlDim; ++ch)
        r.update[static_cast<size_t>(t) * kControlDim + ch] += r.weight[k] * r.e(k, t, ch, T);
  return r;
}

// Bound on |S_float - S_double| of one rollout with summed |terms| abs_terms: a term carries a
// few roundings of its own (<= 8), the Euler-propagated state a relative error growing by one
// rounding per step (a quadratic term: 2 T at most), and the running sum T more.
inline double cost_rounding(const OptimizerConfig& c, double abs_terms) {
  return (3.0 * c.horizon + 8.0) * 0x1p-24 * abs_terms;
}

// Bound on |update_float - update_double| for one iteration: a weight
// exp(-(S_k - S_min)/lambda) errs by (|dS_k| + |dS_min|)/lambda plus fast_exp's 2e-7
// (core/fast_math.h), twice that after normalization; the float sums over K add K 2^-24 max|eps|.
inline double update_tolerance(const OptimizerConfig& c, const ReferenceIteration& r) {
  double ds = 0.0, eps_max = 0.0;
  for (int k = 0; k < c.rollouts; ++k) ds = std::max(ds, cost_rounding(c, r.abs_cost[k]));
  for (double e : r.eps) eps_max = std::max(eps_max, std::abs(e));
  const double rel_w = 2.0 * (2.0 * ds / c.lambda + 2e-7);
  return rel_w * eps_max + c.rollouts * 0x1p-24 * eps_max + 1e-7;
}

}  // namespace pi2rh::test
