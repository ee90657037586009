#include "learning/lwpr.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <doctest/doctest.h>

#include "core/fast_math.h"
#include "learning/lwpr_flat.h"
#include "learning/lwpr_flat_export.h"
#include "learning/lwpr_internal.h"
#include "tests/learning/alloc_probe.h"
#include "tests/learning/lwpr_test_util.h"

namespace pi2rh {
namespace {

using namespace pi2rh::test;  // NOLINT(google-build-using-namespace): test helpers

TEST_CASE("configure rejects bad parameters with a readable message") {
  Lwpr m;
  std::string err;
  LwprConfig c;
  c.n_in = 0;
  CHECK(m.configure(c, &err) == Status::kInvalidArgument);
  CHECK(err.find("n_in") != std::string::npos);
  CHECK_FALSE(m.configured());

  c = LwprConfig{};
  c.n_in = 2;
  c.init_D_full = {1.0, 2.0, 2.0, 1.0};  // eigenvalues 3 and -1
  c.diag_only = false;
  CHECK(m.configure(c, &err) == Status::kInvalidArgument);
  CHECK(err.find("positive definite") != std::string::npos);

  c.init_D_full = {2.0, 0.5, 0.5, 2.0};
  c.diag_only = true;
  CHECK(m.configure(c, &err) == Status::kInvalidArgument);
  CHECK(err.find("diag_only") != std::string::npos);

  c = LwprConfig{};
  c.w_gen = 1.5;
  CHECK(m.configure(c, &err) == Status::kInvalidArgument);
  CHECK(err.find("w_gen") != std::string::npos);

  c = LwprConfig{};
  c.n_out = 2;
  c.norm_out = {1.0};
  CHECK(m.configure(c, &err) == Status::kInvalidArgument);
  CHECK(err.find("norm_out") != std::string::npos);

  CHECK(LwprConfig{}.validate().empty());
}

TEST_CASE("reference defaults") {
  const LwprConfig c;
  CHECK(c.init_D_spherical == 25.0);
  CHECK(c.init_alpha == 50.0);
  CHECK(c.w_gen == 0.1);
  CHECK(c.w_prune == 1.0);
  CHECK(c.prune_rule == LwprPruneRule::kWider);  // lwpr_aux.c: prune = tr_max < tr_sec ? max : sec
  CHECK(c.diag_only);
  CHECK_FALSE(c.meta);
  CHECK(c.meta_rate == 250.0);
  CHECK(c.penalty == 1e-6);
  CHECK(c.init_lambda == 0.999);
  CHECK(c.final_lambda == 0.99999);
  CHECK(c.tau_lambda == 0.9999);
  CHECK(c.init_S2 == 1e-10);
  CHECK(c.add_threshold == 0.5);
  CHECK(c.update_D);
  CHECK(c.kernel == LwprKernel::kGaussian);
}

TEST_CASE("update validates its input and leaves the model untouched on NaN") {
  Lwpr m = make_model(cross_config());
  train_cross(m, 200, 1);
  const Lwpr before = m;
  const double x[2] = {0.1, std::nan("")};
  const double y[1] = {0.5};
  CHECK(m.update(x, y) == Status::kNonFinite);
  CHECK(m.same_state(before));
  const double x3[3] = {0, 0, 0};
  CHECK(m.update(x3, y) == Status::kInvalidArgument);
  Lwpr unconfigured;
  CHECK(unconfigured.update(x, y) == Status::kNotConfigured);
  LwprPrediction p[1];
  CHECK(m.predict(x, p) == Status::kNonFinite);
}

TEST_CASE("1-D linear: exact at once for a positive slope, error falling as 1/n for a negative") {
  // In 1-D the single PLS direction is the input itself, and the RF's weighted means of x and y
  // follow the same recursion, so the local slope is exact from the start (up to init_S2).
  // With a negative slope u flips sign during the first informative sample, whose contribution
  // to SSYres was made with the old sign (the reference library updates in the same order). That
  // one stale term is diluted by the n samples that follow, so the error falls like 1/n: n times
  // the error must not grow (a factor 2 allows the noise in how the later samples fall).
  for (double slope : {2.0, -2.0}) {
    CAPTURE(slope);
    LwprConfig c;
    c.init_D_spherical = 0.01;  // one RF covers [0, 1]
    Lwpr m = make_model(c);
    std::mt19937_64 g(2);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    auto max_err = [&] {
      double e = 0.0;
      for (double x = 0.0; x <= 1.0; x += 0.125) {
        const LwprPrediction p = m.predict_one(std::span<const double>(&x, 1), 0);
        e = std::max(e, std::abs(p.mean - (3.0 + slope * x)));
      }
      return e;
    };
    int n = 0;
    auto train_to = [&](int total) {
      for (; n < total; ++n) {
        const double x = u(g), y = 3.0 + slope * x;
        REQUIRE(m.update(std::span<const double>(&x, 1), std::span<const double>(&y, 1)) ==
                Status::kOk);
      }
      return max_err();
    };
    const double e6 = train_to(6);
    CHECK(m.num_rfs(0) == 1);
    if (slope > 0) {
      CHECK(e6 < 1e-8);  // rounding plus init_S2 = 1e-10
    } else {
      const double e26 = train_to(26), e206 = train_to(206), e2006 = train_to(2006);
      CAPTURE(e26);
      CAPTURE(e206);
      CAPTURE(e2006);
      CHECK(e26 > 1e-8);  // the stale term is really there (else this case tests nothing)
      CHECK(206.0 * e206 <= 2.0 * 26.0 * e26);
      CHECK(2006.0 * e2006 <= 2.0 * 206.0 * e206);
    }
  }
}

TEST_CASE("a linear function is learnt in 2-D with both PLS directions") {
  // Incremental PLS mixes statistics gathered under changing projections. Right after an RF is
  // created its first update carries no spread (the mean jumps to the sample), which leaves both
  // directions nearly parallel; u adapts with lambda_slow ~ 0.9999, so the fit becomes exact only
  // slowly (as in the reference library). Measured max errors after 3000 samples, seeds 1-10:
  // 0.003-0.19 on a function with range 5; with this seed 0.036.
  LwprConfig c;
  c.n_in = 2;
  c.init_D_spherical = 0.05;
  Lwpr m = make_model(c);
  auto f = [](const std::vector<double>& x) { return 1.0 + 0.5 * x[0] - 2.0 * x[1]; };
  for (const auto& x : random_points(3000, 2, -1.0, 1.0, 1)) {
    const double y = f(x);
    REQUIRE(m.update(x, std::span<const double>(&y, 1)) == Status::kOk);
  }
  CHECK(m.num_rfs(0) == 1);
  CHECK(m.rf_info(0, 0).n_reg == 2);
  double e = 0.0;
  for (const auto& x : random_points(200, 2, -0.8, 0.8, 8))
    e = std::max(e, std::abs(m.predict_one(x, 0).mean - f(x)));
  CHECK(e < 0.1);
}

TEST_CASE("RFs are added where the data appears, and only there") {
  LwprConfig c;
  c.init_D_spherical = 50.0;
  Lwpr m = make_model(c);
  std::mt19937_64 g(3);
  std::uniform_real_distribution<double> ua(0.0, 1.0), ub(3.0, 4.0);
  for (int i = 0; i < 500; ++i) {
    const double x = ua(g), y = std::sin(3.0 * x);
    REQUIRE(m.update(std::span<const double>(&x, 1), std::span<const double>(&y, 1)) ==
            Status::kOk);
  }
  const int n_a = m.num_rfs(0);
  CHECK(n_a >= 2);
  for (int k = 0; k < n_a; ++k) {
    const double cx = m.rf_info(0, k).c[0];
    CHECK(cx >= 0.0);
    CHECK(cx <= 1.0);
  }
  const double probe = 0.5;
  const LwprPrediction before = m.predict_one(std::span<const double>(&probe, 1), 0);
  for (int i = 0; i < 500; ++i) {
    const double x = ub(g), y = std::cos(x);
    REQUIRE(m.update(std::span<const double>(&x, 1), std::span<const double>(&y, 1)) ==
            Status::kOk);
  }
  CHECK(m.num_rfs(0) > n_a);
  for (int k = n_a; k < m.num_rfs(0); ++k) {
    const double cx = m.rf_info(0, k).c[0];
    CHECK(cx >= 3.0);
    CHECK(cx <= 4.0);
  }
  // Data far away leaves the first region's RFs untouched (their activations are below the gate).
  const LwprPrediction after = m.predict_one(std::span<const double>(&probe, 1), 0);
  CHECK(same_bits(before.mean, after.mean));
}

// Two RFs of a 1-D model with known centres and widths, set through the text file: RF 0 at c = 0
// with D = 1, RF 1 at c = 0.5 with D = 4 (the narrower). update_D is off, so the widths the
// pruning step compares are exactly these.
Lwpr two_overlapping_rfs(LwprPruneRule rule) {
  LwprConfig c;
  c.init_D_spherical = 1.0;
  c.update_D = false;
  c.w_gen = 0.1;
  c.prune_rule = rule;
  Lwpr m = make_model(c);
  for (double x : {0.0, 3.0}) {  // exp(-0.5 * 3^2) = 0.011 < w_gen: the second sample adds RF 1
    const double y = 1.0 + x;
    REQUIRE(m.update(std::span<const double>(&x, 1), std::span<const double>(&y, 1)) ==
            Status::kOk);
  }
  REQUIRE(m.num_rfs(0) == 2);
  std::ostringstream os;
  m.write_text(os);
  std::istringstream in(os.str());
  std::string text, line;
  bool in_rf1 = false;
  while (std::getline(in, line)) {
    if (line.rfind("rf ", 0) == 0) in_rf1 = line == "rf 1";
    if (line.rfind("w_prune ", 0) == 0) line = "w_prune 0.5";
    if (in_rf1 && line.rfind("c ", 0) == 0) line = "c 0.5";
    if (in_rf1 && line.rfind("D ", 0) == 0) line = "D 4";
    if (in_rf1 && line.rfind("M ", 0) == 0) line = "M 2";  // D = M^T M
    text += line + '\n';
  }
  std::istringstream edited(text);
  Lwpr out = Lwpr::read_text(edited);
  REQUIRE(out.rf_info(0, 1).c[0] == 0.5);
  REQUIRE(out.rf_info(0, 1).D[0] == 4.0);
  REQUIRE(out.config().w_prune == 0.5);
  return out;
}

TEST_CASE(
    "pruning removes the RF the rule names: larger trace(D) for narrower, smaller for wider") {
  // Activations w = exp(-D (x - c)^2 / 2): at x = 0.3, RF 0 0.956 (most active) and RF 1 0.923; at
  // x = 0.45, RF 0 0.904 and RF 1 0.995 (most active). Both exceed w_prune = 0.5, neither is below
  // w_gen, so the step prunes exactly one; both orders of activation are covered.
  struct Case {
    LwprPruneRule rule;
    double x;
    double survivor_c, survivor_d;
  };
  for (const Case& k :
       {Case{LwprPruneRule::kNarrower, 0.3, 0.0, 1.0},
        Case{LwprPruneRule::kNarrower, 0.45, 0.0, 1.0}, Case{LwprPruneRule::kWider, 0.3, 0.5, 4.0},
        Case{LwprPruneRule::kWider, 0.45, 0.5, 4.0}}) {
    CAPTURE(static_cast<int>(k.rule));
    CAPTURE(k.x);
    Lwpr m = two_overlapping_rfs(k.rule);
    const double y = 1.0;
    REQUIRE(m.update(std::span<const double>(&k.x, 1), std::span<const double>(&y, 1)) ==
            Status::kOk);
    CHECK(m.n_pruned(0) == 1);
    REQUIRE(m.num_rfs(0) == 1);
    CHECK(m.rf_info(0, 0).c[0] == k.survivor_c);  // centres never move
    CHECK(m.rf_info(0, 0).D[0] == k.survivor_d);  // update_D is off
  }
}

TEST_CASE("on the cross stream with w_prune 0.5 each rule removes its RF in every clear case") {
  for (LwprPruneRule rule : {LwprPruneRule::kNarrower, LwprPruneRule::kWider}) {
    CAPTURE(static_cast<int>(rule));
    LwprConfig c = cross_config();
    c.w_prune = 0.5;
    c.prune_rule = rule;
    Lwpr m = make_model(c);
    Lwpr no_prune = make_model(cross_config());
    std::mt19937_64 g(11);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int checked = 0;
    for (int i = 0; i < 6000; ++i) {
      const double x[2] = {u(g), u(g)};
      const double y = cross_function(x[0], x[1]) + 0.05 * u(g);
      // Activations of all RFs before the update, to identify the two most active ones.
      const int n_before = m.num_rfs(0);
      std::vector<LwprRfInfo> info;
      std::vector<double> w;
      for (int k = 0; k < n_before; ++k) {
        info.push_back(m.rf_info(0, k));
        const LwprRfInfo& r = info.back();
        const double d0 = x[0] - r.c[0], d1 = x[1] - r.c[1];
        w.push_back(
            std::exp(-0.5 * (r.D[0] * d0 * d0 + 2.0 * r.D[1] * d0 * d1 + r.D[3] * d1 * d1)));
      }
      const std::uint64_t pruned_before = m.n_pruned(0);
      REQUIRE(m.update(x, std::span<const double>(&y, 1)) == Status::kOk);
      REQUIRE(no_prune.update(x, std::span<const double>(&y, 1)) == Status::kOk);
      if (m.n_pruned(0) == pruned_before) continue;
      REQUIRE(m.num_rfs(0) == n_before - 1);
      int i1 = -1, i2 = -1;
      for (int k = 0; k < n_before; ++k) {
        if (i1 < 0 || w[static_cast<std::size_t>(k)] > w[static_cast<std::size_t>(i1)]) {
          i2 = i1;
          i1 = k;
        } else if (i2 < 0 || w[static_cast<std::size_t>(k)] > w[static_cast<std::size_t>(i2)]) {
          i2 = k;
        }
      }
      auto trace = [](const LwprRfInfo& r) { return r.D[0] + r.D[3]; };
      const int narrower =
          trace(info[static_cast<std::size_t>(i1)]) > trace(info[static_cast<std::size_t>(i2)])
              ? i1
              : i2;
      const int wider = narrower == i1 ? i2 : i1;
      const int victim = rule == LwprPruneRule::kNarrower ? narrower : wider;
      const int survivor = victim == narrower ? wider : narrower;
      auto present = [&m](const std::vector<double>& centre) {
        for (int k = 0; k < m.num_rfs(0); ++k) {
          if (m.rf_info(0, k).c == centre) return true;
        }
        return false;
      };
      // The rule compares trace(D) after this sample's metric updates; the test sees the traces
      // before, so it judges only clear cases (the updates change a trace by a few percent).
      const double ratio = trace(info[static_cast<std::size_t>(narrower)]) /
                           trace(info[static_cast<std::size_t>(wider)]);
      if (ratio < 1.05) continue;
      CHECK_FALSE(present(info[static_cast<std::size_t>(victim)].c));
      CHECK(present(info[static_cast<std::size_t>(survivor)].c));
      ++checked;
    }
    CHECK(m.n_pruned(0) > 0);
    CHECK(checked >= 10);  // enough clear cases to judge the rule (not a property of it)
    CHECK(no_prune.n_pruned(0) == 0);
    CHECK(m.num_rfs(0) < no_prune.num_rfs(0));
  }
}

TEST_CASE("the confidence bound grows away from the data; the variance is the noise inside") {
  LwprConfig c;
  c.init_D_spherical = 20.0;
  Lwpr m = make_model(c);
  std::mt19937_64 g(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> nrm(0.0, 0.1);
  for (int i = 0; i < 3000; ++i) {
    const double x = u(g), y = 0.5 * x + nrm(g);
    REQUIRE(m.update(std::span<const double>(&x, 1), std::span<const double>(&y, 1)) ==
            Status::kOk);
  }
  auto at = [&m](double x) { return m.predict_one(std::span<const double>(&x, 1), 0); };
  const LwprPrediction inside = at(0.5);
  // Leaving the data [0, 1], the weight sum falls and the bound widens monotonically.
  double last_conf = inside.conf, last_sum_w = inside.sum_w;
  for (double x : {1.0, 1.1, 1.2, 1.3, 1.5}) {
    CAPTURE(x);
    const LwprPrediction p = at(x);
    CHECK(p.sum_w > 0.0);
    CHECK(p.sum_w < last_sum_w);
    CHECK(p.conf > last_conf);
    last_conf = p.conf;
    last_sum_w = p.sum_w;
  }
  CHECK(at(1.5).conf > 10.0 * inside.conf);
  // The mixture variance (normalized weights) estimates the noise variance 0.01 inside. It does
  // not grow with distance: with one RF left, s2 = noise (1 + w h) and w h -> 0 (lwpr.h).
  CHECK(inside.variance == doctest::Approx(0.01).epsilon(0.2));
  CHECK(at(1.3).variance == doctest::Approx(inside.variance).epsilon(0.1));
  const LwprPrediction far = at(30.0);
  CHECK(far.sum_w == 0.0);
  CHECK(far.mean == 0.0);
  CHECK(far.conf == kLwprNoSupport);
  CHECK(far.variance == kLwprNoSupport);
  // conf^2 = variance / sum_w (the division by sum_w is outside the square root, §4).
  CHECK(inside.conf * inside.conf ==
        doctest::Approx(inside.variance / inside.sum_w).epsilon(1e-12));
}

TEST_CASE("the Jacobian matches finite differences") {
  Lwpr m = make_model(quad_config());
  train_quad(m, 3000, 4);
  for (const auto& x : random_points(20, 4, -0.3, 0.3, 9)) {
    std::vector<double> xq = x;
    xq[3] = 0.3 + 0.1 * x[3];
    std::vector<double> y(3), jac(12);
    REQUIRE(m.predict_jacobian(xq, y, jac, 0.0) == Status::kOk);
    std::vector<double> ym(3);
    REQUIRE(m.predict_mean(xq, ym, 0.0) == Status::kOk);
    for (int o = 0; o < 3; ++o)
      CHECK(y[static_cast<std::size_t>(o)] ==
            doctest::Approx(ym[static_cast<std::size_t>(o)]).epsilon(1e-12));
    for (int j = 0; j < 4; ++j) {
      const double h = 1e-6;
      std::vector<double> xp = xq, xm = xq, yp(3), yn(3);
      xp[static_cast<std::size_t>(j)] += h;
      xm[static_cast<std::size_t>(j)] -= h;
      REQUIRE(m.predict_mean(xp, yp, 0.0) == Status::kOk);
      REQUIRE(m.predict_mean(xm, yn, 0.0) == Status::kOk);
      for (int o = 0; o < 3; ++o) {
        const double fd =
            (yp[static_cast<std::size_t>(o)] - yn[static_cast<std::size_t>(o)]) / (2 * h);
        // Central differences: truncation O(h^2), rounding ~1e-16 * |y| / h.
        CHECK(jac[static_cast<std::size_t>(o * 4 + j)] ==
              doctest::Approx(fd).epsilon(1e-5).scale(1.0));
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Real-time properties

TEST_CASE("predictions do not allocate") {
  Lwpr m = make_model(quad_config());
  train_quad(m, 2000, 1);
  auto flat = std::make_unique<LwprFlat<4, 3, 64>>();
  REQUIRE(export_lwpr_flat(m, *flat) == Status::kOk);
  const auto pts = random_points(200, 4, -0.4, 0.4, 3);
  std::vector<LwprPrediction> p(3);
  std::vector<double> y(3), jac(12);
  float fm[3], fv[3];
  double sink = 0.0;
  const long before = alloc_stats().calls;
  for (const auto& x : pts) {
    REQUIRE(m.predict(x, p) == Status::kOk);
    REQUIRE(m.predict_mean(x, y) == Status::kOk);
    REQUIRE(m.predict_jacobian(x, y, jac) == Status::kOk);
    sink += m.predict_one(x, 1).mean + p[0].variance + y[2] + jac[5];
    const float xf[4] = {static_cast<float>(x[0]), static_cast<float>(x[1]),
                         static_cast<float>(x[2]), static_cast<float>(x[3])};
    lwpr_flat_predict(*flat, xf, fm, fv);
    sink += fm[0] + fv[2];
  }
  const long after = alloc_stats().calls;
  CHECK(after == before);
  CHECK(std::isfinite(sink));
  // The counter works: an update that adds an RF allocates.
  Lwpr fresh = make_model(quad_config());
  const double x[4] = {0, 0, 0, 0.3}, yy[3] = {0, 0, 0};
  const long b2 = alloc_stats().calls;
  REQUIRE(fresh.update(x, yy) == Status::kOk);
  CHECK(alloc_stats().calls > b2);
}

TEST_CASE("concurrent predictions give the single-threaded answers") {
  Lwpr m = make_model(cross_config());
  train_cross(m, 5000, 4);
  const auto pts = random_points(2000, 2, -1.1, 1.1, 5);
  std::vector<LwprPrediction> ref(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    REQUIRE(m.predict(pts[i], std::span<LwprPrediction>(&ref[i], 1)) == Status::kOk);
  }
  constexpr int kThreads = 4;
  std::vector<int> mismatches(kThreads, 0);
  std::vector<std::thread> threads;
  threads.reserve(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int rep = 0; rep < 5; ++rep) {
        for (std::size_t k = 0; k < pts.size(); ++k) {
          const std::size_t i =
              (k * 7 + static_cast<std::size_t>(t) * 131) % pts.size();  // different orders
          LwprPrediction p;
          if (m.predict(pts[i], std::span<LwprPrediction>(&p, 1)) != Status::kOk ||
              !same_bits(p.mean, ref[i].mean) || !same_bits(p.conf, ref[i].conf) ||
              !same_bits(p.variance, ref[i].variance)) {
            ++mismatches[static_cast<std::size_t>(t)];
          }
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < kThreads; ++t) CHECK(mismatches[static_cast<std::size_t>(t)] == 0);
}

TEST_CASE("training is deterministic") {
  Lwpr a = make_model(cross_config()), b = make_model(cross_config());
  train_cross(a, 2000, 9);
  train_cross(b, 2000, 9);
  CHECK(a.same_state(b));
  train_cross(b, 1, 10);
  CHECK_FALSE(a.same_state(b));
}

// ---------------------------------------------------------------------------------------------
// Flat export

template <int I, int O, int R>
void check_flat_matches(const Lwpr& m, const std::vector<std::vector<double>>& pts) {
  auto flat = std::make_unique<LwprFlat<I, O, R>>();
  std::string err;
  REQUIRE_MESSAGE(export_lwpr_flat(m, *flat, &err) == Status::kOk, err);
  std::vector<LwprPrediction> p(static_cast<std::size_t>(m.n_out()));
  double max_mean_err = 0.0, max_var_err = 0.0;
  int supported = 0, unsupported = 0;
  for (const auto& x : pts) {
    REQUIRE(m.predict(x, p) == Status::kOk);
    float xf[I] = {};
    for (int i = 0; i < m.n_in(); ++i) xf[i] = static_cast<float>(x[static_cast<std::size_t>(i)]);
    float xn[I];
    lwpr_flat_normalize(*flat, xf, xn);
    float mean_all[O], var_all[O];
    lwpr_flat_predict(*flat, xf, mean_all, var_all);
    for (int o = 0; o < m.n_out(); ++o) {
      const LwprPrediction& d = p[static_cast<std::size_t>(o)];
      float mb, vb, mf, vf, mo;
      const float swb = lwpr_flat_predict_blocked(*flat, o, xn, &mb, &vb);
      const float swf = lwpr_flat_predict_fused(*flat, o, xn, &mf, &vf);
      lwpr_flat_predict_blocked(*flat, o, xn, &mo, static_cast<float*>(nullptr));
      CHECK(mean_all[o] == mb);
      CHECK(var_all[o] == vb);
      CHECK(mo == mb);
      if (d.sum_w == 0.0) {
        ++unsupported;
        CHECK(swb == 0.0f);
        CHECK(mb == 0.0f);
        CHECK(vb == kLwprFlatNoSupport);
        CHECK(vf == kLwprFlatNoSupport);
        continue;
      }
      ++supported;
      // Float against double: relative errors of a few 1e-7 in q and w; the mean is a weighted
      // average of local values, so its error scales with their spread (bounded by the range).
      const double scale_m = 1.0 + std::abs(d.mean);
      for (float mean_f : {mb, mf})
        max_mean_err = std::max(max_mean_err, std::abs(mean_f - d.mean) / scale_m);
      for (float var_f : {vb, vf})
        max_var_err = std::max(max_var_err, std::abs(var_f - d.variance) / d.variance);
      CHECK(swb == doctest::Approx(d.sum_w).epsilon(1e-4));
      CHECK(swf == doctest::Approx(d.sum_w).epsilon(1e-4));
    }
  }
  CAPTURE(max_mean_err);
  CAPTURE(max_var_err);
  CHECK(supported > 0);
  CHECK(max_mean_err < 1e-5);  // measured <= 8e-7 on these models
  CHECK(max_var_err < 2e-4);   // measured <= 2e-5
}

TEST_CASE("flat export predicts what Lwpr::predict does (mean and variance)") {
  SUBCASE("cross 2-D diagonal, Gaussian, padded inputs") {
    Lwpr m = make_model(cross_config());
    train_cross(m, 20000, 1);
    const auto pts = random_points(3000, 2, -1.5, 1.5, 31);
    check_flat_matches<2, 1, 64>(m, pts);
    check_flat_matches<4, 2, 64>(m, pts);  // more input and output capacity than used
  }
  SUBCASE("full D with meta learning, normalized inputs, 2 outputs") {
    LwprConfig c = cross_config();
    c.diag_only = false;
    c.meta = true;
    c.init_D_spherical = 25.0;
    c.n_out = 2;
    c.norm_in = {0.7, 1.3};
    c.norm_out = {2.0, 0.5};
    Lwpr m = make_model(c);
    train_cross(m, 8000, 2);
    check_flat_matches<2, 2, 128>(m, random_points(3000, 2, -1.2, 1.2, 32));
  }
  SUBCASE("quadrotor-like 4-D, 3 outputs") {
    Lwpr m = make_model(quad_config());
    train_quad(m, 5000, 3);
    auto pts = random_points(3000, 4, -0.6, 0.6, 33);
    for (auto& x : pts) x[3] = 0.35 + 0.4 * x[3];
    check_flat_matches<4, 3, 64>(m, pts);
  }
  SUBCASE("1-D bisquare") {
    LwprConfig c;
    c.kernel = LwprKernel::kBisquare;
    c.init_D_spherical = 20.0;
    Lwpr m = make_model(c);
    std::mt19937_64 g(6);
    std::uniform_real_distribution<double> u(0.0, 3.0);
    for (int i = 0; i < 4000; ++i) {
      const double x = u(g), y = std::sin(2.0 * x) + 0.05 * u(g);
      REQUIRE(m.update(std::span<const double>(&x, 1), std::span<const double>(&y, 1)) ==
              Status::kOk);
    }
    check_flat_matches<1, 1, 64>(m, random_points(3000, 1, -0.5, 3.5, 34));
  }
}

TEST_CASE("flat export refuses models beyond its capacity") {
  Lwpr m = make_model(cross_config());
  train_cross(m, 20000, 1);
  REQUIRE(m.num_rfs(0) > 16);
  auto small = std::make_unique<LwprFlat<2, 1, 16>>();
  std::string err;
  CHECK(export_lwpr_flat(m, *small, &err) == Status::kInvalidArgument);
  CHECK(err.find("capacity") != std::string::npos);
  auto narrow = std::make_unique<LwprFlat<1, 1, 64>>();
  CHECK(export_lwpr_flat(m, *narrow, &err) == Status::kInvalidArgument);
  CHECK(err.find("inputs") != std::string::npos);
  Lwpr unconfigured;
  CHECK(export_lwpr_flat(unconfigured, *narrow, &err) == Status::kInvalidArgument);
}

TEST_CASE("the double exp of the activations matches std::exp to a few ulp") {
  double max_rel = 0.0;
  for (double a = -700.0; a <= 0.0; a += 0.0137) {
    const double ref = std::exp(a);
    max_rel = std::max(max_rel, std::abs(lwpr_detail::exp_nonpositive(a) - ref) / ref);
  }
  CHECK(max_rel < 5e-16);  // about 2 ulp
  CHECK(lwpr_detail::exp_nonpositive(0.0) == 1.0);
  CHECK(lwpr_detail::exp_nonpositive(-1e6) > 0.0);  // clamped, never NaN or negative
}

TEST_CASE("fast_exp (the one float exp) is within 1e-7 relative of std::exp on [-87, 88]") {
  // Every 61st float of the range the rollouts and the LWPR activations use (arguments <= 0) and
  // of the positive side. This file is compiled without FMA, where the last Horner step rounds
  // twice: half an ulp of p r (<= 0.41: 3.0e-8) and half an ulp of the result (5.96e-8 just above
  // 1), plus half an ulp of r (1.5e-8): at most 1.05e-7, and the exp it replaced in lwpr_flat.h
  // reached 1.02e-7 here.
  double max_rel = 0.0;
  for (float sign : {-1.0f, 1.0f}) {
    const float limit = sign < 0.0f ? 87.0f : 88.0f;
    for (std::uint32_t u = 0;; u += 61) {
      const float m = std::bit_cast<float>(u);
      if (m > limit) break;
      const float x = sign * m;
      const double ref = std::exp(static_cast<double>(x));
      max_rel = std::max(max_rel, std::abs(static_cast<double>(fast_exp(x)) - ref) / ref);
    }
  }
  CAPTURE(max_rel);
  CHECK(max_rel < 1.0e-7);  // exhaustively 9.95e-8 (see fast_exp)
  CHECK(fast_exp(0.0f) == 1.0f);
  CHECK(fast_exp(-1000.0f) > 0.0f);  // saturates at exp(-87), never 0, NaN or negative
  CHECK(fast_exp(-1000.0f) < 1.7e-38f);
}

}  // namespace
}  // namespace pi2rh
