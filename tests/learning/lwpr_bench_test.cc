// The LWPR benchmark harness (apps/bench_lwpr.h): each result is judged against an independent
// reference: the brief's target, a second method on the same data, or the closed form of the
// generating noise.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "apps/bench_lwpr.h"

namespace pi2rh {
namespace {

double cross(double x1, double x2) {  // lwpr.md §7
  return std::max({std::exp(-10.0 * x1 * x1), std::exp(-50.0 * x2 * x2),
                   1.25 * std::exp(-5.0 * (x1 * x1 + x2 * x2))});
}
double hetero(double x) {  // matlab/test_lwpr_1D.m
  return 10.0 * std::sin(7.8 * std::log(1.0 + x)) / (1.0 + 0.1 * x * x) + 5.0;
}

// nMSE against truth on a grid of a Nadaraya-Watson (Gaussian kernel) smoother of the training
// set, at the best of a range of bandwidths h: an oracle choice, so the baseline is as good as
// this second method gets on these points.
template <class Grid, class Truth>
double best_kernel_smoother_nmse(const LwprTrainingSet& d, int dims, const Grid& grid,
                                 Truth truth) {
  double best = 1e300;
  for (double h = 0.02; h <= 0.6; h *= 1.15) {
    double sum_t = 0.0, sum_tt = 0.0, sse = 0.0;
    for (const auto& q : grid) {
      double sw = 0.0, swy = 0.0;
      for (std::size_t k = 0; k < d.y.size(); ++k) {
        double r2 = 0.0;
        for (int i = 0; i < dims; ++i) {
          const double e = d.x[k][static_cast<std::size_t>(i)] - q[static_cast<std::size_t>(i)];
          r2 += e * e;
        }
        const double w = std::exp(-0.5 * r2 / (h * h));
        sw += w;
        swy += w * d.y[k];
      }
      const double t = truth(q), p = sw > 0.0 ? swy / sw : 0.0;
      sse += (t - p) * (t - p);
      sum_t += t;
      sum_tt += t * t;
    }
    const double n = static_cast<double>(grid.size());
    best = std::min(best, (sse / n) / (sum_tt / n - (sum_t / n) * (sum_t / n)));
  }
  return best;
}

TEST_CASE("cross (a) meets the brief's target: nMSE <= 0.03 with <= 60 RFs") {
  // The reference example setting, full length (20 x 1000 samples; about 0.05 s here).
  const LwprCrossResult r = lwpr_cross_fresh(1, 20000, nullptr);
  CAPTURE(r.nmse);
  CAPTURE(r.n_rf);
  CHECK(r.n_data == 20000);
  CHECK(r.nmse <= 0.03);
  CHECK(r.n_rf <= 60);
}

TEST_CASE("cross (b) is as accurate as the best kernel smoother of the same 500 points") {
  // Local linear models with learnt metrics should do at least as well as a locally constant
  // smoother with a single, oracle-chosen bandwidth; 1.5x allows for the smoother's oracle
  // advantage (it sees the truth to pick h; LWPR does not).
  const LwprTrainingSet d = lwpr_cross_epochs_data(1);
  std::vector<std::array<double, 2>> grid;
  for (int i = 0; i <= 40; ++i) {
    for (int j = 0; j <= 40; ++j) grid.push_back({-1.0 + 0.05 * i, -1.0 + 0.05 * j});
  }
  const double baseline = best_kernel_smoother_nmse(
      d, 2, grid, [](const std::array<double, 2>& q) { return cross(q[0], q[1]); });
  const LwprCrossResult r = lwpr_cross_epochs(1, 20, nullptr);
  CAPTURE(r.nmse);
  CAPTURE(baseline);
  CHECK(r.n_data == 10000);
  CHECK(r.nmse <= 1.5 * baseline);
}

TEST_CASE("1-D (c): the band widens with the noise and the fit matches the best kernel smoother") {
  const LwprHeteroResult r = lwpr_hetero_1d(1, 20, nullptr);
  CAPTURE(r.conf_resolved_low);
  CAPTURE(r.conf_resolved_high);
  CAPTURE(r.var_resolved_low);
  CAPTURE(r.var_resolved_high);
  CHECK(r.band_widens());
  // Below x = 2 the function oscillates faster than the (c) setting's RFs resolve (init_D 20 and
  // the smoothness penalty keep them wide), so the comparison is on x >= 2, the same grid points.
  const LwprTrainingSet d = lwpr_hetero_1d_data(1);
  std::vector<std::array<double, 1>> grid;
  for (int k = 0; k < 500; ++k) {
    if (10.0 * k / 499 >= 2.0) grid.push_back({10.0 * k / 499});
  }
  const double baseline = best_kernel_smoother_nmse(
      d, 1, grid, [](const std::array<double, 1>& q) { return hetero(q[0]); });
  CAPTURE(r.nmse_resolved);
  CAPTURE(baseline);
  CHECK(r.nmse_resolved <= 1.5 * baseline);  // as for (b)
}

TEST_CASE("(c') the Eq. 1 variance recovers the closed-form noise variance 0.01 x^2") {
  // Noise sd 0.1 x: the mean of its variance over [a, b) is 0.01 (b^3 - a^3) / (3 (b - a)):
  // 0.1733 on [2, 6), 0.6533 on [6, 10], ratio 784 / 208 = 3.77. With a linear mean the local
  // models are unbiased and each RF's variance estimate is the weighted noise variance around
  // it. Tolerance 10%: ~3% sampling error of a variance from ~1500 effective samples per RF,
  // and RFs at x = 10 see data on one side only, which biases the top bin low by a few %.
  auto mean_noise = [](double a, double b) {
    return 0.01 * (b * b * b - a * a * a) / (3 * (b - a));
  };
  const double lo = mean_noise(2.0, 6.0), hi = mean_noise(6.0, 10.0);
  const LwprNoiseResult r = lwpr_hetero_noise(1, 20000);
  CAPTURE(r.var_low);
  CAPTURE(r.var_high);
  CHECK(r.var_low == doctest::Approx(lo).epsilon(0.10));
  CHECK(r.var_high == doctest::Approx(hi).epsilon(0.10));
  CHECK(r.var_high / r.var_low == doctest::Approx(hi / lo).epsilon(0.10));
}

TEST_CASE("run_lwpr_cross_benchmark prints a table, writes JSON and reports success") {
  const auto json = std::filesystem::temp_directory_path() / "pi2rh_lwpr_cross_test.json";
  std::ostringstream out;
  CHECK(run_lwpr_cross_benchmark(out, json.string(), 1) == 0);
  CHECK(out.str().find("(a) 20x1000") != std::string::npos);
  CHECK(out.str().find("(d) pruning rules") != std::string::npos);
  std::ifstream f(json);
  std::stringstream text;
  text << f.rdbuf();
  CHECK(text.str().find("\"benchmark\": \"lwpr_cross\"") != std::string::npos);
  CHECK(text.str().find("\"d_prune_rules\"") != std::string::npos);
  CHECK(text.str().find("\"pass\": true\n}") != std::string::npos);
  std::filesystem::remove(json);
}

}  // namespace
}  // namespace pi2rh
