// Sub-rollouts on the CPU backend (control/subrollout.h) against independent derivations: with
// zero model variance M sub-rollouts are the M = 1 mean rollout exactly; a rollout's cost is the
// mean of its sub-rollouts' costs recomputed in double from the noise contract; the noise indices
// are distinct per (rollout, sub-rollout, step, output); the shared LWPR path equals the generic
// one bit for bit; plans are reproducible for a seed; configs the models cannot fly are refused.
#include "control/subrollout.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <set>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <doctest/doctest.h>

#include "control/cpu_optimizer.h"
#include "control/sampling_optimizer.h"
#include "models/analytic_model.h"
#include "models/lwpr_dynamics_file.h"
#include "tests/common/alloc_counter.h"
#include "tests/control/optimizer_reference.h"

namespace pi2rh {
namespace {

using test::QuadraticCost;

// A 1-D double integrator with model noise: a = u + sigma g0 (g the step's three normals; the
// other two are drawn but unused, as an LWPR model's y'' and z'' would use them).
struct NoisyIntegrator {
  static constexpr int kNoiseDim = 3;
  QuadParams p;
  float sigma = 0.f;
  const QuadParams& params() const { return p; }
  void step(float* x, const float* u, float dt, const float* g) const noexcept {
    const float a = g ? u[kCmdP] + sigma * g[0] : u[kCmdP];
    x[kPx] += dt * x[kVx];
    x[kVx] += dt * a;
  }
};

OptimizerConfig small_config(int rollouts, int m, SubrolloutVariance v) {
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
  c.subrollouts = m;
  c.variance = v;
  return c;
}

// A nominal off hover, so that the control-cost term is not 0.
Control off_hover(int t) {
  Control u;
  u[kCmdP] = 0.3f * std::sin(0.7f * static_cast<float>(t));
  u[kCmdQ] = -0.2f;
  u[kCmdR] = 0.1f;
  u[kThrust] = QuadParams{}.hover_thrust_n() + 0.01f;
  return u;
}

Stamped<State> at(double p0, double v0, TimeNs t_ns) {
  Stamped<State> s;
  s.value[kPx] = p0;
  s.value[kVx] = v0;
  s.measured_ns = t_ns;
  return s;
}

TEST_CASE("with zero model variance, M sub-rollouts equal the M = 1 mean rollout exactly") {
  // The sampled path adds sigma g = 0 to every acceleration; each sub-rollout then repeats the
  // mean rollout's float operations, and the tree mean of M equal costs is that cost exactly for
  // M a power of two (x + x = 2x, and /M is exact). Control-cost term on.
  QuadraticCost cost;
  cost.scale = 0.5f;
  NoisyIntegrator model;  // sigma 0
  SamplingOptimizer<NoisyIntegrator, QuadraticCost> mean;
  REQUIRE(mean.configure(small_config(45, 1, SubrolloutVariance::kAuto), model, cost).empty());
  std::vector<std::pair<int, SubrolloutVariance>> cases = {{1, SubrolloutVariance::kMixture},
                                                           {2, SubrolloutVariance::kAuto},
                                                           {4, SubrolloutVariance::kMixture},
                                                           {8, SubrolloutVariance::kConfidence}};
  for (int t = 0; t < 10; ++t) mean.set_nominal(t, off_hover(t));
  std::vector<SamplingOptimizer<NoisyIntegrator, QuadraticCost>> sampled(cases.size());
  for (size_t i = 0; i < cases.size(); ++i) {
    const OptimizerConfig c = small_config(45, cases[i].first, cases[i].second);
    REQUIRE(c.samples_model());
    REQUIRE(sampled[i].configure(c, model, cost).empty());
    for (int t = 0; t < 10; ++t) sampled[i].set_nominal(t, off_hover(t));
  }
  for (int call = 0; call < 3; ++call) {
    const Stamped<State> s = at(0.4, -0.2, 20'000'000LL * call);
    Stamped<Plan> pm;
    REQUIRE(mean.plan(s, Goal{}, &pm) == Status::kOk);
    for (size_t i = 0; i < cases.size(); ++i) {
      CAPTURE(call);
      CAPTURE(cases[i].first);
      Stamped<Plan> ps;
      REQUIRE(sampled[i].plan(s, Goal{}, &ps) == Status::kOk);
      int differ = 0;
      for (int k = 0; k < 45; ++k) differ += sampled[i].costs()[k] != mean.costs()[k];
      CHECK(differ == 0);
      CHECK(std::memcmp(&ps.value, &pm.value, sizeof pm.value) == 0);
    }
  }
}

// --- per-step weighting, terminal cost and stall exploration on sub-rollouts --------------------

// QuadraticCost plus a terminal cost wt p^2 of the last state.
struct QuadraticTerminalCost : QuadraticCost {
  float wt = 2.f;
  float terminal(const float* x) const { return wt * x[kPx] * x[kPx]; }
};

TEST_CASE(
    "per_step with M identical sub-rollouts equals per_step with the mean model, bit for bit") {
  // sigma 0: every sub-rollout repeats the mean rollout's float operations, its step costs and
  // terminal cost included, so its cost-to-go is the mean rollout's, and the tree mean of M equal
  // values is that value exactly for M a power of two. Terminal cost, control-cost term and stall
  // exploration on (the vehicle holds still: stalled from the third call).
  QuadraticTerminalCost cost;
  cost.scale = 0.5f;
  NoisyIntegrator model;  // sigma 0
  auto cfg = [](int m, SubrolloutVariance v) {
    OptimizerConfig c = small_config(45, m, v);
    c.weighting = Weighting::kPerStep;
    c.stall_time_s = 0.03f;
    c.stall_noise_scale = 1.5f;
    c.stall_terminal_scale = 4.f;
    return c;
  };
  SamplingOptimizer<NoisyIntegrator, QuadraticTerminalCost> mean;
  REQUIRE(mean.configure(cfg(1, SubrolloutVariance::kAuto), model, cost).empty());
  const std::vector<std::pair<int, SubrolloutVariance>> cases = {
      {1, SubrolloutVariance::kMixture},
      {2, SubrolloutVariance::kAuto},
      {4, SubrolloutVariance::kMixture},
      {8, SubrolloutVariance::kConfidence}};
  for (int t = 0; t < 10; ++t) mean.set_nominal(t, off_hover(t));
  std::vector<SamplingOptimizer<NoisyIntegrator, QuadraticTerminalCost>> sampled(cases.size());
  for (size_t i = 0; i < cases.size(); ++i) {
    const OptimizerConfig c = cfg(cases[i].first, cases[i].second);
    REQUIRE(c.validate().empty());
    REQUIRE(c.samples_model());
    REQUIRE(sampled[i].configure(c, model, cost).empty());
    for (int t = 0; t < 10; ++t) sampled[i].set_nominal(t, off_hover(t));
  }
  int stalled = 0;
  for (int call = 0; call < 5; ++call) {
    const Stamped<State> s = at(0.4, -0.2, 20'000'000LL * call);
    Stamped<Plan> pm;
    REQUIRE(mean.plan(s, Goal{}, &pm) == Status::kOk);
    stalled += mean.terminal_scale() == 4.f ? 1 : 0;
    for (size_t i = 0; i < cases.size(); ++i) {
      CAPTURE(call);
      CAPTURE(cases[i].first);
      Stamped<Plan> ps;
      REQUIRE(sampled[i].plan(s, Goal{}, &ps) == Status::kOk);
      CHECK(sampled[i].terminal_scale() == mean.terminal_scale());
      CHECK(std::memcmp(sampled[i].sampled_noise_std(), mean.sampled_noise_std(),
                        sizeof(float) * kControlDim) == 0);
      int differ = 0;
      for (int k = 0; k < 45; ++k) {
        differ += sampled[i].costs()[k] != mean.costs()[k];
        for (int t = 0; t < 10; ++t) differ += sampled[i].cost_to_go(t)[k] != mean.cost_to_go(t)[k];
      }
      CHECK(differ == 0);
      CHECK(std::memcmp(&ps.value, &pm.value, sizeof pm.value) == 0);
    }
  }
  CHECK(stalled == 3);  // calls 2, 3 and 4 (40 ms and more since the best distance)
  // The case tells per_step from total: the late steps' costs-to-go are not the totals.
  int late_differ = 0;
  for (int k = 0; k < 45; ++k) late_differ += mean.cost_to_go(5)[k] != mean.costs()[k];
  CHECK(late_differ == 45);
}

TEST_CASE("the rollout's cost-to-go is the mean of its sub-rollouts' (by hand)") {
  // Step costs, the terminal cost added into the last step: sub-rollout 0 {1, 2, 3} + 10,
  // 1 {3, 4, 5} + 20, 2 {0.5, 0.25, 0.25} + 1 (every sum exact in float). Suffix sums:
  // {16, 15, 13}, {32, 29, 25}, {2, 1.5, 1.25}. Layout [m][t], so m_stride 3, t_stride 1.
  float s[9] = {1.f, 2.f, 13.f, 3.f, 4.f, 25.f, 0.5f, 0.25f, 1.25f};
  for (int m = 0; m < 3; ++m) pi2_suffix_sums(&s[3 * m], 3, 1);
  const float want[9] = {16.f, 15.f, 13.f, 32.f, 29.f, 25.f, 2.f, 1.5f, 1.25f};
  for (int i = 0; i < 9; ++i) CHECK(s[i] == want[i]);
  // M = 2: the means {24, 22, 19}.
  CHECK(subrollout_cost_to_go(s, 2, 3, 1, 0) == 24.f);
  CHECK(subrollout_cost_to_go(s, 2, 3, 1, 1) == 22.f);
  CHECK(subrollout_cost_to_go(s, 2, 3, 1, 2) == 19.f);
  // M = 3 (the tree pads with a zero): sums 50, 45.5, 39.25 (exact), then / 3 in float.
  CHECK(subrollout_cost_to_go(s, 3, 3, 1, 0) == 50.f / 3.f);
  CHECK(subrollout_cost_to_go(s, 3, 3, 1, 1) == 45.5f / 3.f);
  CHECK(subrollout_cost_to_go(s, 3, 3, 1, 2) == 39.25f / 3.f);
  // M = 1 is pi2_cost_to_go.
  for (int t = 0; t < 3; ++t) CHECK(subrollout_cost_to_go(s, 1, 3, 1, t) == want[t]);
  // A NaN in sub-rollout 1's last step: its S_1,t are NaN for every t, and so every step of the
  // rollout (as pi2_cost_to_go: it weighs 0 at every step); sub-rollout 2's own steps stay.
  float n[9] = {1.f, 2.f, 13.f, 3.f, 4.f, NAN, 0.5f, 0.25f, 1.25f};
  for (int m = 0; m < 3; ++m) pi2_suffix_sums(&n[3 * m], 3, 1);
  for (int t = 0; t < 3; ++t) CHECK(std::isnan(subrollout_cost_to_go(n, 3, 3, 1, t)));
  CHECK(subrollout_cost_to_go(&n[6], 1, 3, 1, 2) == 1.25f);
}

// The position echoes the step's first sub-rollout normal (x = g0 after each step), and the cost
// charges it: q_t = g_m,t, terminal 10 g_m,T-1. A rollout's costs are then sums of the noise
// contract's normals, which the test draws itself.
struct EchoModel {
  static constexpr int kNoiseDim = 3;
  QuadParams p;
  const QuadParams& params() const { return p; }
  void step(float* x, const float*, float, const float* g) const noexcept {
    x[kPx] = g ? g[0] : 0.f;
  }
};
struct EchoCost {
  void set_goal(const Goal&) noexcept {}
  float running(const float* x, const float*, int*) const { return x[kPx]; }
  float terminal(const float* x) const { return 10.f * x[kPx]; }
  float control_cost_scale() const { return 0.f; }
};

TEST_CASE(
    "sampled per_step: the optimizer's cost-to-go is the mean of the sub-rollouts', in double") {
  for (int m_n : {2, 3}) {
    CAPTURE(m_n);
    OptimizerConfig c = small_config(40, m_n, SubrolloutVariance::kMixture);
    c.horizon = 3;
    c.noise_hold_steps = 1;
    c.weighting = Weighting::kPerStep;
    SamplingOptimizer<EchoModel, EchoCost> o;
    REQUIRE(o.configure(c, EchoModel{}, EchoCost{}).empty());
    Stamped<Plan> p;
    REQUIRE(o.plan(at(0.0, 0.0, 0), Goal{}, &p) == Status::kOk);
    const std::uint32_t sub = subrollout_stream(noise_stream(c.seed, 0));
    for (int k = 0; k < c.rollouts; ++k) {
      CAPTURE(k);
      double s_t[3] = {}, total = 0.0;
      for (int m = 0; m < m_n; ++m) {
        double g[3];
        for (int t = 0; t < 3; ++t) {
          float gn[3];
          subrollout_normals(sub, k, m, t, m_n, 3, gn);
          g[t] = gn[0];
        }
        const double phi = 10.0 * g[2];
        for (int t = 0; t < 3; ++t) {
          double s_mt = phi;
          for (int u = t; u < 3; ++u) s_mt += g[u];
          s_t[t] += s_mt / m_n;
        }
        total += (g[0] + g[1] + g[2] + phi) / m_n;
      }
      // Sums of at most 8 floats below 100 in magnitude and a division: 16 ulps of 100 bound them.
      const double tol = 16 * 100 * 0x1p-24;
      for (int t = 0; t < 3; ++t) CHECK(std::abs(o.cost_to_go(t)[k] - s_t[t]) <= tol);
      CHECK(std::abs(o.costs()[k] - total) <= tol);
    }
  }
}

// One sub-rollout of the noisy integrator under QuadraticCost, in double, from the contracts:
// the rollout's controls (tests/control/optimizer_reference.h), the sub-rollout normals at
// i = (k M + m) T + t from subrollout_stream, a = u + sigma g0.
struct SubCost {
  double s = 0.0, abs_terms = 0.0;
};
SubCost reference_subrollout(const OptimizerConfig& c, std::uint32_t stream, int k, int m,
                             const Control* nominal, const NoisyIntegrator& model,
                             const QuadraticCost& q, double p0, double v0) {
  const std::uint32_t sub = subrollout_stream(stream);
  const double hover[kControlDim] = {0.0, 0.0, 0.0, model.p.hover_thrust_n()};
  double x = p0, v = v0;
  SubCost r;
  for (int t = 0; t < c.horizon; ++t) {
    float u[4], eps[4];
    test::rollout_control(c, stream, k, t, nominal[t], model.p, u, eps);
    const std::uint32_t i =
        (static_cast<std::uint32_t>(k) * c.subrollouts + static_cast<std::uint32_t>(m)) *
            c.horizon +
        static_cast<std::uint32_t>(t);
    float g0, g1;
    gaussian_pair(sub, 2U * i, &g0, &g1);
    const double a = static_cast<double>(u[kCmdP]) + static_cast<double>(model.sigma) * g0;
    x += c.dt_s * v;
    v += c.dt_s * a;
    const double terms[3] = {q.wp * x * x, q.qv * v * v, q.r * double(u[kCmdP]) * u[kCmdP]};
    for (double term : terms) {
      r.s += term;
      r.abs_terms += std::abs(term);
    }
    for (int ch = 0; ch < kControlDim; ++ch) {
      const double sd = c.noise_std[ch];
      const double term = c.lambda * q.scale * (nominal[t][ch] - hover[ch]) * eps[ch] / (sd * sd);
      r.s += term;
      r.abs_terms += std::abs(term);
    }
  }
  return r;
}

TEST_CASE("a rollout's cost is the mean of its sub-rollouts' costs, recomputed in double") {
  QuadraticCost cost;
  cost.scale = 0.5f;
  NoisyIntegrator model;
  model.sigma = 0.8f;
  for (int m_n : {3, 4}) {  // 3: the tree mean pads with a zero
    CAPTURE(m_n);
    const OptimizerConfig c = small_config(45, m_n, SubrolloutVariance::kMixture);
    SamplingOptimizer<NoisyIntegrator, QuadraticCost> o;
    REQUIRE(o.configure(c, model, cost).empty());
    Control nominal[kMaxHorizon];
    for (int t = 0; t < c.horizon; ++t) o.set_nominal(t, nominal[t] = off_hover(t));
    Stamped<Plan> p;
    REQUIRE(o.plan(at(0.4, -0.2, 0), Goal{}, &p) == Status::kOk);
    const std::uint32_t stream = noise_stream(c.seed, 0);
    int spread_rollouts = 0;
    for (int k = 0; k < c.rollouts; ++k) {
      CAPTURE(k);
      double sum = 0.0, abs_terms = 0.0, lo = 1e300, hi = -1e300;
      for (int m = 0; m < m_n; ++m) {
        const SubCost r = reference_subrollout(c, stream, k, m, nominal, model, cost, 0.4, -0.2);
        sum += r.s;
        abs_terms = std::max(abs_terms, r.abs_terms);
        lo = std::min(lo, r.s);
        hi = std::max(hi, r.s);
      }
      const double tol = test::cost_rounding(c, abs_terms) + 4.0 * 0x1p-24 * abs_terms;
      CHECK(std::abs(o.costs()[k] - sum / m_n) <= tol);
      spread_rollouts += hi - lo > 1000.0 * tol;  // the sub-rollouts really differ
    }
    CHECK(spread_rollouts >= c.rollouts * 9 / 10);
  }
}

TEST_CASE("sub-rollout noise: one index per (rollout, sub-rollout, step, output), normal draws") {
  const int K = 6, M = 5, T = 7;
  std::set<std::pair<std::uint32_t, int>> slots;  // (gaussian_pair index, component)
  for (int k = 0; k < K; ++k)
    for (int m = 0; m < M; ++m)
      for (int t = 0; t < T; ++t) {
        const std::uint32_t i = subrollout_step_index(k, m, t, M, T);
        CHECK(i == static_cast<std::uint32_t>((k * M + m) * T + t));
        for (int o = 0; o < 3; ++o) slots.insert({2U * i + (o == 2 ? 1U : 0U), o == 2 ? 0 : o});
      }
  CHECK(slots.size() == static_cast<size_t>(K * M * T * 3));
  // Values: distinct across (k, m, t, o), different from the rollouts' control draws, different
  // in the next iteration.
  const std::uint32_t s0 = noise_stream(9, 0), s1 = noise_stream(9, 1);
  std::set<float> values, controls;
  for (int k = 0; k < K; ++k)
    for (int t = 0; t < T; ++t) {
      float g[4];
      test::rollout_draws(s0, k, t, T, 1, g);
      controls.insert(g, g + 4);
      for (int m = 0; m < M; ++m) {
        float a[3], b[3];
        subrollout_normals(subrollout_stream(s0), k, m, t, M, T, a);
        subrollout_normals(subrollout_stream(s1), k, m, t, M, T, b);
        for (int o = 0; o < 3; ++o) {
          values.insert(a[o]);
          CHECK(a[o] != b[o]);
        }
      }
    }
  CHECK(values.size() == static_cast<size_t>(K * M * T * 3));
  int shared = 0;
  for (float v : values) shared += controls.count(v) > 0 ? 1 : 0;
  CHECK(shared == 0);
  // Standard normal and uncorrelated between neighbouring sub-rollouts and outputs: 2 x 10^5
  // draws, mean and correlations within 4 standard errors (4 / sqrt(n)).
  const int n = 200000;
  double s = 0, ss = 0, c_m = 0, c_o = 0;
  for (int j = 0; j < n; ++j) {
    float a[3], b[3];
    subrollout_normals(subrollout_stream(s0), j / 50, 0, j % 50, 2, 50, a);
    subrollout_normals(subrollout_stream(s0), j / 50, 1, j % 50, 2, 50, b);
    s += a[0];
    ss += double(a[0]) * a[0];
    c_m += double(a[0]) * b[0];
    c_o += double(a[1]) * a[2];
  }
  const double se = 4.0 / std::sqrt(double(n));
  CHECK(std::abs(s / n) < se);
  CHECK(std::abs(ss / n - 1.0) < 4.0 * std::sqrt(2.0 / n));
  CHECK(std::abs(c_m / n) < se);
  CHECK(std::abs(c_o / n) < se);
  // The largest admissible problem keeps the hash counters 4 i + 3 below 2^32.
  OptimizerConfig big;
  big.horizon = 64;
  big.subrollouts = 32;
  big.rollouts = (1 << 30) / (32 * 64);
  CHECK(big.validate() == "");
  CHECK(4ULL * (subrollout_step_index(big.rollouts - 1, 31, 63, 32, 64)) + 3ULL < (1ULL << 32));
  big.rollouts += 1;
  CHECK(big.validate().find("2^30") != std::string::npos);
}

TEST_CASE("subrollout_mean: the fixed pairwise tree over the next power of two, then / M") {
  const float s[5] = {1.5f, 1e8f, -1e8f, 3.25f, 7.0f};
  // P = 8: ((s0 + s4) + (s2 + 0)) + ((s1 + 0) + (s3 + 0)), left to right as written.
  const float tree = ((s[0] + s[4]) + (s[2] + 0.f)) + ((s[1] + 0.f) + (s[3] + 0.f));
  CHECK(subrollout_mean(s, 5) == tree / 5.0f);
  CHECK(subrollout_mean(s, 1) == s[0]);
  const float four[4] = {2.f, 4.f, 8.f, 16.f};
  CHECK(subrollout_mean(four, 4) == 7.5f);
  const float strided[6] = {1.f, -9.f, 3.f, -9.f, 5.f, -9.f};
  CHECK(subrollout_mean(strided, 3, 2) == 3.0f);  // ((1 + 5) + (3 + 0)) / 3
}

// --- the learned model -------------------------------------------------------------------------

LwprDynamics trained_lwpr(const char* inputs) {
  LwprDynamics d;
  d.inputs = parse_lwpr_inputs(inputs);
  LwprConfig c;
  c.n_in = d.inputs.n;
  c.n_out = 3;
  c.init_D_spherical = d.inputs.n > 4 ? 0.15 : 6.0;
  c.init_alpha = 10.0;
  c.w_gen = 0.2;
  c.diag_only = true;
  REQUIRE(d.model.configure(c) == Status::kOk);
  const AnalyticModel a;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(0.2f, 0.4f), vel(-1.f, 1.f);
  std::normal_distribution<float> noise(0.f, 0.3f);
  for (int i = 0; i < 3000; ++i) {
    float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim], f[kMaxLwprInputs];
    for (int k = kRoll; k <= kYaw; ++k) x[k] = ang(rng);
    for (int k = kVx; k <= kVz; ++k) x[k] = vel(rng);
    u[kThrust] = thr(rng);
    a.derivative(x, u, xd);
    lwpr_features(d.inputs, x, u, f);
    double in[kMaxLwprInputs];
    for (int k = 0; k < d.inputs.n; ++k) in[k] = f[k];
    // Noisy targets, so the receptive fields carry a predictive variance.
    const double y[3] = {xd[kVx] + noise(rng), xd[kVy] + noise(rng), xd[kVz] + noise(rng)};
    REQUIRE(d.model.update(std::span<const double>(in, static_cast<size_t>(d.inputs.n)), y) ==
            Status::kOk);
  }
  for (int o = 0; o < 3; ++o) REQUIRE(d.model.num_rfs(o) >= 2);
  return d;
}

// The LWPR model without its tile forms: the optimizer takes the generic sub-rollout path.
struct StepOnly {
  static constexpr int kNoiseDim = 3;
  LwprModel4 m;
  LwprVariance variance = LwprVariance::kMixture;
  const QuadParams& params() const { return m.p; }
  void step(float* x, const float* u, float dt, const float* g) const noexcept {
    LwprModel4 mm = m;
    mm.variance = variance;
    mm.step(x, u, dt, g);
  }
};

Task pole_task() {
  Task task;
  task.arena.n_obstacles = 1;
  task.arena.obs_x_m[0] = 0.5f;
  task.arena.obs_y_m[0] = 0.1f;
  task.arena.obs_radius_m[0] = 0.1f;
  return task;
}

OptimizerConfig quad_config(int m, SubrolloutVariance v, std::uint64_t seed, int threads) {
  OptimizerConfig c;
  c.rollouts = 100;  // 4 tiles, the last one padded
  c.horizon = 30;
  c.iterations = 2;
  c.subrollouts = m;
  c.variance = v;
  c.seed = seed;
  c.threads = threads;
  return c;
}

template <class Model>
std::vector<float> fly_costs(const Model& model, const OptimizerConfig& c, Stamped<Plan>* last,
                             bool* shared) {
  const Task task = pole_task();
  SamplingOptimizer<Model, NavigationCost> o;
  REQUIRE(o.configure(c, model, NavigationCost{task.cost, task.arena, Goal{}}).empty());
  *shared = o.uses_shared_subrollouts();
  Stamped<State> s;
  s.value[kPz] = 1.0;
  s.value[kRoll] = 0.1;
  Goal g;
  g.position_m[0] = 1.5f;
  std::vector<float> costs;
  for (int call = 0; call < 3; ++call) {
    s.measured_ns += 20'000'000;
    REQUIRE(o.plan(s, g, last) == Status::kOk);
    costs.insert(costs.end(), o.costs(), o.costs() + c.rollouts);
    s.value[kPx] += 0.02;
  }
  return costs;
}

TEST_CASE("LWPR sub-rollouts: the shared path equals the generic path bit for bit") {
  const LwprRolloutModel r = make_lwpr_rollout_model(trained_lwpr("roll,pitch,yaw,thrust"), {});
  REQUIRE(r.model4.shared_prediction());
  for (SubrolloutVariance v : {SubrolloutVariance::kMixture, SubrolloutVariance::kConfidence}) {
    for (int m_n : {1, 4, 5}) {
      CAPTURE(to_string(v));
      CAPTURE(m_n);
      const OptimizerConfig c = quad_config(m_n, v, 3, 2);
      Stamped<Plan> ps, pg;
      bool shared = false, generic_shared = true;
      const std::vector<float> a = fly_costs(r.model4, c, &ps, &shared);
      const std::vector<float> b = fly_costs(StepOnly{r.model4}, c, &pg, &generic_shared);
      CHECK(shared);
      CHECK_FALSE(generic_shared);
      CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
      CHECK(std::memcmp(&ps.value, &pg.value, sizeof ps.value) == 0);
    }
  }
}

TEST_CASE(
    "LWPR sub-rollouts are reproducible for a seed and thread count, and depend on both "
    "the seed and the variance") {
  const LwprRolloutModel r = make_lwpr_rollout_model(trained_lwpr("roll,pitch,yaw,thrust"), {});
  Stamped<Plan> p1, p2, p3, p4, p5;
  bool shared = false;
  const auto a =
      fly_costs(r.model4, quad_config(4, SubrolloutVariance::kMixture, 3, 1), &p1, &shared);
  const auto b =
      fly_costs(r.model4, quad_config(4, SubrolloutVariance::kMixture, 3, 3), &p2, &shared);
  const auto c =
      fly_costs(r.model4, quad_config(4, SubrolloutVariance::kMixture, 4, 2), &p3, &shared);
  const auto d =
      fly_costs(r.model4, quad_config(4, SubrolloutVariance::kConfidence, 3, 2), &p4, &shared);
  const auto e = fly_costs(r.model4, quad_config(1, SubrolloutVariance::kMean, 3, 2), &p5, &shared);
  CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
  CHECK(std::memcmp(&p1.value, &p2.value, sizeof p1.value) == 0);
  int diff_seed = 0, diff_var = 0, diff_mean = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    diff_seed += a[i] != c[i];
    diff_var += a[i] != d[i];
    diff_mean += a[i] != e[i];
  }
  // Every rollout's cost moves with its draws; rollout 0 of the first iteration is noise-free in
  // its controls but not in its sub-rollouts, so it moves too.
  CHECK(diff_seed > static_cast<int>(a.size()) * 9 / 10);
  CHECK(diff_var > static_cast<int>(a.size()) * 9 / 10);
  CHECK(diff_mean > static_cast<int>(a.size()) * 9 / 10);
}

TEST_CASE("an LWPR model with velocity inputs flies sub-rollouts through the generic path") {
  const LwprRolloutModel r =
      make_lwpr_rollout_model(trained_lwpr("roll,pitch,yaw,thrust,vx,vy,vz"), {});
  REQUIRE(r.wide);
  CHECK_FALSE(r.model8.shared_prediction());
  Stamped<Plan> p;
  bool shared = true;
  const auto costs =
      fly_costs(r.model8, quad_config(4, SubrolloutVariance::kMixture, 3, 2), &p, &shared);
  CHECK_FALSE(shared);
  for (float s : costs) CHECK(std::isfinite(s));
}

TEST_CASE("plan() with sampled sub-rollouts allocates nothing after configure") {
  const LwprRolloutModel r = make_lwpr_rollout_model(trained_lwpr("roll,pitch,yaw,thrust"), {});
  const Task task = pole_task();
  for (bool per_step : {false, true}) {  // per_step with the stall exploration on
    CAPTURE(per_step);
    OptimizerConfig c = quad_config(8, SubrolloutVariance::kConfidence, 1, 2);
    if (per_step) {
      c.weighting = Weighting::kPerStep;
      c.stall_time_s = 0.05f;
    }
    SamplingOptimizer<LwprModel4, NavigationCost> o;
    REQUIRE(o.configure(c, r.model4, NavigationCost{task.cost, task.arena, Goal{}}).empty());
    REQUIRE(o.uses_shared_subrollouts());
    Stamped<State> s;
    s.value[kPz] = 1.0;
    Stamped<Plan> p;
    REQUIRE(o.plan(s, Goal{}, &p) == Status::kOk);  // threads started
    bool all_ok = true;
    const long before = test::allocations();
    for (int i = 0; i < 5; ++i) {
      s.measured_ns += 20'000'000;
      all_ok &= o.plan(s, Goal{}, &p) == Status::kOk;
    }
    const long allocated = test::allocations() - before;
    CHECK(allocated == 0);
    CHECK(all_ok);
  }
}

TEST_CASE("configs a model cannot fly are refused, naming the problem") {
  const Task task = pole_task();
  std::string err;
  OptimizerConfig c;
  c.subrollouts = 4;
  CHECK(make_cpu_optimizer(c, AnalyticModel{}, task, &err) == nullptr);
  CHECK(err.find("subrollouts must be 1") != std::string::npos);
  c.subrollouts = 1;
  c.variance = SubrolloutVariance::kConfidence;
  err.clear();
  CHECK(make_cpu_optimizer(c, AnalyticModel{}, task, &err) == nullptr);
  CHECK(err.find("deterministic") != std::string::npos);
  c.variance = SubrolloutVariance::kMean;
  CHECK(make_cpu_optimizer(c, AnalyticModel{}, task, &err) != nullptr);
  // Ranges.
  OptimizerConfig r;
  r.subrollouts = 0;
  CHECK(r.validate().find("subrollouts must be in [1, 32]") != std::string::npos);
  r.subrollouts = 33;
  CHECK(r.validate().find("subrollouts must be in [1, 32]") != std::string::npos);
  r.subrollouts = 32;
  CHECK(r.validate() == "");
  r.variance = SubrolloutVariance::kMean;
  CHECK(r.validate().find("identical copies") != std::string::npos);
  // auto: mean at M = 1, the mixture variance above.
  OptimizerConfig a;
  CHECK(a.effective_variance() == SubrolloutVariance::kMean);
  CHECK_FALSE(a.samples_model());
  a.subrollouts = 2;
  CHECK(a.effective_variance() == SubrolloutVariance::kMixture);
  SubrolloutVariance parsed = SubrolloutVariance::kAuto;
  CHECK(parse_variance("confidence", &parsed));
  CHECK(parsed == SubrolloutVariance::kConfidence);
  CHECK_FALSE(parse_variance("Mixture", &parsed));
}

}  // namespace
}  // namespace pi2rh
