// The CUDA backend's fast path emulated on the host, against the CPU backend: the fast kernel's
// phases (gpu/fast_rollout.h) run thread after thread and phase after phase, as the threads of a
// block run them between barriers, and the weighted update in the device kernels' order
// (block_partial, lane_tree); the weights by pi2_normalized_weights inline, as the CPU backend
// computes them (control/pi2_weighting.h; the device's differs only in the
// double sum's order, checked on the GPU by tests/gpu/cuda_optimizer_test.cc). The factored
// rollout must give the CPU's costs and plans bit for bit: analytic, LWPR mean, sub-rollouts with
// either sigma^2, M from 1 to 32, several rollouts per block and one. Needs no GPU (no label).
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "control/sampling_optimizer.h"
#include "control/warm_start.h"
#include "gpu/fast_rollout.h"
#include "learning/lwpr_flat_export.h"
#include "models/lwpr_dynamics_file.h"

namespace pi2rh {
namespace {

using cuda::DevBlock;
using cuda::FastArgs;
using cuda::FastView;

Task test_task() {
  Task t;
  t.arena.n_obstacles = 3;
  const float ox[3] = {0.36f, 0.36f, 1.61f}, oy[3] = {-1.92f, -0.48f, 0.23f};
  for (int i = 0; i < 3; ++i) {
    t.arena.obs_x_m[i] = ox[i];
    t.arena.obs_y_m[i] = oy[i];
    t.arena.obs_radius_m[i] = 0.1f;
  }
  t.cost.control_cost_scale = 0.5f;  // the control-cost term is compared too
  return t;
}

Stamped<State> state_at(int i) {
  Stamped<State> s;
  s.measured_ns = 1'000'000'000LL + i * 20'000'000LL;
  s.value[kPx] = -1.0 + 0.02 * i;
  s.value[kPy] = -1.0 + 0.01 * i;
  s.value[kPz] = 1.0;
  s.value[kVx] = 0.5;
  s.value[kVy] = 0.3;
  s.value[kRoll] = 0.05;
  s.value[kPitch] = -0.04;
  s.value[kRateP] = 0.2;
  return s;
}

// The host side of CudaOptimizerT::plan() with the fast kernel and the update kernels emulated.
template <class Model>
class FastEmulator {
 public:
  FastEmulator(const OptimizerConfig& cfg, const Model& model, const Task& task, int rpb)
      : cfg_(cfg), model_(model), task_(task), rpb_(rpb) {
    if constexpr (cuda::kIsLwpr<Model>) {
      model_.variance = cfg.effective_variance() == SubrolloutVariance::kConfidence
                            ? LwprVariance::kConfidence
                            : LwprVariance::kMixture;
    }
    warm_.reset(model_.params().hover_thrust_n());
    const size_t k = static_cast<size_t>(cfg.rollouts);
    eps_.assign(static_cast<size_t>(cfg.horizon) * kControlDim * k, 0.f);
    cost_.assign(k, 0.f);
    w_.assign(k, 0.f);
  }

  void plan(const Stamped<State>& s, const Goal& goal, Stamped<Plan>* out) {
    const TimeNs dt_ns = s_to_ns(cfg_.dt_s);
    warm_.shift(s.measured_ns, dt_ns, cfg_.horizon, model_.params().hover_thrust_n());
    DevBlock blk{};
    for (int i = 0; i < kStateDim; ++i) blk.x0[i] = static_cast<float>(s.value[i]);
    for (int i = 0; i < 3; ++i) blk.goal[i] = goal.position_m[i];
    for (int t = 0; t < kMaxHorizon; ++t)
      for (int c = 0; c < kControlDim; ++c) blk.nominal[t][c] = warm_.nominal[t][c];
    for (int it = 0; it < cfg_.iterations; ++it) {
      blk.stream[it] = noise_stream(cfg_.seed, counter_++);
      rollouts(blk, it);
      // Inline, as SamplingOptimizer::iterate() weighs (compute_weights in optimizer.cc may be
      // built with other flags and round differently).
      REQUIRE(pi2_normalized_weights(cost_.data(), cfg_.rollouts, cfg_.lambda, w_.data()) > 0.f);
      update(&blk);
    }
    for (int t = 0; t < cfg_.horizon; ++t)
      for (int c = 0; c < kControlDim; ++c) warm_.nominal[t][c] = blk.nominal[t][c];
    warm_.emit(s.measured_ns, dt_ns, cfg_.horizon, out);
  }

  const std::vector<float>& costs() const { return cost_; }

 private:
  void rollouts(const DevBlock& blk, int it) {
    FastArgs a{};
    a.r.k = cfg_.rollouts;
    a.r.t_n = cfg_.horizon;
    a.r.hold = cfg_.noise_hold_steps;
    a.r.m_n = cfg_.subrollouts;
    a.r.dt = cfg_.dt_s;
    for (int c = 0; c < kControlDim; ++c) {
      const float sd = cfg_.noise_std[c];
      a.r.sd[c] = sd;
      a.r.inv_var[c] = sd > 0.f ? 1.f / (sd * sd) : 0.f;
      a.r.hover[c] = 0.f;
    }
    a.r.hover[kThrust] = model_.params().hover_thrust_n();
    a.r.lam_ctrl = cfg_.lambda * task_.cost.control_cost_scale;
    a.rpb = rpb_;
    int p = 1;
    while (p < cfg_.subrollouts) p *= 2;
    a.p = p;
    a.sampled = cfg_.samples_model() ? 1 : 0;
    a.tile_order = cuda::kIsLwpr<Model> && !cfg_.samples_model() ? 1 : 0;
    a.cost = task_.cost;
    a.arena = task_.arena;
    std::vector<float> sm(cuda::fast_smem_floats(rpb_, cfg_.horizon, cfg_.subrollouts, p));
    const int blocks = (cfg_.rollouts + rpb_ - 1) / rpb_;
    const int nt = cuda::kFastThreads;
    const std::uint32_t stream = blk.stream[it];
    for (int b = 0; b < blocks; ++b) {
      // Stale values from the previous block, as shared memory would hold them.
      const FastView v = cuda::fast_view(sm.data(), a, b);
      for (int tid = 0; tid < nt; ++tid)
        cuda::fast_controls(model_, a, &blk, stream, v, eps_.data(), tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_attitude(model_, a, &blk, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_accelerations(model_, a, v, tid, nt);
      if (a.sampled)
        for (int tid = 0; tid < nt; ++tid) cuda::fast_noise(a, stream, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_motion(a, &blk, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid)
        cuda::fast_step_costs(a, a.cost, a.arena, &blk, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_sub_costs(a, a.cost, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_rollout_costs(a, v, cost_.data(), tid, nt);
    }
  }

  // update_kernel / update_partials_kernel + update_finish_kernel.
  void update(DevBlock* blk) const {
    const int n = cfg_.rollouts, nb = (n + cuda::kUpdateBlock - 1) / cuda::kUpdateBlock;
    for (int t = 0; t < cfg_.horizon; ++t) {
      float u[kControlDim];
      for (int c = 0; c < kControlDim; ++c) {
        float lanes[cuda::kLanes];
        for (int l = 0; l < cuda::kLanes; ++l) {
          float lane = 0.f;
          for (int b = 0; b < nb; ++b)
            lane += cuda::block_partial(eps_.data(), w_.data(), n, t, c, l, b);
          lanes[l] = lane;
        }
        u[c] = blk->nominal[t][c] + cuda::lane_tree(lanes);
      }
      clamp_control(model_.params(), u);
      for (int c = 0; c < kControlDim; ++c) blk->nominal[t][c] = u[c];
    }
  }

  OptimizerConfig cfg_;
  Model model_;
  Task task_;
  int rpb_;
  std::uint32_t counter_ = 0;
  WarmStart warm_;
  std::vector<float> eps_, cost_, w_;
};

// Plans `calls` times on the CPU backend and the emulated fast path; returns the number of costs
// and plan entries that are not bit-identical.
template <class Model>
long mismatches(const Model& model, const OptimizerConfig& cfg, int rpb, int calls) {
  const Task task = test_task();
  SamplingOptimizer<Model, NavigationCost> cpu;
  REQUIRE(cpu.configure(cfg, model, NavigationCost{task.cost, task.arena, Goal{}}).empty());
  FastEmulator<Model> emu(cfg, model, task, rpb);
  Goal goal;
  goal.position_m[0] = 1.5f;
  goal.position_m[1] = 1.0f;
  goal.position_m[2] = 1.2f;
  long bad = 0;
  for (int i = 0; i < calls; ++i) {
    Stamped<Plan> pc, pe;
    REQUIRE(cpu.plan(state_at(i), goal, &pc) == Status::kOk);
    emu.plan(state_at(i), goal, &pe);
    for (int k = 0; k < cfg.rollouts; ++k) {
      REQUIRE(std::isfinite(cpu.costs()[k]));
      bad += cpu.costs()[k] != emu.costs()[static_cast<size_t>(k)];
    }
    for (int t = 0; t < cfg.horizon; ++t)
      for (int c = 0; c < kControlDim; ++c) bad += pc.value.u[t][c] != pe.value.u[t][c];
  }
  return bad;
}

OptimizerConfig config(int k, int m, SubrolloutVariance v) {
  OptimizerConfig c;
  c.rollouts = k;
  c.horizon = 50;
  c.iterations = 2;
  c.seed = 17;
  c.threads = 2;
  c.subrollouts = m;
  c.variance = v;
  return c;
}

LwprRolloutModel paper_model() {
  LwprDynamics d;
  LwprConfig c;
  c.n_in = 4;
  c.n_out = 3;
  c.init_D_spherical = 8.0;
  c.init_alpha = 50.0;
  c.w_gen = 0.2;
  c.norm_in = {1.0, 1.0, 1.0, 0.2};
  REQUIRE(d.model.configure(c) == Status::kOk);
  const AnalyticModel a;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(0.15f, 0.45f);
  std::normal_distribution<float> noise(0.f, 0.2f);
  for (int i = 0; i < 4000; ++i) {
    float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim];
    for (int k = kRoll; k <= kYaw; ++k) x[k] = ang(rng);
    u[kThrust] = thr(rng);
    a.derivative(x, u, xd);
    const double in[4] = {x[kRoll], x[kPitch], x[kYaw], u[kThrust]};
    const double y[3] = {xd[kVx] + noise(rng), xd[kVy] + noise(rng), xd[kVz] + noise(rng)};
    REQUIRE(d.model.update(std::span<const double>(in, 4), y) == Status::kOk);
  }
  LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
  MESSAGE("LWPR receptive fields " << r.flat4->n_rf[0] << "/" << r.flat4->n_rf[1] << "/"
                                   << r.flat4->n_rf[2]);
  return r;
}

TEST_CASE("emulated fast kernel: analytic model, bit-identical to the CPU backend") {
  for (int rpb : {3, 1}) {
    CAPTURE(rpb);
    CHECK(mismatches(AnalyticModel{}, config(300, 1, SubrolloutVariance::kAuto), rpb, 3) == 0);
  }
}

TEST_CASE("emulated fast kernel: LWPR mean (the CPU's tile path), bit-identical") {
  const LwprRolloutModel r = paper_model();
  for (int rpb : {8, 3}) {
    CAPTURE(rpb);
    CHECK(mismatches(r.model4, config(300, 1, SubrolloutVariance::kAuto), rpb, 3) == 0);
  }
}

TEST_CASE("emulated fast kernel: LWPR sub-rollouts, both variances, bit-identical") {
  const LwprRolloutModel r = paper_model();
  const struct {
    int m;
    SubrolloutVariance v;
    int rpb;
  } cases[] = {{1, SubrolloutVariance::kMixture, 8},    {4, SubrolloutVariance::kMixture, 2},
               {4, SubrolloutVariance::kConfidence, 2}, {5, SubrolloutVariance::kMixture, 1},
               {8, SubrolloutVariance::kConfidence, 1}, {32, SubrolloutVariance::kMixture, 1}};
  for (const auto& c : cases) {
    CAPTURE(c.m);
    CAPTURE(to_string(c.v));
    CHECK(mismatches(r.model4, config(c.m == 32 ? 100 : 300, c.m, c.v), c.rpb, 2) == 0);
  }
}

}  // namespace
}  // namespace pi2rh
