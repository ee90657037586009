// The paper's per-step weighting (control/pi2_weighting.h, OptimizerConfig::weighting) against
// independent derivations: per-step weights from the cost-to-go recomputed in double
// (tests/control/optimizer_reference.h); where the two weightings must coincide and where they
// must not; the shared host/device functions against the CPU backend's bits; NaN rollouts;
// thread independence; the stall exploration's noise.
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include <doctest/doctest.h>

#include "control/pi2_weighting.h"
#include "control/sampling_optimizer.h"
#include "tests/control/optimizer_reference.h"

namespace pi2rh {
namespace {

using test::DoubleIntegrator;
using test::QuadraticCost;
using test::TileDoubleIntegrator;

const QuadParams kP;

#define CHECK_NEAR(a, b, tol)                                                          \
  do {                                                                                 \
    const double near_a = (a), near_b = (b), near_tol = (tol);                         \
    INFO("a = " << near_a << ", b = " << near_b << ", |a - b| <= tol = " << near_tol); \
    CHECK(std::abs(near_a - near_b) <= near_tol);                                      \
  } while (0)

// The small problem of optimizer_test.cc: K = 45 (19 padding lanes), noise on every channel, held
// 3 steps, T = 10.
OptimizerConfig small_config(int rollouts, Weighting w) {
  OptimizerConfig c;
  c.rollouts = rollouts;
  c.horizon = 10;
  c.dt_s = 0.05f;
  c.iterations = 1;
  c.lambda = 1.0f;
  c.noise_std[0] = 0.5f;
  c.noise_std[1] = 0.4f;
  c.noise_std[2] = 0.2f;
  c.noise_std[3] = 0.03f;
  c.noise_hold_steps = 3;
  c.threads = 2;
  c.seed = 5;
  c.weighting = w;
  return c;
}

Stamped<State> at(double p0, double v0, TimeNs t_ns = 0) {
  Stamped<State> s;
  s.value[kPx] = p0;
  s.value[kVx] = v0;
  s.measured_ns = t_ns;
  return s;
}

void set_test_nominal(const OptimizerConfig& c, Control* nom) {
  for (int t = 0; t < c.horizon; ++t) {
    nom[t][kCmdP] = 0.3f - 0.05f * static_cast<float>(t);
    nom[t][kCmdQ] = 0.2f;
    nom[t][kCmdR] = -0.1f;
    nom[t][kThrust] = kP.hover_thrust_n() + 0.02f;
  }
}

template <class M, class C>
void load_nominal(SamplingOptimizer<M, C>* o, const OptimizerConfig& c, const Control* nom) {
  for (int t = 0; t < c.horizon; ++t) o->set_nominal(t, nom[t]);
}

// --- per-step weights against the definition -------------------------------------------------

template <class Model>
void check_per_step_against_reference(float scale) {
  CAPTURE(scale);
  const OptimizerConfig c = small_config(45, Weighting::kPerStep);
  QuadraticCost q;
  q.scale = scale;
  SamplingOptimizer<Model, QuadraticCost> o;
  REQUIRE(o.configure(c, Model{}, q).empty());
  Control nom[kMaxHorizon];
  set_test_nominal(c, nom);
  load_nominal(&o, c, nom);
  Stamped<Plan> p;
  REQUIRE(o.plan(at(0.4, -0.2), Goal{}, &p) == Status::kOk);
  const test::ReferenceIteration r =
      test::reference_iteration(c, noise_stream(c.seed, 0), nom, kP, q, 0.4, -0.2);
  const int K = c.rollouts, T = c.horizon;
  // A weight exp(-(S - S_min)/lambda) errs by (|dS| + |dS_min|)/lambda plus fast_exp's 2e-7,
  // twice that after normalization; dS is bounded by the whole rollout's rounding (a suffix of
  // its terms has no more).
  double ds = 0.0;
  for (int k = 0; k < K; ++k) ds = std::max(ds, test::cost_rounding(c, r.abs_cost[k]));
  const double rel_w = 2.0 * (2.0 * ds / c.lambda + 2e-7);
  double eps_max = 0.0;
  for (double e : r.eps) eps_max = std::max(eps_max, std::abs(e));
  double max_diff_from_total = 0.0;
  for (int i = 0; i < T; ++i) {
    CAPTURE(i);
    // S_i,k = sum_{t >= i} q_t,k in double, then exp(-(S_i,k - min_k S_i,k)/lambda)/Z_i.
    std::vector<double> s(K, 0.0), w(K, 0.0);
    double s_min = std::numeric_limits<double>::infinity();
    for (int k = 0; k < K; ++k) {
      for (int t = i; t < T; ++t) s[k] += r.step_cost[static_cast<size_t>(k) * T + t];
      s_min = std::min(s_min, s[k]);
    }
    double z = 0.0;
    for (int k = 0; k < K; ++k) z += w[k] = std::exp(-(s[k] - s_min) / c.lambda);
    double w_sum = 0.0;
    for (int k = 0; k < K; ++k) {
      CAPTURE(k);
      w[k] /= z;
      CHECK_NEAR(o.cost_to_go(i)[k], s[k], test::cost_rounding(c, r.abs_cost[k]));
      CHECK_NEAR(o.step_weights(i)[k], w[k], rel_w * w[k] + 1e-9);
      w_sum += o.step_weights(i)[k];
      max_diff_from_total = std::max(max_diff_from_total, std::abs(w[k] - r.weight[k]));
    }
    CHECK(w_sum == doctest::Approx(1.0).epsilon(K * 0x1p-24));
    for (int k = K; k < o.padded_rollouts(); ++k) CHECK(o.step_weights(i)[k] == 0.f);
    // The update at step i: sum_k w_i,k eps_i,k (float sums over K add K 2^-24 max|eps|).
    for (int ch = 0; ch < kControlDim; ++ch) {
      CAPTURE(ch);
      double u = 0.0;
      for (int k = 0; k < K; ++k) u += w[k] * r.e(k, i, ch, T);
      CHECK_NEAR(static_cast<double>(o.nominal(i)[ch]) - nom[i][ch], u,
                 rel_w * eps_max + K * 0x1p-24 * eps_max + 1e-7);
    }
  }
  // The late steps' weights are not the total-cost weights: this case tells the forms apart.
  CHECK(max_diff_from_total > 100.0 * (rel_w + 1e-9));
}

TEST_CASE("per-step weights equal exp(-(S_i,k - min_k S_i,k)/lambda)/Z_i from a double rollout") {
  check_per_step_against_reference<DoubleIntegrator>(0.f);
  check_per_step_against_reference<TileDoubleIntegrator>(0.f);
  check_per_step_against_reference<DoubleIntegrator>(0.5f);  // with the control-cost term
  check_per_step_against_reference<TileDoubleIntegrator>(0.5f);
}

// --- where the two weightings coincide ---------------------------------------------------------

// No running cost; the terminal cost wp p^2 + qv v^2 of the last state.
struct TerminalOnlyCost {
  float wp = 1.f, qv = 0.1f;
  void set_goal(const Goal&) noexcept {}
  float running(const float*, const float*, int*) const { return 0.f; }
  float terminal(const float* x) const { return wp * x[kPx] * x[kPx] + qv * x[kVx] * x[kVx]; }
  float control_cost_scale() const { return 0.f; }
};

TEST_CASE("per_step and total coincide bit for bit when all the cost falls on the last step") {
  // S_i,k = 0 + ... + 0 + phi_k = phi_k exactly for every i, and the total is phi_k exactly too.
  for (int k : {45, 300}) {
    CAPTURE(k);
    SamplingOptimizer<DoubleIntegrator, TerminalOnlyCost> per, tot;
    REQUIRE(per.configure(small_config(k, Weighting::kPerStep), {}, {}).empty());
    REQUIRE(tot.configure(small_config(k, Weighting::kTotal), {}, {}).empty());
    const OptimizerConfig c = small_config(k, Weighting::kTotal);
    Control nom[kMaxHorizon];
    set_test_nominal(c, nom);
    load_nominal(&per, c, nom);
    load_nominal(&tot, c, nom);
    Stamped<Plan> pp, pt;
    for (int i = 0; i < 3; ++i) {
      REQUIRE(per.plan(at(0.4, -0.2, i * 50'000'000), Goal{}, &pp) == Status::kOk);
      REQUIRE(tot.plan(at(0.4, -0.2, i * 50'000'000), Goal{}, &pt) == Status::kOk);
      CHECK(std::memcmp(&pp.value, &pt.value, sizeof pp.value) == 0);
    }
    for (int t = 0; t < c.horizon; ++t)
      CHECK(std::memcmp(per.step_weights(t), tot.weights(), sizeof(float) * k) == 0);
  }
}

// A double integrator that counts its steps in x[kPz] (which nothing else reads), so a cost can
// charge the first step only.
struct CountingIntegrator : DoubleIntegrator {
  void step(float* x, const float* u, float dt, const float* n) const noexcept {
    DoubleIntegrator::step(x, u, dt, n);
    x[kPz] += 1.f;
  }
};
struct FirstStepCost {
  void set_goal(const Goal&) noexcept {}
  float running(const float* x, const float* u, int*) const {
    return x[kPz] == 1.f ? x[kPx] * x[kPx] + 10.f * u[kCmdP] * u[kCmdP] : 0.f;
  }
  float control_cost_scale() const { return 0.f; }
};

TEST_CASE("running cost zero after step 0: step 0 weighs as total, later steps uniformly") {
  // S_0,k = q_0,k = S_k exactly, so step 0's weights and update are total's bit for bit; for
  // i >= 1 every S_i,k = 0: w_i,k = 1/K and the update is the plain mean of the perturbations.
  const int K = 45;
  SamplingOptimizer<CountingIntegrator, FirstStepCost> per, tot;
  const OptimizerConfig c = small_config(K, Weighting::kPerStep);
  REQUIRE(per.configure(c, {}, {}).empty());
  REQUIRE(tot.configure(small_config(K, Weighting::kTotal), {}, {}).empty());
  Control nom[kMaxHorizon];
  set_test_nominal(c, nom);
  load_nominal(&per, c, nom);
  load_nominal(&tot, c, nom);
  Stamped<Plan> pp, pt;
  REQUIRE(per.plan(at(0.4, -0.2), Goal{}, &pp) == Status::kOk);
  REQUIRE(tot.plan(at(0.4, -0.2), Goal{}, &pt) == Status::kOk);
  CHECK(std::memcmp(per.step_weights(0), tot.weights(), sizeof(float) * K) == 0);
  CHECK(std::memcmp(&pp.value.u[0], &pt.value.u[0], sizeof(Control)) == 0);
  double spread = 0.0;  // step 0's weights are far from uniform
  for (int k = 0; k < K; ++k) spread = std::max(spread, std::abs(tot.weights()[k] - 1.0 / K));
  CHECK(spread > 1e-2);
  const float uniform = static_cast<float>(1.0 / K);  // exp(0) = 1 each, times 1/sum
  const std::uint32_t stream = noise_stream(c.seed, 0);
  for (int t = 1; t < c.horizon; ++t) {
    CAPTURE(t);
    for (int k = 0; k < K; ++k) CHECK(per.step_weights(t)[k] == uniform);
    for (int ch = 0; ch < kControlDim; ++ch) {
      double mean = 0.0, e_max = 0.0;
      for (int k = 0; k < K; ++k) {
        float u[4], eps[4];
        test::rollout_control(c, stream, k, t, nom[t], kP, u, eps);
        mean += eps[ch] / K;
        e_max = std::max(e_max, std::abs(static_cast<double>(eps[ch])));
      }
      // K float products and sums of |eps| <= e_max, one rounding each, plus the final add.
      CHECK_NEAR(static_cast<double>(per.nominal(t)[ch]) - nom[t][ch], mean,
                 2.0 * K * 0x1p-24 * e_max + 1e-6);
    }
    // While total weighs step t as step 0: different updates.
    CHECK(std::memcmp(&pp.value.u[t], &pt.value.u[t], sizeof(Control)) != 0);
  }
}

// --- the shared functions against the CPU backend ----------------------------------------------

TEST_CASE("pi2_cost_to_go: suffix sums by hand; a NaN anywhere makes every step NaN") {
  // Two rollouts interleaved (stride 2): {1, 2, 3, 4} -> {10, 9, 7, 4}; {1, NaN, 3, 4} -> NaN.
  float s[8] = {1.f, 1.f, 2.f, NAN, 3.f, 3.f, 4.f, 4.f};
  float rows[8];
  std::memcpy(rows, s, sizeof s);
  pi2_cost_to_go(&s[0], 4, 2);
  pi2_cost_to_go(&s[1], 4, 2);
  const float want[4] = {10.f, 9.f, 7.f, 4.f};
  for (int t = 0; t < 4; ++t) {
    CHECK(s[2 * t] == want[t]);
    CHECK(std::isnan(s[2 * t + 1]));
  }
  pi2_cost_to_go_rows(rows, 4, 2, 0, 2);
  CHECK(std::memcmp(rows, s, sizeof s) == 0);
  // Random floats of mixed magnitude: the row form and the per-rollout form agree bit for bit.
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> mag(-3.f, 3.f);
  const int T = 50, stride = 96;
  std::vector<float> a(static_cast<size_t>(T) * stride), b;
  for (float& v : a) v = std::pow(10.f, mag(rng));
  a[static_cast<size_t>(17) * stride + 5] = INFINITY;
  b = a;
  for (int k = 0; k < stride; ++k) pi2_cost_to_go(&a[static_cast<size_t>(k)], T, stride);
  pi2_cost_to_go_rows(b.data(), T, stride, 0, stride);
  CHECK(std::memcmp(a.data(), b.data(), sizeof(float) * a.size()) == 0);
  CHECK(std::isnan(a[5]));
}

template <class Model>
void check_shared_update_bits(Weighting w, int k) {
  const OptimizerConfig c = small_config(k, w);
  SamplingOptimizer<Model, QuadraticCost> o;
  REQUIRE(o.configure(c, Model{}, QuadraticCost{}).empty());
  Control nom[kMaxHorizon];
  set_test_nominal(c, nom);
  load_nominal(&o, c, nom);
  Stamped<Plan> p;
  REQUIRE(o.plan(at(0.4, -0.2), Goal{}, &p) == Status::kOk);
  const size_t n = static_cast<size_t>(o.padded_rollouts());
  std::vector<float> e(n);
  for (int t = 0; t < c.horizon; ++t) {
    const float* wt = w == Weighting::kPerStep ? o.step_weights(t) : o.weights();
    float u[kControlDim];
    for (int ch = 0; ch < kControlDim; ++ch) {
      for (size_t j = 0; j < n; ++j) e[j] = o.perturbation(t, ch, static_cast<int>(j));
      u[ch] = nom[t][ch] + pi2_weighted_sum(wt, e.data(), n);
    }
    clamp_control(kP, u);
    for (int ch = 0; ch < kControlDim; ++ch) CHECK(u[ch] == o.nominal(t)[ch]);
  }
}

TEST_CASE("pi2_weighted_sum gives the CPU backend's update bit for bit (1 and 2 update blocks)") {
  for (Weighting w : {Weighting::kTotal, Weighting::kPerStep}) {
    for (int k : {45, 300}) {
      CAPTURE(k);
      check_shared_update_bits<DoubleIntegrator>(w, k);
      check_shared_update_bits<TileDoubleIntegrator>(w, k);
    }
  }
  // And its value against a double sum (K float products and adds of |w e| <= 1).
  std::vector<float> w(512), e(512);
  double ref = 0.0, abs_sum = 0.0;
  for (int k = 0; k < 512; ++k) {
    w[k] = 1.f / static_cast<float>(k + 1);
    e[k] = std::sin(static_cast<float>(k));
    ref += static_cast<double>(w[k]) * e[k];
    abs_sum += std::abs(static_cast<double>(w[k]) * e[k]);
  }
  CHECK_NEAR(pi2_weighted_sum(w.data(), e.data(), 512), ref, 2.0 * 512 * 0x1p-24 * abs_sum);
}

// --- NaN, threads -------------------------------------------------------------------------------

TEST_CASE("per_step: a rollout with a NaN step cost weighs 0 at every step") {
  OptimizerConfig c = small_config(64, Weighting::kPerStep);
  QuadraticCost q;
  q.nan_above = 0.6f;  // roll-rate draws above 0.6 rad/s make that step's cost NaN
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  REQUIRE(o.configure(c, DoubleIntegrator{}, q).empty());
  Stamped<Plan> p;
  REQUIRE(o.plan(at(0.4, -0.2), Goal{}, &p) == Status::kOk);
  Control hover[kMaxHorizon];  // the nominal after configure()
  for (int t = 0; t < c.horizon; ++t) hover[t][kThrust] = kP.hover_thrust_n();
  const test::ReferenceIteration r =
      test::reference_iteration(c, noise_stream(c.seed, 0), hover, kP, q, 0.4, -0.2);
  int nan_rollouts = 0, late_nan = 0;
  for (int k = 0; k < c.rollouts; ++k) {
    if (!std::isnan(r.cost[k])) continue;
    ++nan_rollouts;
    // A NaN only late in the rollout still leaves S_i finite for i past it in a naive suffix sum.
    late_nan += std::isfinite(r.step_cost[static_cast<size_t>(k) * c.horizon]) ? 1 : 0;
    for (int t = 0; t < c.horizon; ++t) {
      CAPTURE(k);
      CAPTURE(t);
      CHECK(o.step_weights(t)[k] == 0.f);
      CHECK(std::isnan(o.cost_to_go(t)[k]));
    }
  }
  REQUIRE(nan_rollouts > 0);
  REQUIRE(nan_rollouts < c.rollouts);
  CHECK(late_nan > 0);
}

TEST_CASE("per_step: plans bit-identical for 1, 2 and 3 threads") {
  auto fly = [](int threads) {
    OptimizerConfig c = small_config(1000, Weighting::kPerStep);
    c.horizon = 50;
    c.threads = threads;
    c.iterations = 2;
    SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
    REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
    std::vector<Plan> plans;
    Stamped<Plan> p;
    for (int i = 0; i < 4; ++i) {
      REQUIRE(o.plan(at(1.0 - 0.1 * i, 0.0, i * 20'000'000), Goal{}, &p) == Status::kOk);
      plans.push_back(p.value);
    }
    return plans;
  };
  const std::vector<Plan> one = fly(1);
  for (int threads : {2, 3}) {
    CAPTURE(threads);
    const std::vector<Plan> f = fly(threads);
    for (int i = 0; i < 4; ++i) CHECK(std::memcmp(&f[i], &one[i], sizeof one[i]) == 0);
  }
}

// --- stall exploration -------------------------------------------------------------------------

TEST_CASE("stall exploration: the noise grows after stall_time_s without progress, capped") {
  OptimizerConfig c = small_config(64, Weighting::kTotal);
  c.noise_std[0] = 4.0f;  // x 2 = 8 > the 6 rad/s roll-rate limit: capped there
  c.stall_time_s = 0.1f;
  c.stall_progress_m = 0.05f;
  c.stall_noise_scale = 2.0f;
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
  Goal g;
  g.position_m[2] = 0.f;  // the distance to the goal is |x|
  Stamped<Plan> p;
  auto plan_at = [&](double x, TimeNs t) {
    REQUIRE(o.plan(at(x, 0.0, t), g, &p) == Status::kOk);
    return o.sampled_noise_std()[1];
  };
  const float base = c.noise_std[1];
  // s_to_ns(0.1f) is 100'000'001 ns (0.1f is just above 0.1), so stalled from 150 ms on.
  CHECK(plan_at(1.00, 0) == base);
  CHECK(plan_at(0.99, 50'000'000) == base);          // 1 cm: not progress
  CHECK(plan_at(0.98, 150'000'000) == 2.f * base);   // 150 ms since the best (1 m at 0 ms)
  CHECK(o.sampled_noise_std()[0] == kP.max_rate_rp_rad_s);
  CHECK(o.sampled_noise_std()[3] == 2.f * c.noise_std[3]);
  CHECK(plan_at(0.96, 200'000'000) == 2.f * base);   // 4 cm below the best: still stalled
  CHECK(plan_at(0.94, 250'000'000) == base);         // 6 cm: progress, the timer restarts
  CHECK(plan_at(0.94, 300'000'000) == base);
  // The perturbations of a stalled plan are drawn with the grown std (rollout 1, step 0, pitch
  // rate, which the cost ignores: its nominal stays far from the limits).
  const Control nom0 = o.nominal(2);  // the next plan, 100 ms (two steps) later, shifts by two
  REQUIRE(plan_at(0.94, 400'000'000) == 2.f * base);
  const std::uint32_t it = 6;  // the seventh iteration of this optimizer
  float gd[4];
  test::rollout_draws(noise_stream(c.seed, it), 1, 0, c.horizon, c.noise_hold_steps, gd);
  // eps = (nom + sd g) - nom in float: two roundings of values below 4 (ulp 4.8e-7 each).
  CHECK_NEAR(o.perturbation(0, 1, 1), nom0[1] + 2.f * base * gd[1] - nom0[1], 1e-6);
  CHECK(std::abs(2.f * base * gd[1]) > 1e-2);  // a draw that shows the std
  // A new goal starts afresh.
  g.position_m[0] = 0.5f;
  CHECK(plan_at(0.94, 450'000'000) == base);
}

TEST_CASE("stall exploration: the terminal cost grows by stall_terminal_scale while stalled") {
  OptimizerConfig c = small_config(64, Weighting::kPerStep);
  c.stall_time_s = 0.09f;
  c.stall_terminal_scale = 4.f;
  c.stall_noise_scale = 1.f;
  SamplingOptimizer<DoubleIntegrator, TerminalOnlyCost> o;
  REQUIRE(o.configure(c, {}, {}).empty());
  Goal g;
  g.position_m[2] = 0.f;
  Stamped<Plan> p;
  for (int i = 0; i < 3; ++i) {  // 0, 50, 100 ms at the same place: stalled from 100 ms
    REQUIRE(o.plan(at(1.0, 0.0, i * 50'000'000), g, &p) == Status::kOk);
    CHECK(o.terminal_scale() == (i == 2 ? 4.f : 1.f));
  }
  // The next plan (150 ms, still stalled) shifts the nominal by one 50 ms step and flies it in
  // rollout 0: its cost is 4 x the terminal cost of that nominal's last state, by hand (explicit
  // Euler of the double integrator, position first, as DoubleIntegrator::step).
  Control flown[kMaxHorizon];
  for (int k = 0; k < c.horizon; ++k) {
    flown[k] = k + 1 < c.horizon ? o.nominal(k + 1) : Control{};
    if (k + 1 >= c.horizon) flown[k][kThrust] = kP.hover_thrust_n();
  }
  REQUIRE(o.plan(at(1.0, 0.0, 150'000'000), g, &p) == Status::kOk);
  double x = 1.0, v = 0.0;
  for (int k = 0; k < c.horizon; ++k) {
    x += c.dt_s * v;
    v += c.dt_s * static_cast<double>(flown[k][kCmdP]);
  }
  const double phi = x * x + 0.1 * v * v;
  CHECK(phi > 0.1);
  // A float Euler rollout of 10 steps and the cost's few roundings against double: 1e-5 relative.
  CHECK(o.costs()[0] == doctest::Approx(4.0 * phi).epsilon(1e-5));
  CHECK(o.cost_to_go(0)[0] == doctest::Approx(4.0 * phi).epsilon(1e-5));
}

}  // namespace
}  // namespace pi2rh
