// The CUDA backend against its CPU twin (control/sampling_optimizer.h, itself checked against a
// double-precision reference in tests/control): the same seed gives the same rollout costs and the
// same plans, for the analytic model and an LWPR mean model, over several plan() calls with a warm
// start; reproducible for a seed; an injected CUDA failure becomes Status::kDeviceError and a
// later plan works; no allocation in plan(). Runs on the GPU machine only (label "gpu").
#include "gpu/cuda_optimizer.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "control/sampling_optimizer.h"
#include "control/task.h"
#include "learning/lwpr.h"
#include "learning/lwpr_flat_export.h"
#include "models/analytic_model.h"
#include "models/lwpr_model.h"
#include "tests/common/alloc_counter.h"

namespace pi2rh {
namespace {

// The paper's arena layout (configs/tasks/paper.yaml, abridged), with the control-cost term on so
// that it is compared too.
Task test_task() {
  Task t;
  t.arena.n_obstacles = 3;
  const float ox[3] = {0.36f, 0.36f, 1.61f}, oy[3] = {-1.92f, -0.48f, 0.23f};
  for (int i = 0; i < 3; ++i) {
    t.arena.obs_x_m[i] = ox[i];
    t.arena.obs_y_m[i] = oy[i];
    t.arena.obs_radius_m[i] = 0.1f;
  }
  t.cost.control_cost_scale = 0.5f;
  t.n_waypoints = 2;
  const float w[2][3] = {{-1.0f, -1.0f, 1.0f}, {1.5f, 1.0f, 1.2f}};
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) t.waypoints_m[i][j] = w[i][j];
  return t;
}

OptimizerConfig test_config(std::uint64_t seed) {
  OptimizerConfig c;
  c.rollouts = 1000;  // not a multiple of the CPU's 32-rollout tile: its padding must not count
  c.horizon = 50;
  c.iterations = 2;
  c.seed = seed;
  c.threads = 2;
  return c;
}

// The state of plan() call i: the vehicle moving away from the first waypoint, 20 ms apart (one
// rollout step: the warm start shifts by one each call).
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

Goal goal_of(const Task& t) {
  Goal g;
  for (int i = 0; i < 3; ++i) g.position_m[i] = t.waypoints_m[1][i];
  return g;
}

struct Worst {
  double cost_rel = 0, plan_abs = 0;
};

// Runs `calls` plan() calls on both backends and returns the worst differences.
template <class Model>
Worst compare_backends(const Model& model, int calls) {
  const Task task = test_task();
  const OptimizerConfig cfg = test_config(11);
  SamplingOptimizer<Model, NavigationCost> cpu;
  REQUIRE(cpu.configure(cfg, model, NavigationCost{task.cost, task.arena, Goal{}}).empty());
  std::string err;
  auto gpu = make_cuda_optimizer(cfg, model, task, &err);
  REQUIRE_MESSAGE(gpu != nullptr, err);
  Worst w;
  std::vector<float> gc(static_cast<size_t>(cfg.rollouts));
  for (int i = 0; i < calls; ++i) {
    Stamped<Plan> pc, pg;
    REQUIRE(cpu.plan(state_at(i), goal_of(task), &pc) == Status::kOk);
    REQUIRE(gpu->plan(state_at(i), goal_of(task), &pg) == Status::kOk);
    REQUIRE(gpu->download_costs(gc.data(), cfg.rollouts) == Status::kOk);
    double call_worst = 0;
    for (int k = 0; k < cfg.rollouts; ++k) {
      const double c = cpu.costs()[k], g = gc[static_cast<size_t>(k)];
      REQUIRE(std::isfinite(c));
      call_worst = std::max(call_worst, std::abs(c - g) / std::max(1e-30, std::abs(c)));
    }
    MESSAGE("plan() call " << i << ": worst cost relative difference " << call_worst);
    w.cost_rel = std::max(w.cost_rel, call_worst);
    REQUIRE(pg.value.steps == cfg.horizon);
    CHECK(pg.value.t0_ns == pc.value.t0_ns);
    for (int t = 0; t < cfg.horizon; ++t) {
      for (int c = 0; c < kControlDim; ++c)
        w.plan_abs = std::max(w.plan_abs, std::abs(double(pc.value.u[t][c]) - pg.value.u[t][c]));
    }
    CHECK(gpu->stats().shift_steps == cpu.stats().shift_steps);
    // The statistics are sums in another order (double on the device): float rounding only.
    CHECK(gpu->stats().min_cost == doctest::Approx(cpu.stats().min_cost).epsilon(1e-4));
    CHECK(gpu->stats().effective_samples ==
          doctest::Approx(cpu.stats().effective_samples).epsilon(1e-3));
  }
  return w;
}

// A small LWPR model of the analytic accelerations (the paper's inputs phi, theta, psi, F).
std::unique_ptr<LwprFlatQuad4> train_flat() {
  Lwpr lwpr;
  LwprConfig cfg;
  cfg.n_in = 4;
  cfg.n_out = 3;
  cfg.init_D_spherical = 8.0;
  cfg.init_alpha = 50.0;
  cfg.w_gen = 0.2;
  cfg.norm_in = {1.0, 1.0, 1.0, 0.2};
  REQUIRE(lwpr.configure(cfg) == Status::kOk);
  AnalyticModel model;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(0.15f, 0.45f);
  for (int i = 0; i < 5000; ++i) {
    float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim];
    x[kRoll] = ang(rng);
    x[kPitch] = ang(rng);
    x[kYaw] = ang(rng);
    u[kThrust] = thr(rng);
    model.derivative(x, u, xd);
    const double in[4] = {x[kRoll], x[kPitch], x[kYaw], u[kThrust]};
    const double y[3] = {xd[kVx], xd[kVy], xd[kVz]};
    REQUIRE(lwpr.update(in, y) == Status::kOk);
  }
  auto flat = std::make_unique<LwprFlatQuad4>();
  REQUIRE(export_lwpr_flat(lwpr, *flat) == Status::kOk);
  return flat;
}

bool gpu_present() {
  std::string why;
  const bool ok = cuda_backend_available(&why);
  if (!ok) MESSAGE(why);
  return ok;
}

// The first iteration of the first plan() starts both backends from the same hover nominal, and
// every rollout rounds the same operations in the same order on both sides (shared headers, no
// FMA contraction on the device): its costs must be bit-identical. Later iterations differ only
// through the update's and the normalizer's summation order (a few float ulps of the plan).
template <class Model>
int first_iteration_mismatches(const Model& model) {
  const Task task = test_task();
  OptimizerConfig cfg = test_config(13);
  cfg.iterations = 1;
  SamplingOptimizer<Model, NavigationCost> cpu;
  REQUIRE(cpu.configure(cfg, model, NavigationCost{task.cost, task.arena, Goal{}}).empty());
  std::string err;
  auto gpu = make_cuda_optimizer(cfg, model, task, &err);
  REQUIRE_MESSAGE(gpu != nullptr, err);
  Stamped<Plan> pc, pg;
  REQUIRE(cpu.plan(state_at(0), goal_of(task), &pc) == Status::kOk);
  REQUIRE(gpu->plan(state_at(0), goal_of(task), &pg) == Status::kOk);
  std::vector<float> gc(static_cast<size_t>(cfg.rollouts));
  REQUIRE(gpu->download_costs(gc.data(), cfg.rollouts) == Status::kOk);
  int mismatches = 0;
  for (int k = 0; k < cfg.rollouts; ++k) mismatches += cpu.costs()[k] != gc[static_cast<size_t>(k)];
  return mismatches;
}

TEST_CASE("first-iteration rollout costs are bit-identical on both backends") {
  REQUIRE(gpu_present());
  CHECK(first_iteration_mismatches(AnalyticModel{}) == 0);
  const auto flat = train_flat();
  LwprModel4 model;
  model.flat = flat.get();
  CHECK(first_iteration_mismatches(model) == 0);
}

// Tolerances of the issue (1e-4 relative on costs, 1e-4 absolute on the plan): both sides round
// the same operations (no FMA contraction on the device); what remains is the update's sum order
// (a 256-thread tree on the device, 16 lanes per block on the CPU) and the normalizer's, a few
// float ulps that 2 iterations x 4 calls carry forward through the dynamics (measured on an H100:
// analytic 6e-7, LWPR mean 9.9e-5 on the costs after 4 calls; see gpu/PERF.md).
TEST_CASE("CUDA and CPU backends agree: analytic model") {
  REQUIRE(gpu_present());
  const Worst w = compare_backends(AnalyticModel{}, 4);
  MESSAGE("analytic: worst cost relative difference " << w.cost_rel << ", worst plan difference "
                                                      << w.plan_abs);
  CHECK(w.cost_rel < 1e-4);
  CHECK(w.plan_abs < 1e-4);
}

TEST_CASE("CUDA and CPU backends agree: LWPR mean model (tile path)") {
  REQUIRE(gpu_present());
  const auto flat = train_flat();
  LwprModel4 model;
  model.flat = flat.get();
  REQUIRE(model.is_tile_capable());
  MESSAGE("LWPR receptive fields: " << flat->n_rf[0] << ", " << flat->n_rf[1] << ", "
                                    << flat->n_rf[2]);
  const Worst w = compare_backends(model, 4);
  MESSAGE("LWPR mean: worst cost relative difference " << w.cost_rel << ", worst plan difference "
                                                       << w.plan_abs);
  CHECK(w.cost_rel < 1e-4);
  CHECK(w.plan_abs < 1e-4);
}

TEST_CASE("CUDA backend is reproducible for a seed and depends on it") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  std::string err;
  auto a = make_cuda_optimizer(test_config(3), AnalyticModel{}, task, &err);
  auto b = make_cuda_optimizer(test_config(3), AnalyticModel{}, task, &err);
  auto c = make_cuda_optimizer(test_config(4), AnalyticModel{}, task, &err);
  REQUIRE(a);
  REQUIRE(b);
  REQUIRE(c);
  bool same_ab = true, same_ac = true;
  for (int i = 0; i < 3; ++i) {
    Stamped<Plan> pa, pb, pc;
    REQUIRE(a->plan(state_at(i), goal_of(task), &pa) == Status::kOk);
    REQUIRE(b->plan(state_at(i), goal_of(task), &pb) == Status::kOk);
    REQUIRE(c->plan(state_at(i), goal_of(task), &pc) == Status::kOk);
    for (int t = 0; t < 50; ++t) {
      for (int ch = 0; ch < kControlDim; ++ch) {
        same_ab &= pa.value.u[t][ch] == pb.value.u[t][ch];  // bit-identical: fixed orders
        same_ac &= pa.value.u[t][ch] == pc.value.u[t][ch];
      }
    }
  }
  CHECK(same_ab);
  CHECK_FALSE(same_ac);
}

TEST_CASE("an injected CUDA launch failure is kDeviceError and the next plan works") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  std::string err;
  auto o = make_cuda_optimizer(test_config(5), AnalyticModel{}, task, &err);
  REQUIRE(o);
  Stamped<Plan> p;
  REQUIRE(o->plan(state_at(0), goal_of(task), &p) == Status::kOk);
  Stamped<Plan> untouched;
  untouched.value.steps = -7;  // a sentinel plan() must not overwrite on failure
  o->fail_next_launch_for_test();
  CHECK(o->plan(state_at(1), goal_of(task), &untouched) == Status::kDeviceError);
  CHECK(untouched.value.steps == -7);
  CHECK(o->stats().device_errors == 1);
  CHECK(o->stats().plans == 1);
  Stamped<Plan> after;
  REQUIRE(o->plan(state_at(2), goal_of(task), &after) == Status::kOk);
  CHECK(after.value.steps == 50);
  bool finite = true;
  for (int t = 0; t < 50; ++t)
    for (int c = 0; c < kControlDim; ++c) finite &= std::isfinite(after.value.u[t][c]);
  CHECK(finite);
  // The failure reset the warm start: the next plan started from hover, so no shift was applied.
  CHECK(o->stats().shift_steps == 0);
  CHECK(o->stats().plans == 2);
}

TEST_CASE("CUDA plan() reports a non-finite state and a bad lambda like the CPU backend") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  std::string err;
  OptimizerConfig cfg = test_config(6);
  cfg.iterations = 3;
  auto o = make_cuda_optimizer(cfg, AnalyticModel{}, task, &err);
  REQUIRE(o);
  Stamped<State> s = state_at(0);
  s.value[kPz] = NAN;
  Stamped<Plan> p;
  CHECK(o->plan(s, goal_of(task), &p) == Status::kNonFinite);
  // Every rollout cost NaN (a NaN goal): no usable weights, kNonFinite, and the optimizer recovers.
  Goal bad = goal_of(task);
  bad.position_m[0] = NAN;
  CHECK(o->plan(state_at(0), bad, &p) == Status::kNonFinite);
  CHECK(o->stats().failed_plans == 1);
  CHECK(o->plan(state_at(1), goal_of(task), &p) == Status::kOk);
}

TEST_CASE("CUDA plan() allocates nothing after the first call") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  std::string err;
  auto o = make_cuda_optimizer(test_config(8), AnalyticModel{}, task, &err);
  REQUIRE(o);
  Stamped<Plan> p;
  // The first call loads the kernels (CUDA's lazy module loading may allocate): not counted.
  REQUIRE(o->plan(state_at(0), goal_of(task), &p) == Status::kOk);
  Status st[5];
  const long before = test::allocations();
  for (int i = 0; i < 5; ++i) st[i] = o->plan(state_at(1 + i), goal_of(task), &p);
  const long allocated = test::allocations() - before;
  for (Status s : st) CHECK(s == Status::kOk);
  CHECK(allocated == 0);
}

}  // namespace
}  // namespace pi2rh
