// What the shells rely on from the CPU optimizer: plans bit-identical for any thread count,
// plans that depend on the seed, no allocation in plan() (analytic model and the LWPR tile path),
// convergence to a known optimum, and config validation against physical ranges.
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <span>
#include <string>

#include <Eigen/Dense>
#include <doctest/doctest.h>

#include "control/cpu_optimizer.h"
#include "control/sampling_optimizer.h"
#include "models/lwpr_dynamics_file.h"
#include "tests/common/alloc_counter.h"
#include "tests/control/optimizer_reference.h"

namespace pi2rh {
namespace {

using test::DoubleIntegrator;
using test::QuadraticCost;

// --- convergence -------------------------------------------------------------------------------

// Exact optimum of the finite-horizon problem by least squares (states are linear in a).
Eigen::VectorXd lq_optimum(int T, double dt, double p0, double v0, double qv, double r,
                           double* j_opt) {
  // p_{t+1} = p0 + (t+1) dt v0 + dt^2 sum_{s<t} (t-s) a_s  (explicit Euler as in step()).
  Eigen::MatrixXd A(3 * T, T);
  Eigen::VectorXd b(3 * T);
  A.setZero();
  for (int t = 0; t < T; ++t) {
    b(t) = -(p0 + (t + 1) * dt * v0);
    for (int s = 0; s < t; ++s) A(t, s) = dt * dt * (t - s);
    b(T + t) = -std::sqrt(qv) * v0;
    for (int s = 0; s <= t; ++s) A(T + t, s) = std::sqrt(qv) * dt;
    A(2 * T + t, t) = std::sqrt(r);
    b(2 * T + t) = 0.0;
  }
  const Eigen::VectorXd a = A.colPivHouseholderQr().solve(b);
  *j_opt = (A * a - b).squaredNorm();
  return a;
}

double rollout_cost(const SamplingOptimizer<DoubleIntegrator, QuadraticCost>& o, int T, float dt,
                    float p0, float v0) {
  DoubleIntegrator m;
  QuadraticCost c;
  float x[kStateDim] = {};
  x[kPx] = p0;
  x[kVx] = v0;
  double j = 0;
  for (int t = 0; t < T; ++t) {
    float u[kControlDim];
    std::memcpy(u, o.nominal(t).v, sizeof u);
    m.step(x, u, dt, nullptr);
    j += c.running(x, u, nullptr);
  }
  return j;
}

TEST_CASE("PI2 converges near the known optimum of a double integrator") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  OptimizerConfig c;
  c.rollouts = 512;
  c.horizon = 30;
  c.dt_s = 0.05f;
  c.iterations = 1;
  c.lambda = 0.05f;
  c.noise_std[0] = 0.5f;
  c.noise_std[1] = c.noise_std[2] = c.noise_std[3] = 0.f;
  c.noise_hold_steps = 1;
  c.threads = 2;
  REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
  for (int t = 0; t < c.horizon; ++t) o.set_nominal(t, Control{});
  Stamped<State> s;
  s.value[kPx] = 0.3;  // small enough that the optimum stays inside the +-6 control limit
  Stamped<Plan> p;
  double j_opt = 0;
  const Eigen::VectorXd a_opt = lq_optimum(c.horizon, c.dt_s, 0.3, 0.0, 0.1, 0.01, &j_opt);
  REQUIRE(a_opt.cwiseAbs().maxCoeff() < 6.0);
  const double j_start = rollout_cost(o, c.horizon, c.dt_s, 0.3f, 0.f);
  for (int i = 0; i < 300; ++i)
    REQUIRE(o.plan(s, Goal{}, &p) == Status::kOk);  // same stamp: no shift
  const double j = rollout_cost(o, c.horizon, c.dt_s, 0.3f, 0.f);
  MESSAGE("J start " << j_start << ", J after 300 iterations " << j << ", J* " << j_opt);
  // Sampling leaves a little noise in the plan; 3 % above the optimum is far below the start.
  CHECK(j < 1.03 * j_opt);
  CHECK(j_start > 1.5 * j_opt);
  // The first controls (the ones flown) match the optimum closely.
  CHECK(std::abs(o.nominal(0)[kCmdP] - a_opt(0)) < 0.15 * std::abs(a_opt(0)));
}

// --- determinism -------------------------------------------------------------------------------

Task one_pole_task() {
  Task task;
  task.arena.n_obstacles = 1;
  task.arena.obs_x_m[0] = 0.5f;
  task.arena.obs_y_m[0] = 0.1f;
  task.arena.obs_radius_m[0] = 0.1f;
  return task;
}

// The plans of four consecutive plan() calls toward x = 1.5 m, and the final warm start.
struct Flight {
  Stamped<Plan> plans[4];
  Control nominal[kMaxHorizon];
};

template <class Model>
Flight fly(const Model& model, int rollouts, int threads, std::uint64_t seed) {
  const Task task = one_pole_task();
  SamplingOptimizer<Model, NavigationCost> o;
  OptimizerConfig c;
  c.rollouts = rollouts;
  c.threads = threads;
  c.seed = seed;
  REQUIRE(o.configure(c, model, NavigationCost{task.cost, task.arena, Goal{}}).empty());
  Stamped<State> s;
  s.value[kPz] = 1.0;
  Goal g;
  g.position_m[0] = 1.5f;
  Flight f;
  for (Stamped<Plan>& p : f.plans) {
    s.measured_ns += 20'000'000;
    REQUIRE(o.plan(s, g, &p) == Status::kOk);
    s.value[kPx] += 0.01;  // the vehicle moves between plans
  }
  for (int t = 0; t < kMaxHorizon; ++t) f.nominal[t] = o.nominal(t);
  return f;
}

template <class Model>
void check_thread_independence(const Model& model, int rollouts) {
  CAPTURE(rollouts);
  const Flight one = fly(model, rollouts, 1, 7);
  for (int threads : {2, 3}) {
    CAPTURE(threads);
    const Flight f = fly(model, rollouts, threads, 7);
    for (int i = 0; i < 4; ++i) {
      CAPTURE(i);
      CHECK(std::memcmp(&f.plans[i], &one.plans[i], sizeof one.plans[i]) == 0);
    }
    CHECK(std::memcmp(f.nominal, one.nominal, sizeof one.nominal) == 0);
  }
}

TEST_CASE("plans are bit-identical for 1, 2 and 3 threads, K a multiple of 32 or not") {
  for (int k : {1000, 1024, 45}) check_thread_independence(AnalyticModel{}, k);
}

LwprDynamics small_lwpr() {
  // As in tests/models/lwpr_model_test.cc: a 4-input model trained on analytic accelerations
  // (a handful of receptive fields per output), full distance metrics, the Gaussian kernel the
  // tile step supports.
  LwprDynamics d;
  LwprConfig c;
  c.n_in = 4;
  c.n_out = 3;
  c.init_D_spherical = 8.0;
  c.init_alpha = 10.0;
  c.w_gen = 0.2;
  c.diag_only = false;
  REQUIRE(d.model.configure(c) == Status::kOk);
  const AnalyticModel a;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(0.2f, 0.4f);
  for (int i = 0; i < 2000; ++i) {
    float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim];
    for (int k = kRoll; k <= kYaw; ++k) x[k] = ang(rng);
    u[kThrust] = thr(rng);
    a.derivative(x, u, xd);
    const double in[4] = {x[kRoll], x[kPitch], x[kYaw], u[kThrust]};
    const double y[3] = {xd[kVx], xd[kVy], xd[kVz]};
    REQUIRE(d.model.update(std::span<const double>(in, 4), y) == Status::kOk);
  }
  // Receptive fields fire, so the tile step runs its field loop rather than the analytic fallback.
  for (int o = 0; o < 3; ++o) REQUIRE(d.model.num_rfs(o) >= 2);
  MESSAGE("LWPR receptive fields " << d.model.num_rfs(0) << "/" << d.model.num_rfs(1) << "/"
                                   << d.model.num_rfs(2));
  return d;
}

TEST_CASE("LWPR tile path: plans bit-identical for 1, 2 and 3 threads") {
  const LwprRolloutModel r = make_lwpr_rollout_model(small_lwpr(), QuadParams{});
  REQUIRE_FALSE(r.wide);
  REQUIRE(r.model4.is_tile_capable());
  for (int k : {300, 320}) check_thread_independence(r.model4, k);  // 2 update blocks
}

TEST_CASE("another seed gives a different plan: most entries differ by far more than rounding") {
  const Flight a = fly(AnalyticModel{}, 1000, 2, 7);
  const Flight b = fly(AnalyticModel{}, 1000, 2, 8);
  // Each entry is a weighted mean of independent noise (ESS ~ 10-100): two seeds differ by
  // ~sigma/10 (>= 5e-3 even for thrust, sigma 0.05 N), against float rounding below 1e-6 for
  // |u| <= 6. An entry closer than 1e-4 has probability ~1e-2: allow 10 % of the 200.
  const Plan& pa = a.plans[3].value;
  const Plan& pb = b.plans[3].value;
  int differ = 0;
  for (int t = 0; t < pa.steps; ++t)
    for (int c = 0; c < kControlDim; ++c) differ += std::abs(pa.u[t][c] - pb.u[t][c]) > 1e-4f;
  MESSAGE(differ << " of " << pa.steps * kControlDim << " entries differ by more than 1e-4");
  CHECK(differ >= pa.steps * kControlDim * 9 / 10);
  // Flown through the model, the plan moves toward the goal at x = 1.5 m.
  AnalyticModel m;
  float x[kStateDim] = {};
  x[kPz] = 1.0f;
  for (int t = 0; t < pa.steps; ++t) m.step(x, pa.u[t].v, 0.02f, nullptr);
  CHECK(x[kPx] > 0.3f);
  CHECK(std::abs(x[kPz] - 1.0f) < 0.3f);
}

// --- allocation --------------------------------------------------------------------------------

template <class Model>
void check_plan_allocates_nothing(const Model& model, bool tile) {
  const Task task = one_pole_task();
  SamplingOptimizer<Model, NavigationCost> o;
  OptimizerConfig c;
  c.threads = 2;
  REQUIRE(o.configure(c, model, NavigationCost{task.cost, task.arena, Goal{}}).empty());
  CHECK(o.uses_tile_path() == tile);
  Stamped<State> s;
  s.value[kPz] = 1.0;
  Stamped<Plan> p;
  REQUIRE(o.plan(s, Goal{}, &p) == Status::kOk);  // threads started
  // Nothing but plan() calls inside the counted window (a failing CHECK would allocate).
  bool all_ok = true;
  const long before = test::allocations();
  for (int i = 0; i < 10; ++i) {
    s.measured_ns += 20'000'000;
    all_ok &= o.plan(s, Goal{}, &p) == Status::kOk;
  }
  // Failing plans take the same path plus the failure handling.
  s.value[kVx] = std::nan("");
  const Status bad_state = o.plan(s, Goal{}, &p);
  o.set_lambda_unchecked(1e-39f);
  s.value[kVx] = 0.0;
  const Status bad_lambda = o.plan(s, Goal{}, &p);
  const long allocated = test::allocations() - before;
  CHECK(allocated == 0);
  CHECK(all_ok);
  CHECK(bad_state == Status::kNonFinite);
  CHECK(bad_lambda == Status::kNonFinite);
}

TEST_CASE("plan() allocates nothing after configure: analytic model") {
  void* probe = ::operator new(16);  // the counter counts (alloc_counter_test checks each form)
  ::operator delete(probe);
  REQUIRE(test::allocations() > 0);
  check_plan_allocates_nothing(AnalyticModel{}, false);
}

TEST_CASE("plan() allocates nothing: per-step weighting, terminal cost, stall exploration") {
  // Through the factory, which builds the distance fields (allocates) before the loop.
  Task task = one_pole_task();
  task.n_waypoints = 2;
  task.waypoints_m[0][2] = 1.f;
  task.waypoints_m[1][0] = 1.5f;
  task.waypoints_m[1][2] = 1.f;
  OptimizerConfig c;
  c.weighting = Weighting::kPerStep;
  c.terminal_weight = 30.f;
  c.stall_time_s = 0.05f;
  c.stall_noise_scale = 2.f;
  c.stall_terminal_scale = 10.f;
  std::string err;
  auto o = make_cpu_optimizer(c, AnalyticModel{}, task, &err);
  REQUIRE(o);
  Stamped<State> s;
  s.value[kPz] = 1.0;
  Goal g;
  g.position_m[0] = 1.5f;  // waypoint 1: its field is the terminal cost
  Stamped<Plan> p;
  REQUIRE(o->plan(s, g, &p) == Status::kOk);
  bool all_ok = true;
  const long before = test::allocations();
  for (int i = 0; i < 10; ++i) {  // the vehicle does not move: stalled after 50 ms
    s.measured_ns += 20'000'000;
    all_ok &= o->plan(s, g, &p) == Status::kOk;
  }
  const long allocated = test::allocations() - before;
  CHECK(allocated == 0);
  CHECK(all_ok);
}

TEST_CASE("plan() allocates nothing after configure: LWPR model on the tile path") {
  const LwprRolloutModel r = make_lwpr_rollout_model(small_lwpr(), QuadParams{});
  REQUIRE(r.model4.is_tile_capable());
  check_plan_allocates_nothing(r.model4, true);
}

// --- validation --------------------------------------------------------------------------------

// validate() rejects `bad` naming `key`, and accepts `good` (the edge of the range).
template <class T>
void check_range(const std::string& key, T OptimizerConfig::*field, T good, T bad) {
  CAPTURE(key);
  OptimizerConfig c;
  c.*field = good;
  CHECK(c.validate() == "");
  c.*field = bad;
  const std::string e = c.validate();
  CAPTURE(e);
  CHECK(e.find(key) != std::string::npos);
}

TEST_CASE("validate() bounds every value by its physical range and names the key") {
  CHECK(OptimizerConfig{}.validate() == "");
  const float nan = std::numeric_limits<float>::quiet_NaN();
  check_range("rollouts", &OptimizerConfig::rollouts, 1, 0);
  check_range("rollouts", &OptimizerConfig::rollouts, 1'000'000, 1'000'001);
  check_range("horizon", &OptimizerConfig::horizon, kMaxHorizon, kMaxHorizon + 1);
  check_range("iterations", &OptimizerConfig::iterations, 100, 101);
  check_range("iterations", &OptimizerConfig::iterations, 1, 0);
  check_range("threads", &OptimizerConfig::threads, 256, 0);
  check_range("noise_hold_steps", &OptimizerConfig::noise_hold_steps, 50, 51);  // horizon 50
  check_range("noise_hold_steps", &OptimizerConfig::noise_hold_steps, 1, 0);
  // Euler on the 25/s rate loop: stable below 0.08 s, accepted up to 0.05 s.
  check_range("dt_s", &OptimizerConfig::dt_s, 0.05f, 0.06f);
  check_range("dt_s", &OptimizerConfig::dt_s, 0.02f, 1.0f);
  check_range("dt_s", &OptimizerConfig::dt_s, 1e-3f, 5e-4f);
  check_range("dt_s", &OptimizerConfig::dt_s, 0.02f, nan);
  check_range("lambda", &OptimizerConfig::lambda, 1e-6f, 1e-39f);  // 1/lambda = inf in float
  check_range("lambda", &OptimizerConfig::lambda, 1e-6f, 1e-7f);
  check_range("lambda", &OptimizerConfig::lambda, 1e6f, 1e7f);
  check_range("lambda", &OptimizerConfig::lambda, 1.0f, 0.0f);
  check_range("lambda", &OptimizerConfig::lambda, 1.0f, nan);
  check_range("lambda", &OptimizerConfig::lambda, 1.0f, std::numeric_limits<float>::infinity());
  check_range("terminal_weight", &OptimizerConfig::terminal_weight, 1e4f, 1.1e4f);
  check_range("terminal_weight", &OptimizerConfig::terminal_weight, 0.f, -1.f);
  check_range("terminal_weight", &OptimizerConfig::terminal_weight, 0.f, nan);
  check_range("terminal_grid_m", &OptimizerConfig::terminal_grid_m, 0.005f, 0.004f);
  check_range("terminal_grid_m", &OptimizerConfig::terminal_grid_m, 0.5f, 0.6f);
  check_range("terminal_clearance_m", &OptimizerConfig::terminal_clearance_m, 1.f, 1.1f);
  check_range("terminal_clearance_m", &OptimizerConfig::terminal_clearance_m, 0.f, -0.01f);
  check_range("stall_time_s", &OptimizerConfig::stall_time_s, 60.f, 61.f);
  check_range("stall_time_s", &OptimizerConfig::stall_time_s, 0.f, -1.f);
  check_range("stall_progress_m", &OptimizerConfig::stall_progress_m, 0.01f, 0.005f);
  check_range("stall_progress_m", &OptimizerConfig::stall_progress_m, 5.f, 6.f);
  check_range("stall_noise_scale", &OptimizerConfig::stall_noise_scale, 1.f, 0.9f);
  check_range("stall_noise_scale", &OptimizerConfig::stall_noise_scale, 10.f, 11.f);
  check_range("stall_terminal_scale", &OptimizerConfig::stall_terminal_scale, 1.f, 0.5f);
  check_range("stall_terminal_scale", &OptimizerConfig::stall_terminal_scale, 100.f, 101.f);
  check_range("weighting", &OptimizerConfig::weighting, Weighting::kPerStep,
              static_cast<Weighting>(7));
  // Noise std up to the command range of its channel (models/quad_params.h).
  const QuadParams p;
  const float limit[kControlDim] = {p.max_rate_rp_rad_s, p.max_rate_rp_rad_s, p.max_rate_yaw_rad_s,
                                    p.max_thrust_n()};
  for (int ch = 0; ch < kControlDim; ++ch) {
    CAPTURE(ch);
    for (float bad : {limit[ch] * 1.01f, -0.1f, nan}) {
      OptimizerConfig c;
      c.noise_std[ch] = limit[ch];
      CHECK(c.validate() == "");
      c.noise_std[ch] = bad;
      CHECK(c.validate().find("noise_std[" + std::to_string(ch) + "]") != std::string::npos);
    }
  }
  // A heavier vehicle's own limits count in configure().
  QuadParams big;
  big.max_thrust_per_motor_n = 1.0f;
  OptimizerConfig c;
  c.noise_std[kThrust] = 1.0f;  // above the Crazyflie's 0.48 N, inside this vehicle's 4 N
  CHECK(!c.validate().empty());
  CHECK(c.validate(big).empty());
  // The factory reports every problem at once.
  OptimizerConfig bad;
  bad.rollouts = 0;
  bad.lambda = -1.f;
  std::string err;
  CHECK(make_cpu_optimizer(bad, AnalyticModel{}, Task{}, &err) == nullptr);
  CHECK(err.find("rollouts") != std::string::npos);
  CHECK(err.find("lambda") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
