// LWPR benchmarks, called by the CLI (`pi2rh bench lwpr-cross`, `pi2rh bench lwpr`) and by
// tests/learning/lwpr_bench_test.cc.
// They print a table to `out`, progress to stderr, and write JSON to json_path unless it is empty.
// Deterministic for a seed (own RNG, no std:: distributions).
#pragma once

#include <array>
#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "learning/lwpr.h"

namespace pi2rh {

// f(x1, x2) = max(exp(-10 x1^2), exp(-50 x2^2), 1.25 exp(-5 (x1^2 + x2^2))) (lwpr.md §7).
double lwpr_cross_function(double x1, double x2);

// The training points of (b) and (c) below (for (c), x[i][1] = 0), as those runs draw them.
struct LwprTrainingSet {
  std::vector<std::array<double, 2>> x;
  std::vector<double> y;
};
LwprTrainingSet lwpr_cross_epochs_data(std::uint64_t seed);
LwprTrainingSet lwpr_hetero_1d_data(std::uint64_t seed);

// Pruning settings of a cross run (the defaults are LwprConfig's: w_prune 1 never prunes).
struct LwprPruneSetting {
  double w_prune = LwprConfig{}.w_prune;
  LwprPruneRule rule = LwprConfig{}.prune_rule;
};

struct LwprCrossResult {
  double nmse = 0.0;  // MSE on the noise-free 41 x 41 grid of [-1, 1]^2 / variance of the targets
  int n_rf = 0;
  std::uint64_t n_data = 0;
  std::uint64_t n_pruned = 0;
  double train_seconds = 0.0;
};

// (a) the reference example (example_c/cross.c): n_samples fresh samples, uniform noise +-0.05,
// init_D 50 I, init_alpha 250, w_gen 0.2. progress: one line per 1000 samples, or null.
LwprCrossResult lwpr_cross_fresh(std::uint64_t seed, int n_samples, std::ostream* progress,
                                 LwprPruneSetting prune = {});
// (b) matlab/test_lwpr_2D.m: 500 points, Gaussian noise sigma 0.1, 20 epochs of random
// permutations; init_D 25 I, init_alpha 250, w_gen 0.2, full D, meta 1, meta_rate 250.
LwprCrossResult lwpr_cross_epochs(std::uint64_t seed, int n_epochs, std::ostream* progress,
                                  LwprPruneSetting prune = {});

struct LwprHeteroResult {
  // Mean LWPR confidence bound on the two halves x in [0, 5) and [5, 10] (noise sd 0.1 x). The
  // low half holds the fast oscillation of sin(7.8 log(1 + x)) near 0, where the local models are
  // biased; LWPR's bound (built on leave-one-out errors) rightly grows there, so these two are
  // reported but not compared.
  double conf_low = 0.0, conf_high = 0.0;
  // The same on the part the RFs resolve, x in [2, 6) against [6, 10]: the bound and the mixture
  // variance must grow with the noise there.
  double conf_resolved_low = 0.0, conf_resolved_high = 0.0;
  double var_resolved_low = 0.0, var_resolved_high = 0.0;
  double nmse = 0.0;           // against the noise-free function on the 500-point test grid
  double nmse_resolved = 0.0;  // the same on the grid points with x >= 2
  int n_rf = 0;
  bool band_widens() const {
    return conf_resolved_high > conf_resolved_low && var_resolved_high > var_resolved_low;
  }
};
// (c) matlab/test_lwpr_1D.m: y = 10 sin(7.8 log(1+x)) / (1 + 0.1 x^2) + 5 + 0.1 x N(0,1),
// x ~ U[0, 10], 500 points, 20 epochs; init_D 20, init_alpha 40, penalty 1e-4, diagonal.
LwprHeteroResult lwpr_hetero_1d(std::uint64_t seed, int n_epochs, std::ostream* progress);

struct LwprNoiseResult {
  double var_low = 0.0, var_high = 0.0;  // mean Eq. 1 variance on x in [2, 6) and [6, 10]
  int n_rf = 0;
};
// (c') Noise recovery: y = 1 + 0.5 x + 0.1 x N(0,1), n_samples fresh samples x ~ U[0, 10], fixed
// metric (update_D off, init_D 20, no epochs). The mean is linear, so the local models are
// unbiased and the Eq. 1 variance should estimate the noise variance 0.01 x^2 itself.
LwprNoiseResult lwpr_hetero_noise(std::uint64_t seed, int n_samples);

// Runs (a), (b), (c). Returns 0 when (a) has nMSE <= 0.03 with <= 60 RFs and the confidence
// band of (c) widens with the noise (band_widens()); 1 otherwise; 2 when the JSON file cannot be
// written.
int run_lwpr_cross_benchmark(std::ostream& out, const std::string& json_path, std::uint64_t seed);

// Median time per update and per prediction (Lwpr::predict, predict_mean, flat mean and mean +
// variance) for the cross model and a quadrotor-like model (4 inputs, 3 outputs). Returns 0, or
// 2 when the JSON file cannot be written or a model does not fit the flat capacity.
int run_lwpr_speed_bench(std::ostream& out, const std::string& json_path);

}  // namespace pi2rh
