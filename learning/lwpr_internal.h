// Private to learning/: the layout of an LwprRf's block of doubles, shared by lwpr.cc and
// lwpr_io.cc. Every field is an n_in vector or an n_in x n_in matrix (row-major); per-direction
// fields have capacity n_in (the most PLS directions an RF can have). Fields read by predict()
// come first so one RF's prediction touches one contiguous stretch of memory.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>

namespace pi2rh::lwpr_detail {

enum RfField : int {
  kC = 0,      // centre (normalized input)
  kD,          // distance metric D = M^T M, full symmetric
  kMeanX,      // weighted input mean
  kU,          // PLS projection directions, row j = direction j
  kP,          // PLS input loadings, row j
  kBeta,       // PLS regression coefficients
  kSSs2,       // sum w s^2 per direction
  kNData,      // discounted sample count per direction
  kSumW,       // discounted sum w per direction
  kSumECv2,    // discounted sum w e_cv^2 per direction
  kVarX,       // weighted input variance
  kM,          // upper-triangular Cholesky factor of D (the parameter that is learnt)
  kAlpha,      // learning rates of M
  kB,          // IDBD log learning rates
  kHm,         // IDBD memory traces
  kSXresYres,  // row j: sufficient statistic of u_j
  kSSXres,     // row j: sufficient statistic of p_j
  kSSYres,     // sum w s y_res per direction
  kH,          // leave-one-out gradient traces
  kR,
  kLambda,  // forgetting factor per direction
  kS,       // projections of the last update
  kNumRfFields
};

inline constexpr const char* kRfFieldNames[kNumRfFields] = {
    "c",      "D",         "mean_x", "U", "P",      "beta", "SSs2", "n_data",
    "sum_w",  "sum_e_cv2", "var_x",  "M", "alpha",  "b",    "h",    "SXresYres",
    "SSXres", "SSYres",    "H",      "r", "lambda", "s"};

inline constexpr bool kRfFieldIsMatrix[kNumRfFields] = {
    false, true, false, true, true, false, false, false, false, false, false,
    true,  true, true,  true, true, true,  false, false, false, false, false};

constexpr std::size_t rf_field_size(int f, int n) {
  return kRfFieldIsMatrix[f] ? static_cast<std::size_t>(n) * static_cast<std::size_t>(n)
                             : static_cast<std::size_t>(n);
}

constexpr std::size_t rf_field_offset(int f, int n) {
  std::size_t off = 0;
  for (int g = 0; g < f; ++g) off += rf_field_size(g, n);
  return off;
}

constexpr std::size_t rf_block_size(int n) { return rf_field_offset(kNumRfFields, n); }

// Typed pointers into one RF block (T = double or const double). Member names are the
// reference's symbols (D, U, P, SSs2, ...).
// NOLINTBEGIN(readability-identifier-naming)
template <class T>
struct RfPtr {
  T *c, *D, *mean_x, *U, *P, *beta, *SSs2, *n_data, *sum_w, *sum_e_cv2, *var_x, *M, *alpha, *b, *hm,
      *SXY, *SSX, *SSY, *H, *r, *lambda, *s;
  RfPtr(T* base, int n) {
    const std::size_t nn = static_cast<std::size_t>(n);
    const std::size_t n2 = nn * nn;
    T* q = base;
    auto take = [&q](std::size_t k) {
      T* out = q;
      q += k;
      return out;
    };
    c = take(nn);
    D = take(n2);
    mean_x = take(nn);
    U = take(n2);
    P = take(n2);
    beta = take(nn);
    SSs2 = take(nn);
    n_data = take(nn);
    sum_w = take(nn);
    sum_e_cv2 = take(nn);
    var_x = take(nn);
    M = take(n2);
    alpha = take(n2);
    b = take(n2);
    hm = take(n2);
    SXY = take(n2);
    SSX = take(n2);
    SSY = take(nn);
    H = take(nn);
    r = take(nn);
    lambda = take(nn);
    s = take(nn);
  }
};
// NOLINTEND(readability-identifier-naming)

// exp(x) for x <= 0, within about 2 ulp of std::exp (results below exp(-708) are clamped to
// it, where activations are 0 for every purpose). Branch-free, so loops over RFs vectorize:
// round-to-nearest via the 1.5 * 2^52 shift, Cody-Waite reduction with fdlibm's split of ln 2, a
// degree-13 Taylor polynomial on |r| <= ln2 / 2 (truncation < 4e-18 relative), exact scaling.
inline double exp_nonpositive(double x) {
  x = x < -708.0 ? -708.0 : x;
  constexpr double kShift = 0x1.8p52;
  const double t = x * 1.4426950408889634 + kShift;
  const double nd = t - kShift;
  const std::int64_t ni = std::bit_cast<std::int64_t>(t) - std::bit_cast<std::int64_t>(kShift);
  double r = x - nd * 6.93147180369123816490e-01;
  r -= nd * 1.90821492927058770002e-10;
  double p = 1.0 / 6227020800.0;
  p = p * r + 1.0 / 479001600.0;
  p = p * r + 1.0 / 39916800.0;
  p = p * r + 1.0 / 3628800.0;
  p = p * r + 1.0 / 362880.0;
  p = p * r + 1.0 / 40320.0;
  p = p * r + 1.0 / 5040.0;
  p = p * r + 1.0 / 720.0;
  p = p * r + 1.0 / 120.0;
  p = p * r + 1.0 / 24.0;
  p = p * r + 1.0 / 6.0;
  p = p * r + 0.5;
  p = p * r + 1.0;
  p = p * r + 1.0;
  return p * std::bit_cast<double>(static_cast<std::uint64_t>(ni + 1023) << 52);
}

}  // namespace pi2rh::lwpr_detail
