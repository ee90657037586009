// LWPR: Locally Weighted Projection Regression (Vijayakumar, D'Souza & Schaal, Neural Computation
// 17(12), 2005), following the behaviour of the Klanke/Vijayakumar reference library 1.2.6
// (shared/reference/lwpr.md; section numbers below refer to that note).
//
// One Lwpr holds n_in inputs and n_out outputs; each output has its own receptive fields (RFs).
// Units: inputs and outputs are in the caller's units; internally they are divided by norm_in and
// norm_out, and D (the RF distance metric) is in (normalized input)^-2.
//
// Real-time contract:
//  * predict*() are const, noexcept, allocation-free and safe to call from several threads at once
//    on the same model: scratch lives on the stack and nothing is written (the reference library
//    writes through its const model pointer). n_in <= kLwprMaxIn is enforced at configure().
//  * update() is training: it may allocate (new RFs) and is not real-time safe. It must not run
//    concurrently with anything else on the same model.
//  * configure() returns a status; the file functions throw LwprFileError with a message.
//
// Where the C library and the Matlab code differ (§5) we chose:
//  1. pruning: both rules are offered (LwprConfig::prune_rule): remove the RF with the larger
//     trace(D), the narrower one (Matlab and the doc), or the one with the smaller trace, the
//     wider one (C);
//  2. a template RF passes on its number of PLS directions (C);
//  3. derivOk uses lambda[0] for every direction, E and e_cv fall back to direction R-1 while the
//     newest is not trusted (C);
//  4. sum_w is discounted inside the regression step (C; the value used is the same);
//  5. an RF is trustworthy once n_data[0] > 2 n_in (C);
//  6. pruning is skipped in a step that added an RF (C).
// Other choices: for n_in = 1 while the only direction is untrusted, e_cv is ymz (C reads
// e_cv[-1]); the model's input statistics use Welford's exact variance; predictions use a per-RF
// cache of the affine local model (the C library caches slopes too), rebuilt after every change of
// the RF.
//
// Known behaviour of the algorithm (also of the reference): the first update of a new RF carries
// no spread, which leaves the PLS directions nearly parallel; u adapts slowly (lambda_slow), so
// in n_in >= 2 a linear function is fitted exactly only asymptotically.
#pragma once

#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/status.h"

namespace pi2rh {

inline constexpr int kLwprMaxIn = 16;               // stack scratch bound of predict/update
inline constexpr double kLwprDefaultCutoff = 1e-3;  // activation cutoff of predictions (lwpr.hh)
inline constexpr double kLwprNoSupport = 1e20;  // conf/variance when no RF is active (lwpr_aux.c)

enum class LwprKernel : int {
  kGaussian = 0,  // w = exp(-q/2)
  kBisquare = 1,  // w = (1 - q/4)^2 for q < 4, else 0
};

// Which of the two most active RFs pruning removes (lwpr.md §3 step 4); compared by trace(D)
// after the step's metric updates, ties remove the second most active.
enum class LwprPruneRule : int {
  kNarrower = 0,  // the larger trace(D): Matlab lwpr_x_update_one.m and the documentation
  kWider = 1,     // the smaller trace(D): the C library, lwpr_aux.c ("TODO ... CHECK")
};

// Model parameters (§1); defaults are those of lwpr_init_model() in the reference library.
// Names keep the reference's spelling (init_D, init_S2, update_D, ...) so that configs and the
// model files map one to one onto lwpr.md; the lower_case naming check is silenced for them.
// NOLINTBEGIN(readability-identifier-naming)
struct LwprConfig {
  int n_in = 1;
  int n_out = 1;
  // Initial distance metric of new RFs, (normalized input)^-2. init_D_full (n_in*n_in, row-major,
  // symmetric positive definite) overrides init_D_spherical*I when it is not empty.
  double init_D_spherical = 25.0;
  std::vector<double> init_D_full;
  // Initial learning rate of the distance metric, every element; init_alpha_full (n_in*n_in,
  // row-major, > 0; only the upper triangle is used) overrides when not empty.
  double init_alpha = 50.0;
  std::vector<double> init_alpha_full;
  double w_gen = 0.1;    // add an RF when no activation exceeds this
  double w_prune = 1.0;  // prune when the second-highest activation exceeds this; >= 1 disables
  // The C library's rule: on the cross benchmark with w_prune 0.5 it keeps nMSE 0.023 (55 RFs,
  // seeds 1-10) where narrower removal degrades to 0.059 (44 RFs): `pi2rh bench lwpr-cross` (d).
  LwprPruneRule prune_rule = LwprPruneRule::kWider;
  bool diag_only = true;  // diagonal D
  bool meta = false;      // IDBD learning-rate adaptation (Sutton 1992)
  double meta_rate = 250.0;
  double penalty = 1e-6;  // gamma of the smoothness penalty (gamma/N) sum D_ij^2
  double init_lambda = 0.999;
  double final_lambda = 0.99999;
  double tau_lambda = 0.9999;
  double init_S2 = 1e-10;
  double add_threshold = 0.5;    // add a PLS direction when MSE_R / MSE_{R-1} < this
  std::vector<double> norm_in;   // n_in, > 0; empty means ones
  std::vector<double> norm_out;  // n_out, > 0; empty means ones
  bool update_D = true;
  LwprKernel kernel = LwprKernel::kGaussian;

  // Empty string when valid, else what is wrong (first problem found).
  [[nodiscard]] std::string validate() const;
};
// NOLINTEND(readability-identifier-naming)

// Prediction of one output, in output units.
struct LwprPrediction {
  double mean = 0.0;
  // LWPR confidence bound exactly as the reference library (§4):
  //   sqrt(sum_k w_k s2_k + sum_k w_k (y_k - y)^2) / sum_k w_k,  s2_k the RF's predictive variance.
  double conf = kLwprNoSupport;
  // Mixture variance, Williams et al. 2014 Eq. 1: sum_k v_k ((y - y_k)^2 + s2_k) with normalized
  // weights v_k = w_k / sum_j w_j (they sum to one), i.e. the variance of the mixture of the local
  // Gaussian predictions, in output units^2. Note conf^2 = variance / sum_w. Unlike conf it does
  // not grow away from the data: where one RF remains, s2_k = noise (1 + w_k h) with w_k h -> 0.
  double variance = kLwprNoSupport;
  double sum_w = 0.0;  // sum of the activations used; 0 means no RF was active (mean = 0)
  double w_max = 0.0;  // largest activation above the cutoff (trustworthy or not), else 0
};

// One RF's prediction as an affine function of the normalized input xn, valid while the model is
// not updated (U, P fixed): y_k(xn) = beta0 + slope . (xn - mean_x), and
// sum_r s_r^2 / SSs2_r = (xn - mean_x)^T Q (xn - mean_x), Q = G^T G, G = var_factor (rows).
// Local predictive variance: s2_k = noise_scale * (1 + w_k * that quadratic form).
// NOLINTBEGIN(readability-identifier-naming)
struct LwprLinearRf {
  std::vector<double> center;      // n_in
  std::vector<double> metric_M;    // n_in*n_in row-major upper-triangular, D = M^T M
  std::vector<double> mean_x;      // n_in
  std::vector<double> slope;       // n_in, exact d y_k / d xn
  std::vector<double> var_factor;  // n_in*n_in row-major, rows >= n_dirs are zero
  double beta0 = 0.0;
  double noise_scale = 0.0;  // sum_e_cv2 / (sum_w - SSp) of the last direction used
  int n_dirs = 0;            // PLS directions used in prediction
};
// NOLINTEND(readability-identifier-naming)

class LwprFileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320) as the model files use it. Chains: the CRC
// of A followed by B is lwpr_crc32(B, lwpr_crc32(A)).
std::uint32_t lwpr_crc32(std::span<const std::uint8_t> bytes, std::uint32_t crc = 0);

// Per-RF state (§2). The numeric state lives in one block of doubles whose layout depends on n_in
// only (see lwpr.cc); it is exposed read-only through Lwpr::rf_info(). Reference names (SSp).
// NOLINTBEGIN(readability-identifier-naming)
struct LwprRf {
  int n_reg = 0;
  bool trustworthy = false;
  double beta0 = 0.0;
  double sum_e2 = 0.0;
  double SSp = 0.0;
  double w = 0.0;  // activation at the last update
  std::vector<double> v;
};
// NOLINTEND(readability-identifier-naming)

// Copy of one RF's main quantities, for tests and tools (allocates).
// NOLINTBEGIN(readability-identifier-naming)
struct LwprRfInfo {
  std::vector<double> c, D, M, alpha, mean_x, beta, SSs2, n_data, lambda;
  double beta0 = 0.0;
  int n_reg = 0;
  bool trustworthy = false;
};
// NOLINTEND(readability-identifier-naming)

class Lwpr {
 public:
  Lwpr() = default;

  // Validates cfg and starts an empty model. kInvalidArgument (message in *error) on a bad config;
  // the model is then unconfigured.
  [[nodiscard]] Status configure(const LwprConfig& cfg, std::string* error = nullptr);
  // Drops all RFs and statistics; keeps the configuration.
  void reset();

  // One training sample: x has n_in values, y n_out. If yp is not empty (n_out values) it receives
  // the training-time prediction, which mixes post-update local models (§3 step 2.3), not a clean
  // pre-update prediction. Returns kNonFinite (and changes nothing) for NaN/Inf input.
  [[nodiscard]] Status update(std::span<const double> x, std::span<const double> y,
                              std::span<double> yp = {});

  // All outputs: out.size() == n_out. RFs count when trustworthy and w > cutoff.
  [[nodiscard]] Status predict(std::span<const double> x, std::span<LwprPrediction> out,
                               double cutoff = kLwprDefaultCutoff) const noexcept;
  // Means only (cheaper): y.size() == n_out.
  [[nodiscard]] Status predict_mean(std::span<const double> x, std::span<double> y,
                                    double cutoff = kLwprDefaultCutoff) const noexcept;
  // One output. Preconditions (not checked): configured, x.size() == n_in, 0 <= out < n_out.
  LwprPrediction predict_one(std::span<const double> x, int out,
                             double cutoff = kLwprDefaultCutoff) const noexcept;
  // Means and the Jacobian d y_i / d x_j (jac: n_out*n_in, row-major), in caller units (§4).
  // The activation cutoff is treated as a hard switch (its discontinuity is ignored).
  [[nodiscard]] Status predict_jacobian(std::span<const double> x, std::span<double> y,
                                        std::span<double> jac,
                                        double cutoff = kLwprDefaultCutoff) const noexcept;

  bool configured() const { return configured_; }
  int n_in() const { return n_in_; }
  int n_out() const { return n_out_; }
  std::uint64_t n_data() const { return n_data_; }
  int num_rfs(int out) const {
    return static_cast<int>(sub_[static_cast<std::size_t>(out)].rfs.size());
  }
  int num_rfs_total() const;
  std::uint64_t n_pruned(int out) const { return sub_[static_cast<std::size_t>(out)].n_pruned; }
  // Running mean and population variance of the raw training inputs.
  std::span<const double> mean_x() const { return mean_x_; }
  std::span<const double> var_x() const { return var_x_; }
  // The resolved configuration (full init_D / init_alpha / norms filled in).
  const LwprConfig& config() const { return cfg_; }
  LwprRfInfo rf_info(int out, int k) const;
  // Trustworthy RFs of one output as affine local models (host-side; allocates). Used by the
  // flat export (learning/lwpr_flat_export.h).
  std::vector<LwprLinearRf> linear_rfs(int out) const;

  // Bitwise state comparison (config, statistics, every RF).
  bool same_state(const Lwpr& other) const;

  // Model files. Binary: little-endian, magic, version, CRC-32; an exact round trip of the whole
  // state. Text: one "name values" line per field, shortest round-trip decimals (std::to_chars),
  // also exact (no checksum: the text form is meant to be read and diffed). Readers throw
  // LwprFileError on a truncated, corrupt, foreign or newer-version file and never return a
  // partly read model.
  static constexpr std::uint32_t kBinaryVersion = 2;  // 2 adds prune_rule; 1 still reads
  static constexpr std::uint32_t kTextVersion = 2;    // likewise
  std::vector<std::uint8_t> to_bytes() const;
  static Lwpr from_bytes(std::span<const std::uint8_t> bytes);
  void save_binary(const std::string& path) const;
  static Lwpr load_binary(const std::string& path);
  void write_text(std::ostream& os) const;
  static Lwpr read_text(std::istream& is);
  void save_text(const std::string& path) const;
  static Lwpr load_text(const std::string& path);

 private:
  struct Sub {
    std::vector<LwprRf> rfs;
    std::uint64_t n_pruned = 0;
    // Derived from rfs (rebuilt on load): per RF one contiguous record with what prediction
    // needs (centre, D, mean_x, slope, variance factor, beta0, noise scale, trustworthy); see
    // CacheLayout in lwpr.cc.
    std::vector<double> cache;
  };
  friend struct LwprIo;

  // N > 0: n_in known at compile time (n_in <= 4); N = 0: any n_in.
  template <int N>
  double update_output(int o, const double* xn, double yn);
  template <int N>
  double update_rf(LwprRf& rf, const double* xn, double yn, double w, double dwdq, double ddwdqdq);
  template <int N>
  void update_distance_metric(LwprRf& rf, const double* xn, double w, double dwdq, double ddwdqdq,
                              double e_cv, double e);
  void check_add_projection(LwprRf& rf) const;
  void init_rf(LwprRf& rf, const LwprRf* templ, const double* xn, double yn) const;
  template <int N>
  void sync_cache(Sub& sub, std::size_t k) const;
  void rebuild_cache();
  template <bool kWithConf>
  void predict_output(int o, const double* xn, double cutoff, LwprPrediction& out) const noexcept;

  LwprConfig cfg_;
  bool configured_ = false;
  int n_in_ = 0;
  int n_out_ = 0;
  std::vector<double> init_d_;      // init_D, n_in*n_in row-major
  std::vector<double> init_m_;      // upper Cholesky factor M of init_D (D = M^T M)
  std::vector<double> init_alpha_;  // n_in*n_in
  std::uint64_t n_data_ = 0;
  std::vector<double> mean_x_, var_x_;
  std::vector<Sub> sub_;
  std::vector<double> q_scratch_, w_scratch_;  // update() only
};

}  // namespace pi2rh
