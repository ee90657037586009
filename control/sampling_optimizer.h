// PI^2-RH on the CPU (Williams, Rombokas & Daniel 2014, Alg. 1), templated on the dynamics model
// (models/dynamics.h) and the rollout cost, so a learned model or another task plugs in without a
// virtual call in the rollout loop.
//
// Per iteration: K rollouts of T steps from the current state; rollout k applies
// u_t + eps_t,k with eps ~ N(0, diag(noise_std^2)) (rollout 0 is noise-free), clamped to the
// vehicle's limits inside the rollout, and the clamped perturbation is what gets averaged. S_k is
// the summed running cost (terminal cost 0); weights exp(-(S_k - S_min)/lambda), normalized; the
// update is u_t += sum_k w_k eps_t,k. Between plan() calls the plan is shifted by the number of
// steps that actually elapsed (from the state stamps) and the tail is filled with hover.
//
// Data layout: structure of arrays, float32, rollouts contiguous, so every per-step loop over
// rollouts vectorizes; rollouts are split across a persistent WorkerPool. All buffers are sized
// in configure(); plan() never allocates.
//
// The cost contract: a trivially copyable type C with
//   void set_goal(const Goal&);  PI2RH_HD float running(const float* x, const float* u, int*
//   crashed) const; PI2RH_HD float control_cost_scale() const;   // PI^2 control cost lambda*u^T
//   Sigma^-1 eps, scaled
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <memory>
#include <string>
#include <vector>

#include "control/noise.h"
#include "control/optimizer.h"
#include "control/worker_pool.h"
#include "models/dynamics.h"

namespace pi2rh {

template <DynamicsModel Model, class Cost>
class SamplingOptimizer final : public Optimizer {
 public:
  // Allocates everything; returns a non-empty error message on a bad config.
  std::string configure(const OptimizerConfig& cfg, const Model& model, const Cost& cost) {
    if (std::string e = cfg.validate(); !e.empty()) return e;
    cfg_ = cfg;
    model_ = model;
    cost_ = cost;
    const size_t k = static_cast<size_t>(cfg.rollouts);
    const size_t t = static_cast<size_t>(cfg.horizon);
    // Rollout count padded to whole tiles; padding lanes are simulated but never weighted.
    stride_ = (k + kTile - 1) / kTile * kTile;
    x_.assign(kStateDim * stride_, 0.f);
    eps_.assign(t * kControlDim * stride_, 0.f);
    cost_sum_.assign(stride_, 0.f);
    weights_.assign(stride_, 0.f);
    crashed_.assign(stride_, 0);
    pool_.configure(std::min(cfg.threads, static_cast<int>(stride_ / kTile)));
    partial_.assign(static_cast<size_t>(pool_.size()) * t * kControlDim, 0.f);
    configured_ = true;
    reset();
    return {};
  }

  void reset() noexcept override {
    const QuadParams& p = model_.params();
    for (int t = 0; t < kMaxHorizon; ++t) {
      nominal_[t] = Control{};
      nominal_[t][kThrust] = p.hover_thrust_n();
    }
    have_plan_ = false;
    last_t0_ns_ = 0;
  }

  Status plan(const Stamped<State>& state, const Goal& goal, Stamped<Plan>* out) noexcept override {
    if (!configured_) return Status::kNotConfigured;
    for (int i = 0; i < kStateDim; ++i) {
      if (!std::isfinite(state.value[i])) return Status::kNonFinite;
    }
    const TimeNs dt_ns = s_to_ns(cfg_.dt_s);
    shift_warm_start(state.measured_ns, dt_ns);
    for (int i = 0; i < kStateDim; ++i) x0_[i] = static_cast<float>(state.value[i]);
    cost_.set_goal(goal);
    for (int it = 0; it < cfg_.iterations; ++it) iterate();
    out->value.t0_ns = state.measured_ns;
    out->value.dt_ns = dt_ns;
    out->value.steps = cfg_.horizon;
    for (int t = 0; t < cfg_.horizon; ++t) out->value.u[t] = nominal_[t];
    out->measured_ns = state.measured_ns;
    have_plan_ = true;
    last_t0_ns_ = state.measured_ns;
    ++stats_.plans;
    return Status::kOk;
  }

  const OptimizerStats& stats() const noexcept override { return stats_; }
  const char* backend_name() const noexcept override { return "cpu"; }

  // Introspection for tests and tools.
  const float* weights() const noexcept { return weights_.data(); }
  const float* costs() const noexcept { return cost_sum_.data(); }
  const Control& nominal(int t) const noexcept { return nominal_[t]; }
  void set_nominal(int t, const Control& u) noexcept { nominal_[t] = u; }

 private:
  static constexpr int kTile = 32;  // rollouts simulated together (two AVX-512 vectors)
  // Models may step a whole tile at once (host only; learned models, whose per-step work is a
  // loop over receptive fields that would otherwise sit inside the rollout loop).
  static constexpr bool kTileModel =
      requires(const Model& m, float (&x)[kStateDim][kTile], const float (&u)[kControlDim][kTile]) {
    m.template step_tile<kTile>(x, u, 0.02f);
    { m.is_tile_capable() } -> std::convertible_to<bool>;
  };

  // The control u of rollout k at step t: nominal plus held Gaussian noise (none for rollout 0),
  // clamped to the limits. Writes the clamped perturbation to eps[c][j] and returns the control
  // cost's sum_c nom_c eps_c / sigma_c^2 (the caller scales it).
  static float sample_control(std::uint32_t stream, int k, int t, int t_n, int hold,
                              const Control& nom, const float* sd, const float* inv_var,
                              const QuadParams& params, float* const* eps, int j, float* u) noexcept {
    float g[kControlDim];
    const std::uint32_t idx = static_cast<std::uint32_t>(k) * static_cast<std::uint32_t>(t_n) +
                              static_cast<std::uint32_t>(t / hold);
    gaussian_pair(stream, 2U * idx, &g[0], &g[1]);
    gaussian_pair(stream, 2U * idx + 1U, &g[2], &g[3]);
    const float on = k == 0 ? 0.f : 1.f;  // rollout 0 follows the nominal plan
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) u[c] = nom[c] + on * sd[c] * g[c];
    clamp_control(params, u);
    float ctrl = 0.f;
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) {
      const float d = u[c] - nom[c];
      eps[c][j] = d;
      ctrl += nom[c] * d * inv_var[c];
    }
    return ctrl;
  }

  void shift_warm_start(TimeNs t0_ns, TimeNs dt_ns) noexcept {
    int shift = 0;
    if (have_plan_) {
      const TimeNs elapsed = t0_ns - last_t0_ns_;
      shift = static_cast<int>(elapsed <= 0 ? 0 : (elapsed + dt_ns / 2) / dt_ns);
      shift = std::min(shift, cfg_.horizon);
    }
    stats_.shift_steps = shift;
    if (shift == 0) return;
    const QuadParams& p = model_.params();
    for (int t = 0; t < cfg_.horizon; ++t) {
      if (t + shift < cfg_.horizon) {
        nominal_[t] = nominal_[t + shift];
      } else {
        nominal_[t] = Control{};
        nominal_[t][kThrust] = p.hover_thrust_n();
      }
    }
  }

  // Worker w of n owns whole tiles [begin, end) of the rollouts.
  void worker_range(int worker, int n_workers, int* begin, int* end) const noexcept {
    const int tiles = static_cast<int>(stride_ / kTile);
    *begin = tiles * worker / n_workers * kTile;
    *end = tiles * (worker + 1) / n_workers * kTile;
  }

  static void rollout_job(void* ctx, int worker, int n_workers) {
    auto* self = static_cast<SamplingOptimizer*>(ctx);
    int begin, end;
    self->worker_range(worker, n_workers, &begin, &end);
    self->rollouts(begin, end);
  }

  static void update_job(void* ctx, int worker, int n_workers) {
    auto* self = static_cast<SamplingOptimizer*>(ctx);
    int begin, end;
    self->worker_range(worker, n_workers, &begin, &end);
    self->accumulate_update(worker, begin, end);
  }

  void iterate() noexcept {
    stream_ = noise_stream(cfg_.seed, iteration_counter_++);
    pool_.run(&rollout_job, this);
    // Costs of padding lanes never count: only the first K take part in the weights.
    float mean = 0.f;
    for (int k = 0; k < cfg_.rollouts; ++k) {
      if (!(cost_sum_[k] < 1e30f)) cost_sum_[k] = 1e30f;  // NaN/Inf rollouts get zero weight
      mean += cost_sum_[k];
    }
    stats_.effective_samples =
        compute_weights(cost_sum_.data(), cfg_.rollouts, cfg_.lambda, weights_.data());
    stats_.min_cost = *std::min_element(cost_sum_.begin(), cost_sum_.begin() + cfg_.rollouts);
    stats_.mean_cost = mean / static_cast<float>(cfg_.rollouts);
    for (size_t k = static_cast<size_t>(cfg_.rollouts); k < stride_; ++k) weights_[k] = 0.f;
    pool_.run(&update_job, this);
    const int t_n = cfg_.horizon;
    const QuadParams& p = model_.params();
    for (int t = 0; t < t_n; ++t) {
      for (int c = 0; c < kControlDim; ++c) {
        float d = 0.f;
        for (int w = 0; w < pool_.size(); ++w)
          d += partial_[(static_cast<size_t>(w) * t_n + t) * kControlDim + c];
        nominal_[t][c] += d;
      }
      clamp_control(p, nominal_[t].v);
    }
  }

  // This worker's share of sum_k w_k eps_t,k over its rollouts [begin, end).
  void accumulate_update(int worker, int begin, int end) noexcept {
    const int t_n = cfg_.horizon;
    float* part = &partial_[static_cast<size_t>(worker) * t_n * kControlDim];
    const float* w = weights_.data();
    for (int t = 0; t < t_n; ++t) {
      for (int c = 0; c < kControlDim; ++c) {
        const float* e = &eps_[(static_cast<size_t>(t) * kControlDim + c) * stride_];
        float s = 0.f;
#pragma omp simd reduction(+ : s)
        for (int k = begin; k < end; ++k) s += w[k] * e[k];
        part[t * kControlDim + c] = s;
      }
    }
  }

  // Simulates rollouts [begin, end) over the horizon, one tile of kTile rollouts at a time (the
  // tile's states stay in L1 for the whole horizon; a fixed tile stride lets GCC vectorize the lane
  // loop); fills eps_ with the clamped perturbations and cost_sum_.
  void rollouts(int begin, int end) noexcept {
    const size_t st = stride_;
    const Model model = model_;
    const Cost cost = cost_;
    const float dt = cfg_.dt_s;
    const std::uint32_t stream = stream_;
    const int t_n = cfg_.horizon;
    const int hold = cfg_.noise_hold_steps;
    const float sd[kControlDim] = {cfg_.noise_std[0], cfg_.noise_std[1], cfg_.noise_std[2],
                                   cfg_.noise_std[3]};
    const float lam_ctrl = cfg_.lambda * cost.control_cost_scale();
    float inv_var[kControlDim];
    for (int c = 0; c < kControlDim; ++c) inv_var[c] = sd[c] > 0.f ? 1.f / (sd[c] * sd[c]) : 0.f;
    const float x0[kStateDim] = {x0_[0], x0_[1], x0_[2], x0_[3], x0_[4],  x0_[5],
                                 x0_[6], x0_[7], x0_[8], x0_[9], x0_[10], x0_[11]};
    bool use_tile = false;
    if constexpr (kTileModel) use_tile = model.is_tile_capable();
    for (int k0 = begin; k0 < end; k0 += kTile) {
      alignas(64) float xt[kStateDim][kTile];
      alignas(64) float cst[kTile];
      alignas(64) int crt[kTile];
      for (int i = 0; i < kStateDim; ++i) {
        for (int j = 0; j < kTile; ++j) xt[i][j] = x0[i];
      }
      for (int j = 0; j < kTile; ++j) {
        cst[j] = 0.f;
        crt[j] = 0;
      }
      for (int t = 0; t < t_n; ++t) {
        const Control nom = nominal_[t];
        float* const e[kControlDim] = {
            &eps_[(static_cast<size_t>(t) * kControlDim + 0) * st + k0],
            &eps_[(static_cast<size_t>(t) * kControlDim + 1) * st + k0],
            &eps_[(static_cast<size_t>(t) * kControlDim + 2) * st + k0],
            &eps_[(static_cast<size_t>(t) * kControlDim + 3) * st + k0]};
        if constexpr (kTileModel) {
          if (use_tile) {
            // Learned models: sample the tile's controls, step the tile at once, then cost it.
            alignas(64) float ut[kControlDim][kTile];
            for (int j = 0; j < kTile; ++j) {
              float u[kControlDim];
              cst[j] += lam_ctrl * sample_control(stream, k0 + j, t, t_n, hold, nom, sd, inv_var,
                                                  model.params(), e, j, u);
              PI2RH_UNROLL
              for (int c = 0; c < kControlDim; ++c) ut[c][j] = u[c];
            }
            model.template step_tile<kTile>(xt, ut, dt);
            for (int j = 0; j < kTile; ++j) {
              float xs[kStateDim], u[kControlDim];
              PI2RH_UNROLL
              for (int i = 0; i < kStateDim; ++i) xs[i] = xt[i][j];
              PI2RH_UNROLL
              for (int c = 0; c < kControlDim; ++c) u[c] = ut[c][j];
              int cr = crt[j];
              cst[j] += cost.running(xs, u, &cr);
              crt[j] = cr;
            }
            continue;
          }
        }
        for (int j = 0; j < kTile; ++j) {
          float u[kControlDim];
          const float ctrl = sample_control(stream, k0 + j, t, t_n, hold, nom, sd, inv_var,
                                            model.params(), e, j, u);
          float xs[kStateDim];
          PI2RH_UNROLL
          for (int i = 0; i < kStateDim; ++i) xs[i] = xt[i][j];
          model.step(xs, u, dt, nullptr);
          PI2RH_UNROLL
          for (int i = 0; i < kStateDim; ++i) xt[i][j] = xs[i];
          int cr = crt[j];
          const float q = cost.running(xs, u, &cr);
          crt[j] = cr;
          cst[j] += q + lam_ctrl * ctrl;
        }
      }
      for (int j = 0; j < kTile; ++j) cost_sum_[static_cast<size_t>(k0 + j)] = cst[j];
    }
  }

  OptimizerConfig cfg_;
  Model model_{};
  Cost cost_{};
  WorkerPool pool_;
  bool configured_ = false;
  bool have_plan_ = false;
  TimeNs last_t0_ns_ = 0;
  std::uint32_t iteration_counter_ = 0;
  std::uint32_t stream_ = 0;
  size_t stride_ = 0;
  float x0_[kStateDim] = {};
  Control nominal_[kMaxHorizon] = {};
  std::vector<float> x_;         // [kStateDim][stride_]
  std::vector<float> eps_;       // [horizon][kControlDim][stride_]
  std::vector<float> cost_sum_;  // [stride_]
  std::vector<float> weights_;   // [stride_]
  std::vector<float> partial_;   // [workers][horizon][kControlDim]
  std::vector<int> crashed_;     // [stride_] sticky crash flag per rollout
  OptimizerStats stats_;
};

}  // namespace pi2rh
