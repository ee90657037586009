// PI^2-RH on the CPU (Williams, Rombokas & Daniel 2014, Alg. 1), templated on the dynamics model
// (models/dynamics.h) and the rollout cost, so a learned model or another task plugs in without a
// virtual call in the rollout loop.
//
// Per iteration: K rollouts of T steps from the current state; rollout k applies
// u_t + eps_t,k with eps ~ N(0, diag(noise_std^2)) (rollout 0 is noise-free), clamped to the
// vehicle's limits inside the rollout, and the clamped perturbation is what gets averaged. S_k is
// the summed running cost plus the cost's terminal cost of the last state (if the cost has one;
// the paper's is 0) plus, when the cost's control_cost_scale is not 0,
// PI^2's control-cost term on the nominal's deviation from hover,
//   lambda * scale * sum_t sum_c (u_t,c - u_hover,c) eps_t,k,c / sigma_c^2,
// with u_hover = (0, 0, 0 rad/s, hover thrust) (channels with sigma 0 contribute nothing): at a
// hover nominal the term is 0 for every eps, so it pulls toward hover rather than biasing thrust
// toward 0 as u^T Sigma^-1 eps on the absolute thrust would. Weights
// exp(-(S_k - S_min)/lambda), normalized (a NaN/inf S_k weighs 0); the update is
// u_t += sum_k w_k eps_t,k. With weighting kPerStep (the paper's Eq. 2) each step t has its own
// weights from the cost-to-go S_t,k (the per-step costs from t on, terminal included) and
// u_t += sum_k w_t,k eps_t,k (control/pi2_weighting.h). Between plan() calls the plan is shifted by
// the number of steps that actually elapsed (from the state stamps) and the tail is filled with
// hover. With stall_time_s > 0 the noise std grows by stall_noise_scale and the terminal cost by
// stall_terminal_scale while the vehicle makes no progress towards the goal
// (control/progress_watch.h).
//
// Noise (the contract a second backend and the tests reproduce): the n-th iteration since
// construction uses stream = noise_stream(seed, n) (control/noise.h); rollout k at step t takes
// i = k T + floor(t / noise_hold_steps) and draws (g0, g1) = gaussian_pair(stream, 2 i),
// (g2, g3) = gaussian_pair(stream, 2 i + 1), so eps_t,k,c = clamp(u_t + sigma g) - u_t
// (control/rollout_sample.h, shared with the CUDA backend gpu/cuda_optimizer.h).
//
// Sub-rollouts (OptimizerConfig::subrollouts, variance; control/subrollout.h): when the config
// samples the model (variance mixture or confidence, any M; auto with M > 1), each rollout's
// cost S_k is the mean of its M sub-rollouts' costs, each drawing its own accelerations from the
// learned model's N(mean, sigma^2) at every step (control/subrollout_tile.h). Otherwise
// (M = 1, variance mean or auto) rollouts use the model's mean, as below. Models without noise
// inputs (kNoiseDim 0, the analytic model) accept only the latter. Each sub-rollout adds the
// terminal cost of its own last state, so S_k is the mean of (running + terminal) over them; with
// kPerStep the rollout's cost-to-go at step t is the mean (subrollout_mean) of its sub-rollouts'
// cost-to-go at t (subrollout_cost_to_go, control/subrollout.h). Stall exploration scales the
// noise and the terminal cost on either path alike.
//
// Determinism: a plan is a pure function of (config, model, cost, state, goal, warm start,
// iterations run so far), bit-identical for any thread count within one binary (other compiler
// flags, e.g. -march=native against a portable build, may round differently). Each rollout's
// cost depends on its own draws only; the update sums w_k eps_t,k in a fixed order (16 lane sums
// within fixed blocks of 256 rollouts, blocks in order, then a fixed tree over the lanes:
// pi2_weighted_sum's order), so no sum depends on which worker did what; each weight row (one, or
// one per step) and the cost statistics are serial.
//
// Data layout: structure of arrays, float32, rollouts contiguous, so every per-step loop over
// rollouts vectorizes; rollouts are split across a persistent WorkerPool. All buffers are sized
// in configure(); plan() never allocates.
//
// The cost contract: a trivially copyable type C with
//   void set_goal(const Goal&);
//   PI2RH_HD float running(const float* x, const float* u, int* crashed) const;
//   PI2RH_HD float control_cost_scale() const;  // the factor of the control-cost term above
// and optionally
//   PI2RH_HD float terminal(const float* x) const;  // cost of the rollout's last state
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <memory>
#include <string>
#include <vector>

#include "control/noise.h"
#include "control/optimizer.h"
#include "control/pi2_weighting.h"
#include "control/progress_watch.h"
#include "control/rollout_sample.h"
#include "control/subrollout.h"
#include "control/subrollout_tile.h"
#include "control/warm_start.h"
#include "control/worker_pool.h"
#include "models/dynamics.h"
#include "models/lwpr_accel.h"

namespace pi2rh {

template <DynamicsModel Model, class Cost>
class SamplingOptimizer final : public Optimizer {
 public:
  // Allocates everything; returns a non-empty error message on a bad config.
  std::string configure(const OptimizerConfig& cfg, const Model& model, const Cost& cost) {
    if (std::string e = cfg.validate(model.params()); !e.empty()) return e;
    if constexpr (Model::kNoiseDim == 0) {
      if (cfg.subrollouts != 1 || cfg.samples_model())
        return "this dynamics model is deterministic (no predicted variance): subrollouts must be 1 "
               "and variance auto or mean (got subrollouts " +
               std::to_string(cfg.subrollouts) + ", variance " + to_string(cfg.variance) + ")";
    }
    cfg_ = cfg;
    model_ = model;
    if constexpr (kHasVarianceChoice) {
      model_.variance = cfg.effective_variance() == SubrolloutVariance::kConfidence
                            ? LwprVariance::kConfidence
                            : LwprVariance::kMixture;
    }
    cost_ = cost;
    const size_t k = static_cast<size_t>(cfg.rollouts);
    const size_t t = static_cast<size_t>(cfg.horizon);
    // Rollout count padded to whole tiles; padding lanes are simulated but never weighted.
    stride_ = (k + kTile - 1) / kTile * kTile;
    eps_.assign(t * kControlDim * stride_, 0.f);
    cost_sum_.assign(stride_, 0.f);
    weights_.assign(stride_, 0.f);
    const bool per_step = cfg.weighting == Weighting::kPerStep;
    step_cost_.assign(per_step ? t * stride_ : 0, 0.f);
    step_weights_.assign(per_step ? t * stride_ : 0, 0.f);
    // Sampled per-step: each worker's per-sub-rollout step costs of one tile.
    sub_step_.assign(
        per_step && cfg.samples_model()
            ? static_cast<size_t>(cfg.threads) * static_cast<size_t>(cfg.subrollouts) * t * kTile
            : 0,
        0.f);
    stall_.configure(s_to_ns(cfg.stall_time_s), cfg.stall_progress_m);
    for (int c = 0; c < kControlDim; ++c) noise_sd_[c] = cfg.noise_std[c];
    pool_.configure(std::min(cfg.threads, static_cast<int>(stride_ / kTile)), cfg.worker_init);
    blocks_ = (stride_ + kBlock - 1) / kBlock;
    partial_.assign(blocks_ * t * kControlDim * kLanes, 0.f);
    lane_sum_.assign(t * kControlDim * kLanes, 0.f);
    configured_ = true;
    reset();
    return {};
  }

  void reset() noexcept override {
    warm_.reset(model_.params().hover_thrust_n());
    stall_.reset();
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
    set_exploration(state, goal);
    bool ok = true;
    for (int it = 0; it < cfg_.iterations && ok; ++it) ok = iterate();
    // Never hand out, nor warm-start from, a plan that is not finite.
    if (!ok || !warm_.finite(cfg_.horizon)) {
      reset();
      ++stats_.failed_plans;
      return Status::kNonFinite;
    }
    warm_.emit(state.measured_ns, dt_ns, cfg_.horizon, out);
    ++stats_.plans;
    return Status::kOk;
  }

  const OptimizerStats& stats() const noexcept override { return stats_; }
  const char* backend_name() const noexcept override { return "cpu"; }

  // Introspection for tests and tools.
  const float* weights() const noexcept { return weights_.data(); }
  // kPerStep: step t's weights and the cost-to-go S_t,k of the last iteration ([t][padded]).
  const float* step_weights(int t) const noexcept {
    return &step_weights_[static_cast<size_t>(t) * stride_];
  }
  const float* cost_to_go(int t) const noexcept {
    return &step_cost_[static_cast<size_t>(t) * stride_];
  }
  // The noise std the last plan() sampled with (noise_std, times stall_noise_scale when stalled)
  // and the factor on the terminal cost (1, or stall_terminal_scale when stalled).
  const float* sampled_noise_std() const noexcept { return noise_sd_; }
  float terminal_scale() const noexcept { return terminal_scale_; }
  const float* costs() const noexcept { return cost_sum_.data(); }
  const Control& nominal(int t) const noexcept { return warm_.nominal[t]; }
  void set_nominal(int t, const Control& u) noexcept { warm_.nominal[t] = u; }
  // Rollouts simulated per iteration: K rounded up to whole tiles (lanes >= K are padding).
  int padded_rollouts() const noexcept { return static_cast<int>(stride_); }
  // The clamped perturbation eps_t,k of channel c in the last iteration.
  float perturbation(int t, int c, int k) const noexcept {
    return eps_[(static_cast<size_t>(t) * kControlDim + static_cast<size_t>(c)) * stride_ +
                static_cast<size_t>(k)];
  }
  // Whether rollouts step whole tiles through the model (learned models with a tile step).
  bool uses_tile_path() const noexcept {
    if constexpr (kTileModel) return model_.is_tile_capable();
    return false;
  }
  // Whether sampled sub-rollouts share one model evaluation per rollout step
  // (control/subrollout_tile.h: the shared path) rather than stepping each through the model.
  bool uses_shared_subrollouts() const noexcept {
    if constexpr (kSharedModel) return model_.is_tile_capable() && model_.shared_prediction();
    return false;
  }
  // Sets lambda without validate(): lets tests reach plan()'s own check of its output.
  void set_lambda_unchecked(float lambda) noexcept { cfg_.lambda = lambda; }

 private:
  static constexpr int kTile = 32;  // rollouts simulated together (two AVX-512 vectors)
  // The update's fixed summation order: blocks of kBlock rollouts (from rollout 0, whatever the
  // worker split), kLanes interleaved partial sums within a block.
  static constexpr size_t kBlock = kPi2UpdateBlock, kLanes = kPi2UpdateLanes;
  // Models may step a whole tile at once (host only; learned models, whose per-step work is a
  // loop over receptive fields that would otherwise sit inside the rollout loop).
  static constexpr bool kHasTerminal = HasTerminalCost<Cost>;
  static constexpr bool kTileModel =
      requires(const Model& m, float (&x)[kStateDim][kTile], const float (&u)[kControlDim][kTile]) {
    m.template step_tile<kTile>(x, u, 0.02f);
    { m.is_tile_capable() } -> std::convertible_to<bool>;
  };

  // Learned models whose sub-rollouts can share one prediction per rollout step.
  static constexpr bool kSharedModel =
      requires(const Model& m, const float (&x)[kStateDim][kTile],
               const float (&u)[kControlDim][kTile], float (&xd)[kStateDim][kTile],
               float (&v)[3][kTile]) {
    m.template accel_tile<kTile>(x, u, xd, v);
    { m.shared_prediction() } -> std::convertible_to<bool>;
    { m.is_tile_capable() } -> std::convertible_to<bool>;
  };
  // Models with a choice of sigma^2 (OptimizerConfig::variance).
  static constexpr bool kHasVarianceChoice = requires(Model& m) { m.variance = LwprVariance{}; };

  void shift_warm_start(TimeNs t0_ns, TimeNs dt_ns) noexcept {
    stats_.shift_steps =
        warm_.shift(t0_ns, dt_ns, cfg_.horizon, model_.params().hover_thrust_n());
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
    // The sampled path writes its rollouts' cost-to-go itself (the mean of the sub-rollouts').
    if (self->cfg_.samples_model()) {
      if constexpr (Model::kNoiseDim > 0) self->sampled_rollouts(begin, end, worker);
    } else {
      self->rollouts(begin, end);
      if (self->cfg_.weighting == Weighting::kPerStep) self->cost_to_go_rows(begin, end);
    }
  }

  // kPerStep: worker w of n weighs the steps [t_n w / n, t_n (w + 1) / n).
  static void step_weight_job(void* ctx, int worker, int n_workers) {
    auto* self = static_cast<SamplingOptimizer*>(ctx);
    const int t_n = self->cfg_.horizon;
    for (int t = t_n * worker / n_workers; t < t_n * (worker + 1) / n_workers; ++t) {
      float* w = &self->step_weights_[static_cast<size_t>(t) * self->stride_];
      pi2_normalized_weights(&self->step_cost_[static_cast<size_t>(t) * self->stride_],
                             self->cfg_.rollouts, self->cfg_.lambda, w, /*want_ess=*/false);
      for (size_t k = static_cast<size_t>(self->cfg_.rollouts); k < self->stride_; ++k) w[k] = 0.f;
    }
  }

  // The cost-to-go of rollouts [begin, end) in place, row by row so the adds vectorize
  // (pi2_cost_to_go_rows: the same adds as the CUDA backend's per-rollout pi2_cost_to_go).
  void cost_to_go_rows(int begin, int end) noexcept {
    pi2_cost_to_go_rows(step_cost_.data(), cfg_.horizon, stride_, begin, end);
  }

  // The noise std of this plan: noise_std, scaled while progress towards the goal stalls.
  void set_exploration(const Stamped<State>& state, const Goal& goal) noexcept {
    const double p[3] = {state.value[kPx], state.value[kPy], state.value[kPz]};
    const bool stalled = stall_.update(state.measured_ns, p, goal.position_m);
    stall_exploration(cfg_, model_.params(), stalled, noise_sd_, noise_inv_var_, &terminal_scale_);
  }

  static void update_job(void* ctx, int worker, int n_workers) {
    auto* self = static_cast<SamplingOptimizer*>(ctx);
    const size_t n = static_cast<size_t>(n_workers), wk = static_cast<size_t>(worker);
    self->accumulate_update(self->blocks_ * wk / n, self->blocks_ * (wk + 1) / n);
  }

  // One iteration; false (and no update) when no rollout has a finite cost or the weights are
  // otherwise unusable (compute_weights returned 0).
  bool iterate() noexcept {
    stream_ = noise_stream(cfg_.seed, iteration_counter_++);
    pool_.run(&rollout_job, this);
    // Costs of padding lanes never count: only the first K take part in the weights.
    // pi2_normalized_weights rather than compute_weights (optimizer.cc): the inline form rounds
    // as this instantiation's per-step rows do, whatever flags optimizer.cc was built with.
    const float ess =
        pi2_normalized_weights(cost_sum_.data(), cfg_.rollouts, cfg_.lambda, weights_.data());
    stats_.effective_samples = ess;
    float sum = 0.f, s_min = INFINITY;
    int finite = 0;
    for (int k = 0; k < cfg_.rollouts; ++k) {
      const float s = cost_sum_[static_cast<size_t>(k)];
      if (!std::isfinite(s)) continue;  // such rollouts weigh 0 (compute_weights)
      sum += s;
      s_min = std::min(s_min, s);
      ++finite;
    }
    stats_.min_cost = s_min;
    stats_.mean_cost = finite > 0 ? sum / static_cast<float>(finite) : NAN;
    if (!(ess > 0.f)) return false;
    for (size_t k = static_cast<size_t>(cfg_.rollouts); k < stride_; ++k) weights_[k] = 0.f;
    // kPerStep: a step's row has a finite cost wherever S_0 has one (pi2_cost_to_go), so it is
    // usable whenever the total-cost row is; the statistics above stay those of S_0 = S_k.
    if (cfg_.weighting == Weighting::kPerStep) pool_.run(&step_weight_job, this);
    pool_.run(&update_job, this);
    // Sum the blocks' lane sums in block order (vectorized across (t, c, lane)), then each
    // (t, c)'s lanes by a fixed tree.
    const int t_n = cfg_.horizon;
    const size_t n = static_cast<size_t>(t_n) * kControlDim * kLanes;
    float* lanes = lane_sum_.data();
    for (size_t i = 0; i < n; ++i) lanes[i] = 0.f;
    for (size_t b = 0; b < blocks_; ++b) {
      const float* part = &partial_[b * n];
      for (size_t i = 0; i < n; ++i) lanes[i] += part[i];
    }
    const QuadParams& p = model_.params();
    for (int t = 0; t < t_n; ++t) {
      for (int c = 0; c < kControlDim; ++c)
        warm_.nominal[t][c] +=
            pi2_lane_tree(&lanes[(static_cast<size_t>(t) * kControlDim + c) * kLanes]);
      clamp_control(p, warm_.nominal[t].v);
    }
    return true;
  }

  // For each block in [block_begin, block_end) and each (t, c): lane l of
  // partial_[block][t][c][l] = sum of w_k eps_t,k,c over the block's rollouts k = l mod kLanes,
  // in rollout order. Written out rather than left to an omp simd reduction, whose order could
  // change with the code path or alignment; without -ffast-math the compiler keeps this order
  // (and vectorizes across the lanes).
  void accumulate_update(size_t block_begin, size_t block_end) noexcept {
    const size_t n_tc = static_cast<size_t>(cfg_.horizon) * kControlDim;
    const bool per_step = cfg_.weighting == Weighting::kPerStep;
    for (size_t r = 0; r < n_tc; ++r) {  // r = t * kControlDim + c: the row of eps_
      const float* e = &eps_[r * stride_];
      const float* w = per_step ? &step_weights_[r / kControlDim * stride_] : weights_.data();
      for (size_t b = block_begin; b < block_end; ++b) {
        float acc[kLanes] = {};
        const size_t k_end = std::min(stride_, (b + 1) * kBlock);
        for (size_t k = b * kBlock; k < k_end; k += kLanes) {
          PI2RH_UNROLL
          for (size_t l = 0; l < kLanes; ++l) acc[l] += w[k + l] * e[k + l];
        }
        float* out = &partial_[(b * n_tc + r) * kLanes];
        for (size_t l = 0; l < kLanes; ++l) out[l] = acc[l];
      }
    }
  }

  void store_step_cost(float* step_cost, int t, int k0, const float* stc) const noexcept {
    float* row = &step_cost[static_cast<size_t>(t) * stride_ + static_cast<size_t>(k0)];
    for (int j = 0; j < kTile; ++j) row[j] = stc[j];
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
    const float sd[kControlDim] = {noise_sd_[0], noise_sd_[1], noise_sd_[2], noise_sd_[3]};
    float* const step_cost = cfg_.weighting == Weighting::kPerStep ? step_cost_.data() : nullptr;
    const float terminal_scale = terminal_scale_;
    const float lam_ctrl = cfg_.lambda * cost.control_cost_scale();
    float inv_var[kControlDim];
    for (int c = 0; c < kControlDim; ++c) inv_var[c] = sd[c] > 0.f ? 1.f / (sd[c] * sd[c]) : 0.f;
    const float hover[kControlDim] = {0.f, 0.f, 0.f, model.params().hover_thrust_n()};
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
      alignas(64) float stc[kTile];  // this step's costs (kPerStep keeps them)
      for (int t = 0; t < t_n; ++t) {
        const Control nom = warm_.nominal[t];
        float gain[kControlDim];  // the control-cost term's (nom - u_hover) / sigma^2
        PI2RH_UNROLL
        for (int c = 0; c < kControlDim; ++c) gain[c] = (nom[c] - hover[c]) * inv_var[c];
        float* const e[kControlDim] = {&eps_[(static_cast<size_t>(t) * kControlDim + 0) * st + k0],
                                       &eps_[(static_cast<size_t>(t) * kControlDim + 1) * st + k0],
                                       &eps_[(static_cast<size_t>(t) * kControlDim + 2) * st + k0],
                                       &eps_[(static_cast<size_t>(t) * kControlDim + 3) * st + k0]};
        if constexpr (kTileModel) {
          if (use_tile) {
            // Learned models: sample the tile's controls, step the tile at once, then cost it.
            alignas(64) float ut[kControlDim][kTile];
            alignas(64) float ctl[kTile];
            for (int j = 0; j < kTile; ++j) {
              float u[kControlDim];
              ctl[j] = lam_ctrl * sample_control(stream, k0 + j, t, t_n, hold, nom.v, sd, gain,
                                                 model.params(), e, j, u);
              cst[j] += ctl[j];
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
              const float q = cost.running(xs, u, &cr);
              cst[j] += q;
              crt[j] = cr;
              stc[j] = q + ctl[j];
            }
            if (step_cost) store_step_cost(step_cost, t, k0, stc);
            continue;
          }
        }
        for (int j = 0; j < kTile; ++j) {
          float u[kControlDim];
          const float ctrl = sample_control(stream, k0 + j, t, t_n, hold, nom.v, sd, gain,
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
          stc[j] = q + lam_ctrl * ctrl;
          cst[j] += stc[j];
        }
        if (step_cost) store_step_cost(step_cost, t, k0, stc);
      }
      if constexpr (kHasTerminal) {
        for (int j = 0; j < kTile; ++j) {
          float xs[kStateDim];
          PI2RH_UNROLL
          for (int i = 0; i < kStateDim; ++i) xs[i] = xt[i][j];
          const float phi = terminal_scale * cost.terminal(xs);
          cst[j] += phi;
          if (step_cost) step_cost[static_cast<size_t>(t_n - 1) * st + k0 + j] += phi;
        }
      }
      for (int j = 0; j < kTile; ++j) cost_sum_[static_cast<size_t>(k0 + j)] = cst[j];
    }
  }

  // Sampled sub-rollouts (control/subrollout.h) of rollouts [begin, end), tile by tile, by worker
  // `worker`: cost_sum_[k] = subrollout_mean of the tile path's sub-rollout costs (terminal cost
  // included); kPerStep: the cost-to-go rows, the mean of the sub-rollouts' cost-to-go.
  void sampled_rollouts(int begin, int end, int worker) noexcept {
    SubrolloutTileArgs a;
    a.stream = stream_;
    a.sub_stream = subrollout_stream(stream_);
    a.t_n = cfg_.horizon;
    a.hold = cfg_.noise_hold_steps;
    a.m_n = cfg_.subrollouts;
    a.dt = cfg_.dt_s;
    a.lam_ctrl = cfg_.lambda * cost_.control_cost_scale();
    for (int c = 0; c < kControlDim; ++c) {
      a.sd[c] = noise_sd_[c];
      a.inv_var[c] = noise_inv_var_[c];
      a.hover[c] = 0.f;
    }
    a.terminal_scale = terminal_scale_;
    if (cfg_.weighting == Weighting::kPerStep) {
      a.step_cost = step_cost_.data();
      a.sub_step = &sub_step_[static_cast<size_t>(worker) * static_cast<size_t>(a.m_n) *
                              static_cast<size_t>(a.t_n) * kTile];
    }
    a.hover[kThrust] = model_.params().hover_thrust_n();
    for (int i = 0; i < kStateDim; ++i) a.x0[i] = x0_[i];
    a.nominal = warm_.nominal;
    a.eps = eps_.data();
    a.stride = stride_;
    const Model model = model_;
    const Cost cost = cost_;
    const bool shared = uses_shared_subrollouts();
    for (int k0 = begin; k0 < end; k0 += kTile) {
      alignas(64) float cst[kMaxSubrollouts][kTile];
      if constexpr (kSharedModel) {
        if (shared) {
          shared_subrollout_tile<Model, Cost, kTile>(model, cost, a, k0, cst);
        } else {
          generic_subrollout_tile<Model, Cost, kTile>(model, cost, a, k0, cst);
        }
      } else {
        generic_subrollout_tile<Model, Cost, kTile>(model, cost, a, k0, cst);
      }
      for (int j = 0; j < kTile; ++j)
        cost_sum_[static_cast<size_t>(k0 + j)] = subrollout_mean(&cst[0][j], a.m_n, kTile);
    }
  }

  OptimizerConfig cfg_;
  Model model_{};
  Cost cost_{};
  WorkerPool pool_;
  bool configured_ = false;
  std::uint32_t iteration_counter_ = 0;
  std::uint32_t stream_ = 0;
  size_t stride_ = 0;
  float x0_[kStateDim] = {};
  WarmStart warm_;
  std::vector<float> eps_;       // [horizon][kControlDim][stride_]
  std::vector<float> cost_sum_;  // [stride_]
  std::vector<float> weights_;   // [stride_]
  size_t blocks_ = 0;            // update blocks of kBlock rollouts
  std::vector<float> partial_;   // [blocks_][horizon][kControlDim][kLanes] update lane sums
  std::vector<float> lane_sum_;  // [horizon][kControlDim][kLanes] over all blocks
  std::vector<float> step_cost_;     // kPerStep: [horizon][stride_] step costs, then cost-to-go
  std::vector<float> step_weights_;  // kPerStep: [horizon][stride_]
  std::vector<float> sub_step_;      // kPerStep, sampled: [threads][M][horizon][kTile]
  ProgressWatch stall_;
  float noise_sd_[kControlDim] = {};  // the noise std of the current plan()
  float noise_inv_var_[kControlDim] = {};  // 1 / noise_sd_^2 (0 where noise_sd_ is 0)
  float terminal_scale_ = 1.f;        // the terminal cost's factor in the current plan()
  OptimizerStats stats_;
};

}  // namespace pi2rh
