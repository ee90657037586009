// Private to learning/: the layout of an LwprRf's block of doubles, shared by the lwpr*.cc files
// (lwpr_io.cc included), and the small helpers the parts of Lwpr share. Every field is an n_in
// vector or an n_in x n_in matrix (row-major); per-direction fields have capacity n_in (the most
// PLS directions an RF can have). Fields read by predict() come first so one RF's prediction
// touches one contiguous stretch of memory.
#pragma once

#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <type_traits>

#include "learning/lwpr.h"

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

// ---- Shared by the parts of Lwpr (lwpr.cc, lwpr_update.cc, lwpr_distance_metric.cc,
// lwpr_predict.cc). The notation is the reference's (D, R, SSs2, ...).
// NOLINTBEGIN(readability-identifier-naming)

inline std::size_t idx(int i, int j, int n) {
  return static_cast<std::size_t>(i) * static_cast<std::size_t>(n) + static_cast<std::size_t>(j);
}

inline bool all_finite(std::span<const double> v) {
  for (double a : v) {
    if (!std::isfinite(a)) return false;
  }
  return true;
}

// Activations of `count` RFs from their q (in place), in a loop that vectorizes.
inline void activations(bool gauss, double* q_to_w, std::size_t count) {
  if (gauss) {
    for (std::size_t k = 0; k < count; ++k) q_to_w[k] = exp_nonpositive(-0.5 * q_to_w[k]);
  } else {
    for (std::size_t k = 0; k < count; ++k) {
      const double t = 1.0 - 0.25 * q_to_w[k];
      q_to_w[k] = t > 0.0 ? t * t : 0.0;
    }
  }
}

// Activation and its first two derivatives with respect to q (lwpr.md §3 step 1); w must be
// the activation of q as computed by activations().
struct Kernel {
  double w, dwdq, ddwdqdq;
};
inline Kernel kernel_derivatives(LwprKernel k, double q, double w) {
  if (k == LwprKernel::kGaussian) return {w, -0.5 * w, 0.25 * w};
  const double t = 1.0 - 0.25 * q;
  if (t < 0.0) return {0.0, 0.0, 0.0};
  return {w, -0.5 * t, 0.125};
}

// Layout of one RF's record in Lwpr::Sub::cache: what prediction needs, contiguously.
struct CacheLayout {
  std::size_t d, mean, slope, g, beta0, noise, trust, n_dirs, stride;
  CacheLayout(int n_in, bool diag) {
    const std::size_t n = static_cast<std::size_t>(n_in);
    d = n;  // the centre comes first
    mean = d + (diag ? n : n * n);
    slope = mean + n;
    g = slope + n;
    beta0 = g + n * n;
    noise = beta0 + 1;
    trust = noise + 1;
    n_dirs = trust + 1;
    stride = n_dirs + 1;
  }
};

// q = d^T D d, d = xn - c, from a cache record. N > 0: compile-time n_in; N = 0: runtime n.
template <int N, bool kDiag>
inline double record_distance(const double* a, const CacheLayout& L, int n_rt, const double* xn) {
  const int n = N > 0 ? N : n_rt;
  double d[N > 0 ? N : kLwprMaxIn];
  for (int i = 0; i < n; ++i) d[i] = xn[i] - a[i];
  double q = 0.0;
  if constexpr (kDiag) {
    for (int i = 0; i < n; ++i) q += a[L.d + static_cast<std::size_t>(i)] * d[i] * d[i];
  } else {
    for (int i = 0; i < n; ++i) {
      double t = 0.0;
      for (int j = 0; j < n; ++j) t += a[L.d + static_cast<std::size_t>(i * n + j)] * d[j];
      q += d[i] * t;
    }
  }
  return q;
}

// Calls f(integral_constant N) with N = n_in for n_in <= 4, else N = 0.
template <class F>
void dispatch_n(int n, F&& f) {
  switch (n) {
    case 1: return f(std::integral_constant<int, 1>{});
    case 2: return f(std::integral_constant<int, 2>{});
    case 3: return f(std::integral_constant<int, 3>{});
    case 4: return f(std::integral_constant<int, 4>{});
    default: return f(std::integral_constant<int, 0>{});
  }
}

// Gradients g_r = d s_r / d xn of the PLS projections: s_r = u_r.x - sum_{k<r} (u_r.p_k) s_k, so
// g_r = u_r - sum_{k<r} (u_r.p_k) g_k. g is R x n, row-major.
template <int N = 0>
inline void projection_gradients(const double* U, const double* P, int R, int n_rt, double* g) {
  const int n = N > 0 ? N : n_rt;
  for (int r = 0; r < R; ++r) {
    const double* ur = U + r * n;
    double* gr = g + r * n;
    for (int i = 0; i < n; ++i) gr[i] = ur[i];
    for (int k = 0; k < r; ++k) {
      const double* pk = P + k * n;
      double up = 0.0;
      for (int i = 0; i < n; ++i) up += ur[i] * pk[i];
      const double* gk = g + k * n;
      for (int i = 0; i < n; ++i) gr[i] -= up * gk[i];
    }
  }
}

// Directions used in prediction: the newest is left out until it has seen more than 2 n_in
// samples (lwpr.md §3 step 2.2, §4).
inline int used_directions(const double* n_data, int n_reg, int n_in) {
  return n_data[n_reg - 1] > 2.0 * n_in ? n_reg : n_reg - 1;
}
// NOLINTEND(readability-identifier-naming)

}  // namespace pi2rh::lwpr_detail
