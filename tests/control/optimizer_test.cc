#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>

#include <Eigen/Dense>
#include <doctest/doctest.h>

#include "control/cpu_optimizer.h"
#include "control/sampling_optimizer.h"

// Counting allocator: proves plan() allocates nothing after configure().
namespace {
std::atomic<long> g_allocations{0};
}
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace pi2rh {
namespace {

// A 1-D double integrator in the quadrotor's state layout: p = x[kPx], v = x[kVx], a = u[kCmdP].
struct DoubleIntegrator {
  static constexpr int kNoiseDim = 0;
  QuadParams p;
  const QuadParams& params() const { return p; }
  void step(float* x, const float* u, float dt, const float*) const noexcept {
    x[kPx] += dt * x[kVx];
    x[kVx] += dt * u[kCmdP];
  }
};

// Quadratic cost p^2 + qv v^2 + r a^2 per step; the control channel other than a has no noise.
struct QuadraticCost {
  float qv = 0.1f, r = 0.01f;
  void set_goal(const Goal&) noexcept {}
  float running(const float* x, const float* u, int*) const {
    return x[kPx] * x[kPx] + qv * x[kVx] * x[kVx] + r * u[kCmdP] * u[kCmdP];
  }
  float control_cost_scale() const { return 0.f; }
};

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

OptimizerConfig di_config() {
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
  return c;
}

TEST_CASE("compute_weights: sum to one, best rollout heaviest, lambda -> 0 is argmin") {
  const float costs[6] = {5.f, 2.f, 9.f, 2.5f, 30.f, 2.1f};
  float w[6];
  const float ess = compute_weights(costs, 6, 1.0f, w);
  double s = 0;
  for (float v : w) s += v;
  CHECK(s == doctest::Approx(1.0).epsilon(1e-6));
  for (int k = 0; k < 6; ++k) CHECK(w[1] >= w[k]);
  CHECK(w[2] < w[0]);
  CHECK(ess > 1.0f);
  CHECK(ess < 6.0f);
  compute_weights(costs, 6, 1e-6f, w);
  CHECK(w[1] == doctest::Approx(1.0f));
  CHECK(w[5] < 1e-30f);
  const float equal[4] = {3.f, 3.f, 3.f, 3.f};
  CHECK(compute_weights(equal, 4, 0.1f, w) == doctest::Approx(4.0f));
}

TEST_CASE("with a tiny lambda the update picks the best rollout") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  OptimizerConfig c = di_config();
  c.lambda = 1e-7f;
  REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
  Stamped<State> s;
  s.value[kPx] = 1.0;
  Stamped<Plan> p;
  REQUIRE(o.plan(s, Goal{}, &p) == Status::kOk);
  int best = 0, heavy = 0;
  for (int k = 0; k < c.rollouts; ++k) {
    if (o.costs()[k] < o.costs()[best]) best = k;
    if (o.weights()[k] > o.weights()[heavy]) heavy = k;
  }
  CHECK(heavy == best);
  CHECK(o.weights()[best] == doctest::Approx(1.0f));
  CHECK(o.stats().effective_samples == doctest::Approx(1.0f).epsilon(1e-3));
}

TEST_CASE("PI2 converges near the known optimum of a double integrator") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  const OptimizerConfig c = di_config();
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

TEST_CASE("warm start shifts by the elapsed steps and fills the tail with hover") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  OptimizerConfig c = di_config();
  c.noise_std[0] = 0.f;  // no exploration: plan() returns the shifted nominal unchanged
  REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
  Stamped<State> s;
  s.measured_ns = 1'000'000'000;
  Stamped<Plan> p;
  REQUIRE(o.plan(s, Goal{}, &p) == Status::kOk);
  for (int t = 0; t < c.horizon; ++t) {
    Control u;
    u[kCmdP] = 0.1f * static_cast<float>(t);
    o.set_nominal(t, u);
  }
  s.measured_ns += 3 * 50'000'000 + 1'000'000;  // 3 steps of 50 ms, plus jitter that rounds away
  REQUIRE(o.plan(s, Goal{}, &p) == Status::kOk);
  CHECK(o.stats().shift_steps == 3);
  CHECK(p.value.t0_ns == s.measured_ns);
  CHECK(p.value.steps == c.horizon);
  for (int t = 0; t < c.horizon - 3; ++t)
    CHECK(p.value.u[t][kCmdP] == doctest::Approx(0.1 * (t + 3)));
  for (int t = c.horizon - 3; t < c.horizon; ++t) {
    CHECK(p.value.u[t][kCmdP] == 0.f);
    CHECK(p.value.u[t][kThrust] == doctest::Approx(QuadParams{}.hover_thrust_n()));
  }
  // The plan's zero-order hold picks the control for a time.
  CHECK(p.value.at(s.measured_ns + 120'000'000).v[kCmdP] == doctest::Approx(0.5f));
  CHECK(p.value.at(s.measured_ns - 5).v[kCmdP] == doctest::Approx(0.3f));
}

Stamped<Plan> plan_paper_leg(std::uint64_t seed, int threads) {
  Task task;
  task.arena.n_obstacles = 1;
  task.arena.obs_x_m[0] = 0.5f;
  task.arena.obs_y_m[0] = 0.1f;
  task.arena.obs_radius_m[0] = 0.1f;
  OptimizerConfig c;
  c.seed = seed;
  c.threads = threads;
  std::string err;
  auto o = make_cpu_optimizer(c, AnalyticModel{}, task, &err);
  REQUIRE(o);
  Stamped<State> s;
  s.value[kPz] = 1.0;
  Goal g;
  g.position_m[0] = 1.5f;
  Stamped<Plan> p;
  for (int i = 0; i < 3; ++i) {
    s.measured_ns += 20'000'000;
    REQUIRE(o->plan(s, g, &p) == Status::kOk);
  }
  return p;
}

TEST_CASE("same seed gives the same plan, whatever the thread count; another seed differs") {
  const Stamped<Plan> a = plan_paper_leg(7, 2);
  const Stamped<Plan> b = plan_paper_leg(7, 2);
  const Stamped<Plan> one = plan_paper_leg(7, 1);
  const Stamped<Plan> c = plan_paper_leg(8, 2);
  CHECK(std::memcmp(&a.value, &b.value, sizeof a.value) == 0);
  // Rollouts depend on (seed, rollout, step) only; the per-thread partial sums of the update are
  // added in a different order, so allow float rounding.
  for (int t = 0; t < a.value.steps; ++t)
    for (int k = 0; k < kControlDim; ++k)
      CHECK(a.value.u[t][k] == doctest::Approx(one.value.u[t][k]).epsilon(1e-4));
  CHECK(std::memcmp(&a.value, &c.value, sizeof a.value) != 0);
  // Flown through the model, the plan moves toward the goal at x = 1.5 m.
  AnalyticModel m;
  float x[kStateDim] = {};
  x[kPz] = 1.0f;
  for (int t = 0; t < a.value.steps; ++t) m.step(x, a.value.u[t].v, 0.02f, nullptr);
  CHECK(x[kPx] > 0.3f);
  CHECK(std::abs(x[kPz] - 1.0f) < 0.3f);
}

TEST_CASE("plan() allocates nothing after configure and rejects bad input") {
  Task task;
  OptimizerConfig c;
  c.threads = 2;
  std::string err;
  auto o = make_cpu_optimizer(c, AnalyticModel{}, task, &err);
  REQUIRE(o);
  Stamped<State> s;
  s.value[kPz] = 1.0;
  Stamped<Plan> p;
  REQUIRE(o->plan(s, Goal{}, &p) == Status::kOk);  // threads started
  const long before = g_allocations.load();
  for (int i = 0; i < 20; ++i) {
    s.measured_ns += 20'000'000;
    REQUIRE(o->plan(s, Goal{}, &p) == Status::kOk);
  }
  CHECK(g_allocations.load() == before);
  s.value[kVx] = std::nan("");
  CHECK(o->plan(s, Goal{}, &p) == Status::kNonFinite);
  OptimizerConfig bad;
  bad.rollouts = 0;
  bad.lambda = -1.f;
  CHECK(make_cpu_optimizer(bad, AnalyticModel{}, task, &err) == nullptr);
  CHECK(err.find("rollouts") != std::string::npos);
  CHECK(err.find("lambda") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
