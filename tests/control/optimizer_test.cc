// SamplingOptimizer against independent derivations: the PI^2 weights in closed form, one whole
// iteration re-implemented in double (tests/control/optimizer_reference.h), the control-cost term,
// clamping, NaN handling, the warm start and the config ranges.
#include <cmath>
#include <cstring>
#include <limits>

#include <doctest/doctest.h>

#include "control/sampling_optimizer.h"
#include "control/task.h"
#include "models/analytic_model.h"
#include "tests/control/optimizer_reference.h"

namespace pi2rh {
namespace {

using test::DoubleIntegrator;
using test::QuadraticCost;
using test::TileDoubleIntegrator;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();
const QuadParams kP;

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

// A short problem whose every rollout the reference recomputes: K = 45 is not a multiple of the
// 32-rollout tile (19 padding lanes), noise on every channel, held for 3 steps.
OptimizerConfig small_config(int rollouts) {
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
  return c;
}

Stamped<State> at(double p0, double v0, TimeNs t_ns = 0) {
  Stamped<State> s;
  s.value[kPx] = p0;
  s.value[kVx] = v0;
  s.measured_ns = t_ns;
  return s;
}

bool plan_finite(const Stamped<Plan>& p) {
  for (int t = 0; t < p.value.steps; ++t)
    for (int c = 0; c < kControlDim; ++c)
      if (!std::isfinite(p.value.u[t][c])) return false;
  return true;
}

template <class M, class C>
bool nominal_is_hover(const SamplingOptimizer<M, C>& o, int horizon) {
  for (int t = 0; t < horizon; ++t) {
    const Control& u = o.nominal(t);
    if (u[kCmdP] != 0.f || u[kCmdQ] != 0.f || u[kCmdR] != 0.f) return false;
    if (u[kThrust] != kP.hover_thrust_n()) return false;
  }
  return true;
}

// |a - b| <= tol, with the three values reported on failure.
#define CHECK_NEAR(a, b, tol)                                                          \
  do {                                                                                 \
    const double near_a = (a), near_b = (b), near_tol = (tol);                         \
    INFO("a = " << near_a << ", b = " << near_b << ", |a - b| <= tol = " << near_tol); \
    CHECK(std::abs(near_a - near_b) <= near_tol);                                      \
  } while (0)

// --- weights ---------------------------------------------------------------------------------

TEST_CASE("compute_weights: w_k = exp(-(S_k - S_min)/lambda) normalized, ESS 1/sum w^2") {
  // Negative costs occur once the control-cost term is on; the best rollout is not the first.
  const float costs[7] = {5.f, 2.f, 9.f, -1.5f, 30.f, 2.1f, -1.25f};
  for (const float lambda : {0.7f, 3.0f}) {
    CAPTURE(lambda);
    float w[7];
    const float ess = compute_weights(costs, 7, lambda, w);
    double s_min = costs[0];
    for (float s : costs) s_min = std::min<double>(s_min, s);
    double ex[7], sum = 0.0;
    for (int k = 0; k < 7; ++k) sum += ex[k] = std::exp(-(costs[k] - s_min) / lambda);
    double sum_sq = 0.0, sum_w = 0.0;
    for (int k = 0; k < 7; ++k) {
      const double x = (costs[k] - s_min) / lambda;
      // fast_exp's 2e-7 relative error, the argument's two float roundings (|x| 2^-23 relative
      // in exp), and the normalization's two roundings.
      const double tol = 2e-7 + std::abs(x) * 0x1p-23 + 2.0 * 0x1p-24;
      CAPTURE(k);
      CHECK(w[k] / w[3] == doctest::Approx(ex[k]).epsilon(tol).scale(0.0));  // w_best: k = 3
      CHECK(w[k] == doctest::Approx(ex[k] / sum).epsilon(2.0 * tol).scale(0.0));
      sum_w += w[k];
      sum_sq += (ex[k] / sum) * (ex[k] / sum);
    }
    CHECK(sum_w == doctest::Approx(1.0).epsilon(1e-6));  // 7 float roundings of <= 2^-24 each
    // ESS is dominated by the heaviest weights (|x| < 3: tol < 1e-6); 1e-5 leaves a factor 10.
    CHECK(ess == doctest::Approx(1.0 / sum_sq).epsilon(1e-5));
  }
  const float equal[4] = {3.f, 3.f, 3.f, 3.f};
  float w[4];
  CHECK(compute_weights(equal, 4, 0.1f, w) == 4.0f);  // exp(0) = 1 exactly: ESS exactly K
}

TEST_CASE("compute_weights: non-finite costs weigh 0; ESS 0 without a finite cost or lambda") {
  const float costs[5] = {3.f, kNaN, 1.f, kInf, 2.f};
  float w[5];
  const float ess = compute_weights(costs, 5, 1.0f, w);
  CHECK(w[1] == 0.f);
  CHECK(w[3] == 0.f);
  const double e0 = std::exp(-2.0), e4 = std::exp(-1.0), sum = e0 + 1.0 + e4;
  CHECK(w[0] == doctest::Approx(e0 / sum).epsilon(1e-6));
  CHECK(w[2] == doctest::Approx(1.0 / sum).epsilon(1e-6));
  CHECK(w[4] == doctest::Approx(e4 / sum).epsilon(1e-6));
  CHECK(ess == doctest::Approx(sum * sum / (e0 * e0 + 1.0 + e4 * e4)).epsilon(1e-5));

  const float none[3] = {kNaN, kInf, -kInf};
  CHECK(compute_weights(none, 3, 1.0f, w) == 0.f);
  for (int k = 0; k < 3; ++k) CHECK(w[k] == 0.f);
  // 1/lambda overflows float (lambda denormal): 0 * inf would make every weight NaN.
  CHECK(compute_weights(costs, 5, 1e-39f, w) == 0.f);
  for (int k = 0; k < 5; ++k) CHECK(w[k] == 0.f);
  CHECK(compute_weights(costs, 5, 0.f, w) == 0.f);
  CHECK(compute_weights(costs, 5, kNaN, w) == 0.f);
}

// --- one iteration against the reference -------------------------------------------------------

template <class Model>
void check_iteration_against_reference(int rollouts, float scale) {
  CAPTURE(scale);
  SamplingOptimizer<Model, QuadraticCost> o;
  const OptimizerConfig c = small_config(rollouts);
  QuadraticCost q;
  q.scale = scale;
  REQUIRE(o.configure(c, Model{}, q).empty());
  const bool tile = o.uses_tile_path();
  CAPTURE(tile);
  Control nom[kMaxHorizon];
  for (int t = 0; t < c.horizon; ++t) {
    nom[t][kCmdP] = 0.3f - 0.05f * static_cast<float>(t);
    nom[t][kCmdQ] = 0.2f;
    nom[t][kCmdR] = -0.1f;
    nom[t][kThrust] = kP.hover_thrust_n() + 0.02f;
    o.set_nominal(t, nom[t]);
  }
  Stamped<Plan> p;
  REQUIRE(o.plan(at(0.4, -0.2), Goal{}, &p) == Status::kOk);
  const test::ReferenceIteration r =
      test::reference_iteration(c, noise_stream(c.seed, 0), nom, kP, q, 0.4, -0.2);
  for (int k = 0; k < c.rollouts; ++k) {
    CAPTURE(k);
    CHECK_NEAR(o.costs()[k], r.cost[k], test::cost_rounding(c, r.abs_cost[k]));
  }
  double w_sum = 0.0;
  for (int k = 0; k < c.rollouts; ++k) w_sum += o.weights()[k];
  CHECK(w_sum == doctest::Approx(1.0).epsilon(c.rollouts * 0x1p-24));
  for (int k = c.rollouts; k < o.padded_rollouts(); ++k) CHECK(o.weights()[k] == 0.f);
  const double tol = test::update_tolerance(c, r);
  for (int t = 0; t < c.horizon; ++t) {
    for (int ch = 0; ch < kControlDim; ++ch) {
      CAPTURE(t);
      CAPTURE(ch);
      CHECK_NEAR(static_cast<double>(o.nominal(t)[ch]) - nom[t][ch],
                 r.update[static_cast<size_t>(t) * kControlDim + ch], tol);
    }
  }
}

TEST_CASE("one iteration equals the double-precision reference (K = 45: padding lanes; K = 64)") {
  for (int k : {45, 64}) {
    CAPTURE(k);
    check_iteration_against_reference<DoubleIntegrator>(k, 0.f);
    check_iteration_against_reference<TileDoubleIntegrator>(k, 0.f);
    check_iteration_against_reference<DoubleIntegrator>(k, 0.5f);  // with the control cost
    check_iteration_against_reference<TileDoubleIntegrator>(k, 0.5f);
  }
}

TEST_CASE("rollout 0 is noise-free: no perturbation, its cost a hand rollout of the nominal") {
  SamplingOptimizer<AnalyticModel, NavigationCost> o;
  OptimizerConfig c;
  c.rollouts = 64;
  c.iterations = 1;
  Task task;
  task.arena.n_obstacles = 1;
  task.arena.obs_x_m[0] = 0.6f;
  task.arena.obs_radius_m[0] = 0.1f;
  REQUIRE(o.configure(c, AnalyticModel{}, NavigationCost{task.cost, task.arena, Goal{}}).empty());
  for (int t = 0; t < c.horizon; ++t) {
    Control u;
    u[kCmdP] = 0.4f * std::sin(0.2f * static_cast<float>(t));
    u[kCmdQ] = 0.5f;
    u[kThrust] = 0.3f;
    o.set_nominal(t, u);
  }
  Control nom[kMaxHorizon];
  for (int t = 0; t < c.horizon; ++t) nom[t] = o.nominal(t);
  Stamped<State> s;
  s.value[kPz] = 1.0;
  Goal g;
  g.position_m[0] = 1.0f;
  Stamped<Plan> p;
  REQUIRE(o.plan(s, g, &p) == Status::kOk);
  for (int t = 0; t < c.horizon; ++t)
    for (int ch = 0; ch < kControlDim; ++ch) CHECK(o.perturbation(t, ch, 0) == 0.f);
  // The hand rollout: the nominal through AnalyticModel::step and the paper's state cost.
  AnalyticModel m;
  float x[kStateDim] = {};
  x[kPz] = 1.0f;
  int crashed = 0;
  double j = 0.0, j_abs = 0.0;
  for (int t = 0; t < c.horizon; ++t) {
    m.step(x, nom[t].v, c.dt_s, nullptr);
    const double q = state_cost(task.cost, task.arena, x, g.position_m, &crashed);
    j += q;
    j_abs += std::abs(q);
  }
  // Float sum of T terms against a double one: T 2^-24 of the summed terms.
  CHECK_NEAR(o.costs()[0], j, c.horizon * 0x1p-24 * j_abs);
  CHECK(o.costs()[1] != doctest::Approx(j).epsilon(1e-3));  // other rollouts are perturbed
}

TEST_CASE("with lambda -> 0 the update adds exactly the best rollout's clamped perturbation") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  OptimizerConfig c = di_config();
  c.lambda = 1e-3f;  // with the margin REQUIREd below, every other weight is at most e^-87
  REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
  Control nom[kMaxHorizon];
  for (int t = 0; t < c.horizon; ++t) {
    nom[t][kCmdP] = -0.5f;
    o.set_nominal(t, nom[t]);
  }
  Stamped<Plan> p;
  REQUIRE(o.plan(at(1.0, 0.0), Goal{}, &p) == Status::kOk);
  const test::ReferenceIteration r =
      test::reference_iteration(c, noise_stream(c.seed, 0), nom, kP, QuadraticCost{}, 1.0, 0.0);
  // eps_best is recomputed from the noise contract (tests/control/optimizer_reference.h), not
  // read back from the optimizer, so a wrong index, hold or clamp shows. The best rollout is the
  // reference's own argmin, with a margin over the runner-up (100 lambda = 0.1) far above float
  // rounding of S (~1e-5), so the float optimizer must agree on it.
  int best = 0, second = -1;
  for (int k = 1; k < c.rollouts; ++k) {
    if (r.cost[k] < r.cost[best]) {
      second = best;
      best = k;
    } else if (second < 0 || r.cost[k] < r.cost[second]) {
      second = k;
    }
  }
  REQUIRE(r.cost[second] - r.cost[best] > 100.0 * c.lambda);
  MESSAGE("best rollout " << best << ", S " << r.cost[best] << ", runner-up " << r.cost[second]);
  CHECK(o.weights()[best] == doctest::Approx(1.0).epsilon(1e-6));
  for (int t = 0; t < c.horizon; ++t) {
    CAPTURE(t);
    // nom + eps_best in float: one rounding of |u| <= 6 (ulp 4.8e-7); the other 511 weights,
    // each at most e^-87 (fast_exp's floor), add nothing visible.
    CHECK_NEAR(o.nominal(t)[kCmdP], nom[t][kCmdP] + r.e(best, t, kCmdP, c.horizon), 1e-6);
  }
}

// --- the control-cost term ---------------------------------------------------------------------

template <class Model>
void check_control_cost_closed_form() {
  SamplingOptimizer<Model, QuadraticCost> o;
  OptimizerConfig c = small_config(45);
  c.lambda = 0.7f;
  QuadraticCost q;
  q.wp = q.qv = q.r = 0.f;  // S_k is the control-cost term alone
  q.scale = 0.5f;
  REQUIRE(o.configure(c, Model{}, q).empty());
  // At hover the nominal equals the reference control: the term vanishes for every eps.
  Stamped<Plan> p;
  REQUIRE(o.plan(at(0.0, 0.0), Goal{}, &p) == Status::kOk);
  for (int k = 0; k < c.rollouts; ++k) {
    CAPTURE(k);
    CHECK(o.costs()[k] == 0.f);
  }
  // With a known offset from hover: S_k = lambda scale sum_t sum_c (nom_c - ref_c) eps_c / sd_c^2.
  const float off[kControlDim] = {0.5f, -0.3f, 0.2f, 0.05f};
  Control nom[kMaxHorizon];
  for (int t = 0; t < c.horizon; ++t) {
    for (int ch = 0; ch < kControlDim; ++ch) nom[t][ch] = off[ch];
    nom[t][kThrust] += kP.hover_thrust_n();
    o.set_nominal(t, nom[t]);
  }
  REQUIRE(o.plan(at(0.0, 0.0), Goal{}, &p) == Status::kOk);
  const std::uint32_t stream = noise_stream(c.seed, 1);  // the second iteration of this optimizer
  const double ref[kControlDim] = {0.0, 0.0, 0.0, kP.hover_thrust_n()};
  double max_abs = 0.0;
  for (int k = 0; k < c.rollouts; ++k) {
    double s = 0.0, s_abs = 0.0;
    for (int t = 0; t < c.horizon; ++t) {
      float u[4], eps[4];
      test::rollout_control(c, stream, k, t, nom[t], kP, u, eps);
      for (int ch = 0; ch < kControlDim; ++ch) {
        const double sd = c.noise_std[ch];
        const double term = c.lambda * q.scale * (nom[t][ch] - ref[ch]) * eps[ch] / (sd * sd);
        s += term;
        s_abs += std::abs(term);
      }
    }
    CAPTURE(k);
    CHECK_NEAR(o.costs()[k], s, test::cost_rounding(c, s_abs));
    if (k == 0) CHECK(o.costs()[k] == 0.f);
    max_abs = std::max(max_abs, std::abs(s));
  }
  CHECK(max_abs > 1.0);  // the term is far from 0 away from hover
}

TEST_CASE("control-cost term: 0 at hover, else lambda scale sum (u - u_hover) eps / sigma^2") {
  check_control_cost_closed_form<DoubleIntegrator>();
  check_control_cost_closed_form<TileDoubleIntegrator>();
}

// --- clamping ----------------------------------------------------------------------------------

TEST_CASE("controls are clamped in the rollouts and the clamped perturbation is averaged") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  OptimizerConfig c = small_config(200);
  c.noise_std[0] = c.noise_std[1] = 1.0f;
  c.noise_std[3] = 0.05f;
  QuadraticCost q;
  q.wp = q.qv = q.r = 0.f;  // every S_k = 0: all weights exactly 1/K
  REQUIRE(o.configure(c, DoubleIntegrator{}, q).empty());
  Control nom[kMaxHorizon];
  for (int t = 0; t < c.horizon; ++t) {
    nom[t][kCmdP] = kP.max_rate_rp_rad_s;   // at the upper limit
    nom[t][kCmdQ] = -kP.max_rate_rp_rad_s;  // at the lower limit
    nom[t][kCmdR] = 0.f;                    // inside
    nom[t][kThrust] = kP.max_thrust_n();    // at the upper limit
    o.set_nominal(t, nom[t]);
  }
  Stamped<Plan> p;
  REQUIRE(o.plan(at(0.0, 0.0), Goal{}, &p) == Status::kOk);
  const std::uint32_t stream = noise_stream(c.seed, 0);
  double mean[kMaxHorizon][kControlDim] = {}, eps_max[kControlDim] = {};
  int clamped = 0;
  for (int k = 0; k < c.rollouts; ++k) {
    for (int t = 0; t < c.horizon; ++t) {
      float u[4], eps[4];
      test::rollout_control(c, stream, k, t, nom[t], kP, u, eps);
      for (int ch = 0; ch < kControlDim; ++ch) {
        // The stored perturbation is clamped-minus-nominal (same float operations: 1 ulp slack).
        CHECK_NEAR(o.perturbation(t, ch, k), eps[ch], 0x1p-22 * (6.0 + std::abs(nom[t][ch])));
        mean[t][ch] += static_cast<double>(eps[ch]) / c.rollouts;
        eps_max[ch] = std::max<double>(eps_max[ch], std::abs(eps[ch]));
      }
      clamped += eps[kCmdP] == 0.f && k > 0;
      CHECK(eps[kCmdP] <= 0.f);
      CHECK(eps[kCmdQ] >= 0.f);
      CHECK(eps[kThrust] <= 0.f);
    }
  }
  CHECK(clamped > c.rollouts * c.horizon / 3);  // about half the draws hit the limit
  for (int t = 0; t < c.horizon; ++t) {
    CAPTURE(t);
    // The update moves inward by the mean clamped perturbation (about -0.4 sigma at a limit).
    // Float sum of K terms: at most K 2^-24 max|eps|; nom + d: one rounding of |nom|.
    for (int ch = 0; ch < kControlDim; ++ch)
      CHECK_NEAR(o.nominal(t)[ch] - nom[t][ch], mean[t][ch],
                 c.rollouts * 0x1p-24 * eps_max[ch] + 0x1p-23 * std::abs(nom[t][ch]));
    CHECK(o.nominal(t)[kCmdP] < kP.max_rate_rp_rad_s - 0.1f);
    CHECK(o.nominal(t)[kCmdQ] > -kP.max_rate_rp_rad_s + 0.1f);
    CHECK(o.nominal(t)[kThrust] < kP.max_thrust_n() - 0.005f);
  }
}

// --- NaN and non-finite results ------------------------------------------------------------------

TEST_CASE("rollouts whose cost is NaN get zero weight and the plan stays finite") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  const OptimizerConfig c = small_config(100);
  QuadraticCost q;
  q.nan_above = 0.6f;  // rollouts whose roll-rate command ever exceeds 0.6 rad/s cost NaN
  REQUIRE(o.configure(c, DoubleIntegrator{}, q).empty());
  Control nom[kMaxHorizon];
  for (int t = 0; t < c.horizon; ++t) nom[t] = o.nominal(t);
  Stamped<Plan> p;
  REQUIRE(o.plan(at(0.3, 0.0), Goal{}, &p) == Status::kOk);
  const test::ReferenceIteration r =
      test::reference_iteration(c, noise_stream(c.seed, 0), nom, kP, q, 0.3, 0.0);
  int n_nan = 0;
  double w_sum = 0.0;
  for (int k = 0; k < c.rollouts; ++k) {
    CAPTURE(k);
    if (std::isnan(r.cost[k])) {
      ++n_nan;
      CHECK(o.weights()[k] == 0.f);
    } else {
      CHECK(o.weights()[k] > 0.f);
      w_sum += o.weights()[k];
    }
  }
  MESSAGE(n_nan << " of " << c.rollouts << " rollouts cost NaN");
  REQUIRE(n_nan > 10);
  REQUIRE(n_nan < c.rollouts - 10);
  CHECK(w_sum == doctest::Approx(1.0).epsilon(c.rollouts * 0x1p-24));
  CHECK(plan_finite(p));
  CHECK(std::isfinite(o.stats().mean_cost));
  CHECK(std::isfinite(o.stats().min_cost));
  const double tol = test::update_tolerance(c, r);
  for (int t = 0; t < c.horizon; ++t)
    for (int ch = 0; ch < kControlDim; ++ch)
      CHECK_NEAR(o.nominal(t)[ch] - nom[t][ch], r.update[static_cast<size_t>(t) * kControlDim + ch],
                 tol);
}

// A failed plan: an error status, `out` untouched, and the warm start back at hover.
template <class M, class C>
void check_failed_plan(SamplingOptimizer<M, C>& o, int horizon, const Stamped<State>& s) {
  Stamped<Plan> p;
  p.value.steps = 7;
  p.value.u[0][kCmdP] = 42.f;
  const Status st = o.plan(s, Goal{}, &p);
  CHECK(st == Status::kNonFinite);
  CHECK(p.value.steps == 7);
  CHECK(p.value.u[0][kCmdP] == 42.f);
  CHECK(nominal_is_hover(o, horizon));
}

TEST_CASE("plan() fails, never kOk, when every rollout costs NaN") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  const OptimizerConfig c = small_config(64);
  QuadraticCost q;
  q.nan_above = -kInf;
  REQUIRE(o.configure(c, DoubleIntegrator{}, q).empty());
  for (int t = 0; t < c.horizon; ++t) o.set_nominal(t, Control{});
  check_failed_plan(o, c.horizon, at(0.3, 0.0));
}

TEST_CASE("plan() fails, never kOk, on a NaN nominal, and leaves no NaN warm start behind") {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  const OptimizerConfig c = small_config(64);
  REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
  Control bad;
  bad[kCmdR] = kNaN;
  o.set_nominal(4, bad);
  check_failed_plan(o, c.horizon, at(0.3, 0.0));
  Stamped<Plan> p;  // the next plan starts from hover and succeeds
  REQUIRE(o.plan(at(0.3, 0.0, 20'000'000), Goal{}, &p) == Status::kOk);
  CHECK(plan_finite(p));
}

TEST_CASE("plan() fails, never kOk, when lambda is so small that 1/lambda overflows") {
  for (const bool tile : {false, true}) {
    CAPTURE(tile);
    const OptimizerConfig c = small_config(64);
    SamplingOptimizer<DoubleIntegrator, QuadraticCost> a;
    SamplingOptimizer<TileDoubleIntegrator, QuadraticCost> b;
    if (!tile) {
      REQUIRE(a.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
      a.set_lambda_unchecked(1e-39f);  // validate() rejects this; plan() must catch it too
      check_failed_plan(a, c.horizon, at(0.3, 0.0));
    } else {
      REQUIRE(b.configure(c, TileDoubleIntegrator{}, QuadraticCost{}).empty());
      b.set_lambda_unchecked(1e-39f);
      check_failed_plan(b, c.horizon, at(0.3, 0.0));
    }
  }
}

// --- warm start --------------------------------------------------------------------------------

// An optimizer that explores nothing (all noise 0): plan() returns the shifted nominal unchanged.
struct Still {
  SamplingOptimizer<DoubleIntegrator, QuadraticCost> o;
  OptimizerConfig c = di_config();
  Still() {
    c.noise_std[0] = 0.f;
    REQUIRE(o.configure(c, DoubleIntegrator{}, QuadraticCost{}).empty());
  }
  void ramp() {
    for (int t = 0; t < c.horizon; ++t) {
      Control u;
      u[kCmdP] = 0.1f * static_cast<float>(t);
      o.set_nominal(t, u);
    }
  }
};

TEST_CASE("warm start shifts by the elapsed steps and fills the tail with hover") {
  Still w;
  Stamped<State> s;
  s.measured_ns = 1'000'000'000;
  Stamped<Plan> p;
  REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
  w.ramp();
  s.measured_ns += 3 * 50'000'000 + 1'000'000;  // 3 steps of 50 ms, plus jitter that rounds away
  REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
  CHECK(w.o.stats().shift_steps == 3);
  CHECK(p.value.t0_ns == s.measured_ns);
  CHECK(p.value.steps == w.c.horizon);
  for (int t = 0; t < w.c.horizon - 3; ++t)
    CHECK(p.value.u[t][kCmdP] == doctest::Approx(0.1 * (t + 3)));
  for (int t = w.c.horizon - 3; t < w.c.horizon; ++t) {
    CHECK(p.value.u[t][kCmdP] == 0.f);
    CHECK(p.value.u[t][kThrust] == kP.hover_thrust_n());
  }
  // The plan's zero-order hold picks the control for a time.
  CHECK(p.value.at(s.measured_ns + 120'000'000).v[kCmdP] == doctest::Approx(0.5f));
  CHECK(p.value.at(s.measured_ns - 5).v[kCmdP] == doctest::Approx(0.3f));
}

TEST_CASE("a shift of the horizon or more resets the whole plan to hover") {
  for (const TimeNs steps : {30, 31, 1000}) {  // horizon 30 steps of 50 ms
    CAPTURE(steps);
    Still w;
    Stamped<State> s;
    s.measured_ns = 1'000'000'000;
    Stamped<Plan> p;
    REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
    w.ramp();
    s.measured_ns += steps * 50'000'000;
    REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
    CHECK(w.o.stats().shift_steps == w.c.horizon);
    CHECK(nominal_is_hover(w.o, w.c.horizon));
  }
}

TEST_CASE("a state older than the last plan (negative elapsed time) does not shift") {
  for (const TimeNs back : {1, 50'000'000, 400'000'000}) {
    CAPTURE(back);
    Still w;
    Stamped<State> s;
    s.measured_ns = 1'000'000'000;
    Stamped<Plan> p;
    REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
    w.ramp();
    s.measured_ns -= back;
    REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
    CHECK(w.o.stats().shift_steps == 0);
    for (int t = 0; t < w.c.horizon; ++t) CHECK(p.value.u[t][kCmdP] == doctest::Approx(0.1 * t));
  }
}

TEST_CASE("reset() puts the warm start back to hover and forgets the last stamp") {
  Still w;
  Stamped<State> s;
  s.measured_ns = 1'000'000'000;
  Stamped<Plan> p;
  REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
  w.ramp();
  w.o.reset();
  CHECK(nominal_is_hover(w.o, w.c.horizon));
  s.measured_ns += 2 * 50'000'000;  // would shift by 2 had the stamp been kept
  REQUIRE(w.o.plan(s, Goal{}, &p) == Status::kOk);
  CHECK(w.o.stats().shift_steps == 0);
  for (int t = 0; t < w.c.horizon; ++t) {
    CHECK(p.value.u[t][kCmdP] == 0.f);
    CHECK(p.value.u[t][kThrust] == kP.hover_thrust_n());
  }
}

}  // namespace
}  // namespace pi2rh
