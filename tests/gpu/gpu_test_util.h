// Shared set-up of the GPU tests (label "gpu"): the task, configs and states both backends plan
// from, small LWPR models, and the CPU-against-CUDA comparison over several plan() calls.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "control/distance_field.h"
#include "control/sampling_optimizer.h"
#include "control/task.h"
#include "gpu/cuda_optimizer.h"
#include "learning/lwpr.h"
#include "learning/lwpr_flat_export.h"
#include "models/analytic_model.h"
#include "models/lwpr_model.h"

namespace pi2rh::gpu_test {

// The paper's arena layout (configs/tasks/paper.yaml, abridged), with the control-cost term on so
// that it is compared too.
inline Task test_task() {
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

inline OptimizerConfig test_config(std::uint64_t seed, CudaKernel kernel = CudaKernel::kAuto) {
  OptimizerConfig c;
  c.rollouts = 1000;  // not a multiple of the CPU's 32-rollout tile: its padding must not count
  c.horizon = 50;
  c.iterations = 2;
  c.seed = seed;
  c.threads = 2;
  c.cuda_kernel = kernel;
  return c;
}

// test_config plus the default controller's additions (configs/controllers/default.yaml) on a short
// stall timer: with weighting w, the terminal cost, and the stall exploration, which the states of
// state_at() switch on for some plan() calls and off for others (they gain 0.1 m on the goal every
// 5 calls; stalled from 40 ms without progress).
inline OptimizerConfig guided(OptimizerConfig c, Weighting w = Weighting::kPerStep) {
  c.weighting = w;
  c.terminal_weight = 30.f;
  c.stall_time_s = 0.04f;
  c.stall_progress_m = 0.1f;
  c.stall_noise_scale = 2.f;
  c.stall_terminal_scale = 3.f;
  return c;
}

// The state of plan() call i: the vehicle moving away from the first waypoint, 20 ms apart (one
// rollout step: the warm start shifts by one each call).
inline Stamped<State> state_at(int i) {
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

inline Goal goal_of(const Task& t) {
  Goal g;
  for (int i = 0; i < 3; ++i) g.position_m[i] = t.waypoints_m[1][i];
  return g;
}

// A small LWPR model of the analytic accelerations with noisy targets (so its receptive fields
// carry a predictive variance); inputs "roll,pitch,yaw,thrust" (the paper's) or with velocities.
template <class Flat>
std::unique_ptr<Flat> train_flat(const char* inputs, LwprInputSet* set) {
  const bool wide = std::string(inputs).find("vx") != std::string::npos;
  LwprInputSet s;
  s.n = wide ? 7 : 4;
  Lwpr lwpr;
  LwprConfig cfg;
  cfg.n_in = s.n;
  cfg.n_out = 3;
  cfg.init_D_spherical = wide ? 0.15 : 8.0;
  cfg.init_alpha = 50.0;
  cfg.w_gen = 0.2;
  cfg.norm_in.assign(static_cast<size_t>(s.n), 1.0);
  cfg.norm_in[3] = 0.2;
  REQUIRE(lwpr.configure(cfg) == Status::kOk);
  AnalyticModel model;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(0.15f, 0.45f), vel(-1.f, 1.f);
  std::normal_distribution<float> noise(0.f, 0.2f);
  for (int i = 0; i < (wide ? 3000 : 5000); ++i) {
    float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim], f[kMaxLwprInputs];
    x[kRoll] = ang(rng);
    x[kPitch] = ang(rng);
    x[kYaw] = ang(rng);
    for (int k = kVx; k <= kVz; ++k) x[k] = vel(rng);
    u[kThrust] = thr(rng);
    model.derivative(x, u, xd);
    lwpr_features(s, x, u, f);
    double in[kMaxLwprInputs];
    for (int k = 0; k < s.n; ++k) in[k] = f[k];
    const double y[3] = {xd[kVx] + noise(rng), xd[kVy] + noise(rng), xd[kVz] + noise(rng)};
    REQUIRE(lwpr.update(std::span<const double>(in, static_cast<size_t>(s.n)), y) == Status::kOk);
  }
  auto flat = std::make_unique<Flat>();
  REQUIRE(export_lwpr_flat(lwpr, *flat) == Status::kOk);
  *set = s;
  return flat;
}

inline bool gpu_present() {
  std::string why;
  const bool ok = cuda_backend_available(&why);
  if (!ok) MESSAGE(why);
  return ok;
}

struct Worst {
  double cost_rel = 0, plan_abs = 0;
  long cost_mismatches = 0;  // costs not bit-identical
  int stalled_plans = 0;     // plan() calls with the stall exploration on (CPU side)
};

// The CPU side of a comparison: the navigation cost with the terminal cost's distance fields
// attached when the config asks for it (as control/cpu_optimizer.cc builds it).
struct CpuSide {
  std::vector<DistanceField> fields;
  NavigationCost cost;
  CpuSide(const Task& task, const OptimizerConfig& cfg) : cost{task.cost, task.arena, Goal{}} {
    if (cfg.terminal_weight > 0.f) {
      REQUIRE(build_waypoint_fields(task, cfg.terminal_grid_m, cfg.terminal_clearance_m, &fields)
                  .empty());
      attach_fields(task, fields, cfg.terminal_weight, &cost);
    }
  }
};

// Runs `calls` plan() calls on both backends from the same config and returns the worst
// differences (costs relative, plan absolute). *kernel: the CUDA kernel that ran.
template <class Model>
Worst compare_backends(const Model& model, const OptimizerConfig& cfg, int calls,
                       std::string* kernel = nullptr) {
  const Task task = test_task();
  const CpuSide side(task, cfg);
  SamplingOptimizer<Model, NavigationCost> cpu;
  REQUIRE(cpu.configure(cfg, model, side.cost).empty());
  std::string err;
  auto gpu = make_cuda_optimizer(cfg, model, task, &err);
  REQUIRE_MESSAGE(gpu != nullptr, err);
  if (kernel) *kernel = gpu->kernel_name();
  Worst w;
  std::vector<float> gc(static_cast<size_t>(cfg.rollouts));
  for (int i = 0; i < calls; ++i) {
    Stamped<Plan> pc, pg;
    REQUIRE(cpu.plan(state_at(i), goal_of(task), &pc) == Status::kOk);
    REQUIRE(gpu->plan(state_at(i), goal_of(task), &pg) == Status::kOk);
    REQUIRE(gpu->download_costs(gc.data(), cfg.rollouts) == Status::kOk);
    w.stalled_plans += cpu.terminal_scale() != 1.f ? 1 : 0;
    double call_worst = 0;
    for (int k = 0; k < cfg.rollouts; ++k) {
      const double c = cpu.costs()[k], g = gc[static_cast<size_t>(k)];
      REQUIRE(std::isfinite(c));
      w.cost_mismatches += cpu.costs()[k] != gc[static_cast<size_t>(k)];
      call_worst = std::max(call_worst, std::abs(c - g) / std::max(1e-30, std::abs(c)));
    }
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

}  // namespace pi2rh::gpu_test
