// The CUDA backend's kernels emulated on the host, against the CPU backend: the fast kernel's
// phases (gpu/fast_rollout.h) run thread after thread and phase after phase, as the threads of a
// block run them between barriers; the plain kernels' per-thread functions (gpu/plain_rollout.h)
// likewise, block after block; the device block filled by the backend's own host code
// (gpu/plan_inputs.h: state, goal and its distance field, the stall exploration's noise std and
// terminal factor); the weighted update in the device kernels' order (block_partial, lane_tree,
// step t's weight row under per-step weighting). The weights by pi2_normalized_weights inline,
// as the CPU backend computes them (control/pi2_weighting.h; the device's differ only in the
// double sum's order, checked on the GPU by tests/gpu/cuda_optimizer_test.cc). Both kernels must
// give the CPU's costs, cost-to-go rows and plans bit for bit: analytic, LWPR mean, sub-rollouts
// with either sigma^2, M from 1 to 32, several rollouts per block and one; total and per-step
// weighting, with the terminal cost and the stall exploration. Needs no GPU (no label).
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "control/distance_field.h"
#include "control/sampling_optimizer.h"
#include "control/task.h"
#include "control/warm_start.h"
#include "gpu/fast_rollout.h"
#include "gpu/plain_rollout.h"
#include "gpu/plan_inputs.h"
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
  // Waypoints for the terminal cost's distance fields; the plans fly towards the second.
  t.n_waypoints = 2;
  const float w[2][3] = {{-1.0f, -1.0f, 1.0f}, {1.5f, 1.0f, 1.2f}};
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) t.waypoints_m[i][j] = w[i][j];
  return t;
}

Goal test_goal() {
  Goal g;
  g.position_m[0] = 1.5f;
  g.position_m[1] = 1.0f;
  g.position_m[2] = 1.2f;
  return g;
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

enum class Kernel { kFast, kPlain };
const char* name(Kernel k) { return k == Kernel::kFast ? "fast" : "plain"; }

// The host side of CudaOptimizerT::plan() (gpu/plan_inputs.h fills the device block, the stall
// watch included) with the rollout kernel (the fast kernel's phases, or the plain kernels'
// per-thread functions of gpu/plain_rollout.h), the weights and the update kernels emulated.
template <class Model>
class Emulator {
 public:
  Emulator(const OptimizerConfig& cfg, const Model& model, const NavigationCost& cost,
           Kernel kernel, int rpb)
      : cfg_(cfg), model_(model), cost_(cost), kernel_(kernel), rpb_(rpb) {
    if constexpr (cuda::kIsLwpr<Model>) {
      model_.variance = cfg.effective_variance() == SubrolloutVariance::kConfidence
                            ? LwprVariance::kConfidence
                            : LwprVariance::kMixture;
    }
    inputs_.configure(cfg, model_.params(), cost);
    warm_.reset(model_.params().hover_thrust_n());
    const size_t k = static_cast<size_t>(cfg.rollouts), t = static_cast<size_t>(cfg.horizon);
    p_ = 1;
    while (p_ < cfg.subrollouts) p_ *= 2;
    eps_.assign(t * kControlDim * k, 0.f);
    cost_out_.assign(k, 0.f);
    w_.assign(k, 0.f);
    if (per_step()) {
      step_cost_.assign(t * k, 0.f);
      step_w_.assign(t * k, 0.f);
      sub_step_.assign(t * k * static_cast<size_t>(p_), 0.f);
    }
  }

  void plan(const Stamped<State>& s, const Goal& goal, Stamped<Plan>* out) {
    const TimeNs dt_ns = s_to_ns(cfg_.dt_s);
    warm_.shift(s.measured_ns, dt_ns, cfg_.horizon, model_.params().hover_thrust_n());
    inputs_.fill(s, goal, warm_, counter_, &blk_);
    counter_ += static_cast<std::uint32_t>(cfg_.iterations);
    for (int it = 0; it < cfg_.iterations; ++it) {
      if (kernel_ == Kernel::kFast) {
        fast_rollouts(it);
      } else {
        plain_rollouts(it);
      }
      // Inline, as SamplingOptimizer::iterate() weighs (compute_weights in optimizer.cc may be
      // built with other flags and round differently).
      REQUIRE(pi2_normalized_weights(cost_out_.data(), cfg_.rollouts, cfg_.lambda, w_.data()) >
              0.f);
      if (per_step()) {
        const size_t k = static_cast<size_t>(cfg_.rollouts);
        for (int t = 0; t < cfg_.horizon; ++t)
          pi2_normalized_weights(&step_cost_[t * k], cfg_.rollouts, cfg_.lambda, &step_w_[t * k],
                                 false);
      }
      update();
    }
    for (int t = 0; t < cfg_.horizon; ++t)
      for (int c = 0; c < kControlDim; ++c) warm_.nominal[t][c] = blk_.nominal[t][c];
    warm_.emit(s.measured_ns, dt_ns, cfg_.horizon, out);
  }

  const std::vector<float>& costs() const { return cost_out_; }
  // Step t's cost-to-go of rollout k in the last iteration (per-step weighting).
  float cost_to_go(int t, int k) const {
    return step_cost_[static_cast<size_t>(t) * static_cast<size_t>(cfg_.rollouts) +
                      static_cast<size_t>(k)];
  }
  const DevBlock& block() const { return blk_; }

 private:
  bool per_step() const { return cfg_.weighting == Weighting::kPerStep; }

  cuda::RolloutArgs rollout_args() const {
    cuda::RolloutArgs a{};
    a.k = cfg_.rollouts;
    a.t_n = cfg_.horizon;
    a.hold = cfg_.noise_hold_steps;
    a.m_n = cfg_.subrollouts;
    a.dt = cfg_.dt_s;
    a.hover[kThrust] = model_.params().hover_thrust_n();
    a.lam_ctrl = cfg_.lambda * cost_.control_cost_scale();
    return a;
  }

  void fast_rollouts(int it) {
    FastArgs a{};
    a.r = rollout_args();
    a.rpb = rpb_;
    a.p = p_;
    a.sampled = cfg_.samples_model() ? 1 : 0;
    a.tile_order = cuda::kIsLwpr<Model> && !cfg_.samples_model() ? 1 : 0;
    a.per_step = per_step() ? 1 : 0;
    a.terminal_weight = cost_.terminal_weight;
    a.cost = cost_.params;
    a.arena = cost_.arena;
    std::vector<float> sm(cuda::fast_smem_floats(rpb_, cfg_.horizon, cfg_.subrollouts, p_));
    const int blocks = (cfg_.rollouts + rpb_ - 1) / rpb_;
    const int nt = cuda::kFastThreads;
    const std::uint32_t stream = blk_.stream[it];
    for (int b = 0; b < blocks; ++b) {
      // Stale values from the previous block, as shared memory would hold them.
      const FastView v = cuda::fast_view(sm.data(), a, b);
      for (int tid = 0; tid < nt; ++tid)
        cuda::fast_controls(model_, a, &blk_, stream, v, eps_.data(), tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_attitude(model_, a, &blk_, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_accelerations(model_, a, v, tid, nt);
      if (a.sampled)
        for (int tid = 0; tid < nt; ++tid) cuda::fast_noise(a, stream, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_motion(a, &blk_, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid)
        cuda::fast_step_costs(a, a.cost, a.arena, &blk_, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) cuda::fast_sub_costs(a, a.cost, v, tid, nt);
      for (int tid = 0; tid < nt; ++tid) {
        cuda::fast_rollout_costs(a, v, cost_out_.data(), tid, nt);
        if (a.per_step) cuda::fast_step_cost_to_go(a, v, step_cost_.data(), tid, nt);
      }
    }
  }

  // rollout_kernel (tile or step path, as CudaOptimizerT::launch_rollouts picks) or
  // sampled_kernel, block after block, phase after phase.
  void plain_rollouts(int it) {
    const cuda::RolloutArgs a = rollout_args();
    NavigationCost cost = cost_;
    cuda::plan_cost(&cost, &blk_);
    float* step_cost = per_step() ? step_cost_.data() : nullptr;
    if (cfg_.samples_model()) {
      if constexpr (Model::kNoiseDim > 0) {
        float* sub_step = per_step() ? sub_step_.data() : nullptr;
        const int bd = cuda::kRolloutBlock;
        const int blocks = (cfg_.rollouts * p_ + bd - 1) / bd;
        float s_cost[cuda::kRolloutBlock];
        for (int b = 0; b < blocks; ++b) {
          for (int tid = 0; tid < bd; ++tid)
            s_cost[tid] = cuda::plain_sub_rollout(model_, cost, a, p_, &blk_, it, b * bd + tid,
                                                  eps_.data(), sub_step);
          for (int tid = 0; tid < bd; ++tid)
            cuda::plain_sub_finish(a, p_, b, bd, tid, s_cost, sub_step, cost_out_.data(),
                                   step_cost);
        }
      }
      return;
    }
    bool tile = false;
    if constexpr (cuda::kIsLwpr<Model>) tile = model_.is_tile_capable();
    for (int k = 0; k < cfg_.rollouts; ++k) {
      if (tile) {
        if constexpr (cuda::kIsLwpr<Model>)
          cuda::plain_rollout<Model, true>(model_, cost, a, &blk_, it, k, eps_.data(),
                                           cost_out_.data(), step_cost);
      } else {
        cuda::plain_rollout<Model, false>(model_, cost, a, &blk_, it, k, eps_.data(),
                                          cost_out_.data(), step_cost);
      }
    }
  }

  // update_kernel / update_partials_kernel + update_finish_kernel: step t's weight row.
  void update() {
    const int n = cfg_.rollouts, nb = (n + cuda::kUpdateBlock - 1) / cuda::kUpdateBlock;
    for (int t = 0; t < cfg_.horizon; ++t) {
      const float* w =
          per_step() ? &step_w_[static_cast<size_t>(t) * static_cast<size_t>(n)] : w_.data();
      float u[kControlDim];
      for (int c = 0; c < kControlDim; ++c) {
        float lanes[cuda::kLanes];
        for (int l = 0; l < cuda::kLanes; ++l) {
          float lane = 0.f;
          for (int b = 0; b < nb; ++b) lane += cuda::block_partial(eps_.data(), w, n, t, c, l, b);
          lanes[l] = lane;
        }
        u[c] = blk_.nominal[t][c] + cuda::lane_tree(lanes);
      }
      clamp_control(model_.params(), u);
      for (int c = 0; c < kControlDim; ++c) blk_.nominal[t][c] = u[c];
    }
  }

  OptimizerConfig cfg_;
  Model model_;
  NavigationCost cost_;
  Kernel kernel_;
  int rpb_;
  int p_ = 1;
  std::uint32_t counter_ = 0;
  WarmStart warm_;
  cuda::PlanInputs inputs_;
  DevBlock blk_{};
  std::vector<float> eps_, cost_out_, w_, step_cost_, step_w_, sub_step_;
};

struct Mismatch {
  long costs = 0, plans = 0, cost_to_go = 0, exploration = 0;
  int stalled_plans = 0;  // plans the stall exploration was on for (CPU side)
  long total() const { return costs + plans + cost_to_go + exploration; }
};

// Plans `calls` times on the CPU backend and the emulated kernel; counts the costs, plan entries,
// cost-to-go entries (per-step weighting) and exploration scalars that are not bit-identical.
template <class Model>
Mismatch compare(const Model& model, const OptimizerConfig& cfg, Kernel kernel, int rpb,
                 int calls) {
  const Task task = test_task();
  NavigationCost cost{task.cost, task.arena, Goal{}};
  std::vector<DistanceField> fields;
  if (cfg.terminal_weight > 0.f) {
    REQUIRE(build_waypoint_fields(task, cfg.terminal_grid_m, cfg.terminal_clearance_m, &fields)
                .empty());
    attach_fields(task, fields, cfg.terminal_weight, &cost);
  }
  SamplingOptimizer<Model, NavigationCost> cpu;
  REQUIRE(cpu.configure(cfg, model, cost).empty());
  Emulator<Model> emu(cfg, model, cost, kernel, rpb);
  const Goal goal = test_goal();
  NavigationCost probe = cost;
  probe.set_goal(goal);
  REQUIRE((probe.active.d != nullptr) == (cfg.terminal_weight > 0.f));
  Mismatch bad;
  for (int i = 0; i < calls; ++i) {
    Stamped<Plan> pc, pe;
    REQUIRE(cpu.plan(state_at(i), goal, &pc) == Status::kOk);
    emu.plan(state_at(i), goal, &pe);
    for (int k = 0; k < cfg.rollouts; ++k) {
      REQUIRE(std::isfinite(cpu.costs()[k]));
      bad.costs += cpu.costs()[k] != emu.costs()[static_cast<size_t>(k)];
    }
    for (int t = 0; t < cfg.horizon; ++t)
      for (int c = 0; c < kControlDim; ++c) bad.plans += pc.value.u[t][c] != pe.value.u[t][c];
    if (cfg.weighting == Weighting::kPerStep) {
      for (int t = 0; t < cfg.horizon; ++t)
        for (int k = 0; k < cfg.rollouts; ++k)
          bad.cost_to_go += cpu.cost_to_go(t)[k] != emu.cost_to_go(t, k);
    }
    for (int c = 0; c < kControlDim; ++c)
      bad.exploration += cpu.sampled_noise_std()[c] != emu.block().sd[c];
    bad.exploration += cpu.terminal_scale() != emu.block().terminal_scale;
    bad.stalled_plans += cpu.terminal_scale() != 1.f ? 1 : 0;
  }
  return bad;
}

// The bit-identity count of the original tests (costs and plans).
template <class Model>
long mismatches(const Model& model, const OptimizerConfig& cfg, int rpb, int calls,
                Kernel kernel = Kernel::kFast) {
  return compare(model, cfg, kernel, rpb, calls).total();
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

// --- per-step weighting, terminal cost, stall exploration
// -----------------------------------------

// The default controller's additions (configs/controllers/default.yaml) on a short stall timer:
// the test's states gain 0.1 m on the goal every 5 calls, so the exploration is on for some plans
// and off for others.
OptimizerConfig guided(OptimizerConfig c, Weighting w) {
  c.weighting = w;
  c.terminal_weight = 30.f;
  c.stall_time_s = 0.04f;
  c.stall_progress_m = 0.1f;
  c.stall_noise_scale = 2.f;
  c.stall_terminal_scale = 3.f;
  return c;
}

void check_guided(const Mismatch& m, int calls) {
  CHECK(m.costs == 0);
  CHECK(m.plans == 0);
  CHECK(m.cost_to_go == 0);
  CHECK(m.exploration == 0);
  CHECK(m.stalled_plans > 0);
  CHECK(m.stalled_plans < calls);
}

TEST_CASE("emulated kernels: per_step, terminal cost and stall, analytic and LWPR mean") {
  const LwprRolloutModel r = paper_model();
  const int calls = 6;
  for (Weighting w : {Weighting::kPerStep, Weighting::kTotal}) {
    CAPTURE(to_string(w));
    const OptimizerConfig c = guided(config(300, 1, SubrolloutVariance::kAuto), w);
    for (Kernel kernel : {Kernel::kFast, Kernel::kPlain}) {
      CAPTURE(name(kernel));
      check_guided(compare(AnalyticModel{}, c, kernel, 3, calls), calls);
      check_guided(compare(r.model4, c, kernel, 8, calls), calls);
    }
  }
}

TEST_CASE("emulated kernels: per_step, terminal cost and stall on LWPR sub-rollouts") {
  const LwprRolloutModel r = paper_model();
  const struct {
    int m;
    SubrolloutVariance v;
    int rpb;
    Weighting w;
  } cases[] = {{4, SubrolloutVariance::kMixture, 2, Weighting::kPerStep},
               {5, SubrolloutVariance::kConfidence, 1, Weighting::kPerStep},
               {1, SubrolloutVariance::kMixture, 8, Weighting::kPerStep},
               {4, SubrolloutVariance::kMixture, 2, Weighting::kTotal}};
  const int calls = 6;
  for (const auto& c : cases) {
    CAPTURE(c.m);
    CAPTURE(to_string(c.v));
    CAPTURE(to_string(c.w));
    for (Kernel kernel : {Kernel::kFast, Kernel::kPlain}) {
      CAPTURE(name(kernel));
      check_guided(compare(r.model4, guided(config(300, c.m, c.v), c.w), kernel, c.rpb, calls),
                   calls);
    }
  }
}

TEST_CASE("emulated plain kernel: analytic, LWPR mean and sub-rollouts, bit-identical") {
  const LwprRolloutModel r = paper_model();
  CHECK(mismatches(AnalyticModel{}, config(300, 1, SubrolloutVariance::kAuto), 1, 3,
                   Kernel::kPlain) == 0);
  CHECK(mismatches(r.model4, config(300, 1, SubrolloutVariance::kAuto), 1, 3, Kernel::kPlain) == 0);
  CHECK(mismatches(r.model4, config(300, 4, SubrolloutVariance::kMixture), 1, 2, Kernel::kPlain) ==
        0);
  CHECK(mismatches(r.model4, config(100, 32, SubrolloutVariance::kConfidence), 1, 2,
                   Kernel::kPlain) == 0);
}

}  // namespace
}  // namespace pi2rh
