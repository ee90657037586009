#include "learning/lwpr.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <type_traits>

#include "learning/lwpr_internal.h"

// The algorithm keeps the notation of lwpr.md and the paper (D, M, R, SSs2, dJdM, ...), so the
// lower_case naming check is off in this file.
// NOLINTBEGIN(readability-identifier-naming)
namespace pi2rh {

using lwpr_detail::exp_nonpositive;
using lwpr_detail::rf_block_size;
using lwpr_detail::RfPtr;

namespace {

constexpr double kUpdateGate = 1e-3;  // only RFs with w > this are updated (lwpr_aux.c)
constexpr double kInitSumW = 1e-10;   // sum_w and n_data of a new direction (lwpr_aux_init_rf)

std::size_t idx(int i, int j, int n) {
  return static_cast<std::size_t>(i) * static_cast<std::size_t>(n) + static_cast<std::size_t>(j);
}

// Upper-triangular M with M^T M = D (row-major); false if D is not positive definite.
bool cholesky_upper(const std::vector<double>& D, int n, std::vector<double>& M) {
  M.assign(static_cast<std::size_t>(n) * static_cast<std::size_t>(n), 0.0);
  for (int i = 0; i < n; ++i) {
    double d = D[idx(i, i, n)];
    for (int k = 0; k < i; ++k) d -= M[idx(k, i, n)] * M[idx(k, i, n)];
    if (!(d > 0.0)) return false;
    const double mii = std::sqrt(d);
    M[idx(i, i, n)] = mii;
    for (int j = i + 1; j < n; ++j) {
      double v = D[idx(i, j, n)];
      for (int k = 0; k < i; ++k) v -= M[idx(k, i, n)] * M[idx(k, j, n)];
      M[idx(i, j, n)] = v / mii;
    }
  }
  return true;
}

bool all_finite(std::span<const double> v) {
  for (double a : v) {
    if (!std::isfinite(a)) return false;
  }
  return true;
}

// Activations of `count` RFs from their q (in place), in a loop that vectorizes.
void activations(bool gauss, double* q_to_w, std::size_t count) {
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
Kernel kernel_derivatives(LwprKernel k, double q, double w) {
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
double record_distance(const double* a, const CacheLayout& L, int n_rt, const double* xn) {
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

// Calls f(integral_constant N, bool_constant diag) with N = n_in for n_in <= 4, else N = 0.
template <class F>
void dispatch_dims(int n, bool diag, F&& f) {
  using T = std::true_type;
  using Fl = std::false_type;
  switch (n) {
    case 1: return f(std::integral_constant<int, 1>{}, T{});
    case 2:
      return diag ? f(std::integral_constant<int, 2>{}, T{})
                  : f(std::integral_constant<int, 2>{}, Fl{});
    case 3:
      return diag ? f(std::integral_constant<int, 3>{}, T{})
                  : f(std::integral_constant<int, 3>{}, Fl{});
    case 4:
      return diag ? f(std::integral_constant<int, 4>{}, T{})
                  : f(std::integral_constant<int, 4>{}, Fl{});
    default:
      return diag ? f(std::integral_constant<int, 0>{}, T{})
                  : f(std::integral_constant<int, 0>{}, Fl{});
  }
}

struct PredictSums {
  double sum_w = 0.0, sum_wy = 0.0, sum_wyy = 0.0, sum_conf = 0.0, w_max = 0.0;
};

// The RF loop of a prediction over cache records (lwpr.md §4), in chunks: distances, then all
// activations at once (vectorized exp), then the local models of the active RFs.
template <int N, bool kDiag, bool kConf>
void predict_records(const double* cache, std::size_t count, const CacheLayout& L, int n_rt,
                     const double* xn, bool gauss, double cutoff, PredictSums& acc) {
  const int n = N > 0 ? N : n_rt;
  constexpr std::size_t kChunk = 32;
  double wbuf[kChunk];
  for (std::size_t k0 = 0; k0 < count; k0 += kChunk) {
    const std::size_t m = std::min(kChunk, count - k0);
    for (std::size_t kk = 0; kk < m; ++kk) {
      wbuf[kk] = record_distance<N, kDiag>(cache + (k0 + kk) * L.stride, L, n, xn);
    }
    activations(gauss, wbuf, m);
    for (std::size_t kk = 0; kk < m; ++kk) {
      const double w = wbuf[kk];
      if (!(w > cutoff)) continue;
      acc.w_max = std::max(acc.w_max, w);
      const double* a = cache + (k0 + kk) * L.stride;
      if (a[L.trust] == 0.0) continue;
      double xr[N > 0 ? N : kLwprMaxIn];
      double y = a[L.beta0];
      for (int i = 0; i < n; ++i) {
        xr[i] = xn[i] - a[L.mean + static_cast<std::size_t>(i)];
        y += a[L.slope + static_cast<std::size_t>(i)] * xr[i];
      }
      acc.sum_w += w;
      acc.sum_wy += w * y;
      if constexpr (kConf) {
        double v = 0.0;  // sum_r s_r^2 / SSs2_r
        const int R = static_cast<int>(a[L.n_dirs]);
        for (int r = 0; r < R; ++r) {
          double z = 0.0;
          for (int i = 0; i < n; ++i) z += a[L.g + static_cast<std::size_t>(r * n + i)] * xr[i];
          v += z * z;
        }
        const double s2 = a[L.noise] * (1.0 + w * v);
        acc.sum_wyy += w * y * y;
        acc.sum_conf += w * s2;
      }
    }
  }
}

// Gradients g_r = d s_r / d xn of the PLS projections: s_r = u_r.x - sum_{k<r} (u_r.p_k) s_k, so
// g_r = u_r - sum_{k<r} (u_r.p_k) g_k. g is R x n, row-major.
template <int N = 0>
void projection_gradients(const double* U, const double* P, int R, int n_rt, double* g) {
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

double trace_of_D(const LwprRf& rf, int n) {
  RfPtr<const double> p(rf.v.data(), n);
  double t = 0.0;
  for (int i = 0; i < n; ++i) t += p.D[idx(i, i, n)];
  return t;
}

// Directions used in prediction: the newest is left out until it has seen more than 2 n_in
// samples (lwpr.md §3 step 2.2, §4).
int used_directions(const double* n_data, int n_reg, int n_in) {
  return n_data[n_reg - 1] > 2.0 * n_in ? n_reg : n_reg - 1;
}

}  // namespace

std::string LwprConfig::validate() const {
  std::ostringstream e;
  auto bad = [&e](const std::string& msg) {
    e << msg;
    return e.str();
  };
  if (n_in < 1 || n_in > kLwprMaxIn) {
    return bad("n_in must be in [1, " + std::to_string(kLwprMaxIn) + "], got " +
               std::to_string(n_in));
  }
  if (n_out < 1 || n_out > 1024)
    return bad("n_out must be in [1, 1024], got " + std::to_string(n_out));
  const std::size_t nn = static_cast<std::size_t>(n_in) * static_cast<std::size_t>(n_in);
  if (init_D_full.empty()) {
    if (!(init_D_spherical > 0.0) || !std::isfinite(init_D_spherical)) {
      return bad("init_D_spherical must be finite and > 0");
    }
  } else {
    if (init_D_full.size() != nn) {
      return bad("init_D_full must have n_in*n_in = " + std::to_string(nn) + " elements, got " +
                 std::to_string(init_D_full.size()));
    }
    if (!all_finite(init_D_full)) return bad("init_D_full has a non-finite element");
    for (int i = 0; i < n_in; ++i) {
      for (int j = 0; j < n_in; ++j) {
        const double a = init_D_full[idx(i, j, n_in)], b = init_D_full[idx(j, i, n_in)];
        if (std::abs(a - b) > 1e-12 * (std::abs(a) + std::abs(b))) {
          return bad("init_D_full is not symmetric");
        }
        if (diag_only && i != j && a != 0.0) {
          return bad("diag_only requires a diagonal init_D_full");
        }
      }
    }
    std::vector<double> M;
    if (!cholesky_upper(init_D_full, n_in, M)) return bad("init_D_full is not positive definite");
  }
  if (init_alpha_full.empty()) {
    if (!(init_alpha > 0.0) || !std::isfinite(init_alpha))
      return bad("init_alpha must be finite and > 0");
  } else {
    if (init_alpha_full.size() != nn) {
      return bad("init_alpha_full must have n_in*n_in = " + std::to_string(nn) + " elements");
    }
    for (double a : init_alpha_full) {
      if (!(a > 0.0) || !std::isfinite(a))
        return bad("init_alpha_full elements must be finite and > 0");
    }
  }
  if (!(w_gen > 0.0 && w_gen < 1.0)) return bad("w_gen must be in (0, 1)");
  if (!(w_prune > 0.0) || !std::isfinite(w_prune)) return bad("w_prune must be finite and > 0");
  if (!(meta_rate >= 0.0) || !std::isfinite(meta_rate))
    return bad("meta_rate must be finite and >= 0");
  if (!(penalty >= 0.0) || !std::isfinite(penalty)) return bad("penalty must be finite and >= 0");
  if (!(init_lambda > 0.0 && init_lambda <= 1.0)) return bad("init_lambda must be in (0, 1]");
  if (!(final_lambda > 0.0 && final_lambda <= 1.0)) return bad("final_lambda must be in (0, 1]");
  if (!(tau_lambda >= 0.0 && tau_lambda <= 1.0)) return bad("tau_lambda must be in [0, 1]");
  if (!(init_S2 > 0.0) || !std::isfinite(init_S2)) return bad("init_S2 must be finite and > 0");
  if (!(add_threshold > 0.0) || !std::isfinite(add_threshold))
    return bad("add_threshold must be finite and > 0");
  if (!norm_in.empty()) {
    if (norm_in.size() != static_cast<std::size_t>(n_in))
      return bad("norm_in must have n_in elements");
    for (double a : norm_in) {
      if (!(a > 0.0) || !std::isfinite(a)) return bad("norm_in elements must be finite and > 0");
    }
  }
  if (!norm_out.empty()) {
    if (norm_out.size() != static_cast<std::size_t>(n_out))
      return bad("norm_out must have n_out elements");
    for (double a : norm_out) {
      if (!(a > 0.0) || !std::isfinite(a)) return bad("norm_out elements must be finite and > 0");
    }
  }
  if (kernel != LwprKernel::kGaussian && kernel != LwprKernel::kBisquare)
    return bad("unknown kernel");
  return {};
}

Status Lwpr::configure(const LwprConfig& cfg, std::string* error) {
  configured_ = false;
  const std::string err = cfg.validate();
  if (!err.empty()) {
    if (error) *error = err;
    return Status::kInvalidArgument;
  }
  cfg_ = cfg;
  n_in_ = cfg.n_in;
  n_out_ = cfg.n_out;
  const std::size_t nn = static_cast<std::size_t>(n_in_) * static_cast<std::size_t>(n_in_);
  if (cfg_.init_D_full.empty()) {
    cfg_.init_D_full.assign(nn, 0.0);
    for (int i = 0; i < n_in_; ++i) cfg_.init_D_full[idx(i, i, n_in_)] = cfg.init_D_spherical;
  }
  if (cfg_.init_alpha_full.empty()) cfg_.init_alpha_full.assign(nn, cfg.init_alpha);
  if (cfg_.norm_in.empty()) cfg_.norm_in.assign(static_cast<std::size_t>(n_in_), 1.0);
  if (cfg_.norm_out.empty()) cfg_.norm_out.assign(static_cast<std::size_t>(n_out_), 1.0);
  init_d_ = cfg_.init_D_full;
  init_alpha_ = cfg_.init_alpha_full;
  if (!cholesky_upper(init_d_, n_in_, init_m_)) {  // validate() already checked; keep the guard
    if (error) *error = "init_D is not positive definite";
    return Status::kInvalidArgument;
  }
  configured_ = true;
  reset();
  if (error) error->clear();
  return Status::kOk;
}

void Lwpr::reset() {
  n_data_ = 0;
  mean_x_.assign(static_cast<std::size_t>(n_in_), 0.0);
  var_x_.assign(static_cast<std::size_t>(n_in_), 0.0);
  sub_.assign(static_cast<std::size_t>(n_out_), Sub{});
}

// With U and P fixed, an RF's PLS prediction is affine in xn and sum_r s_r^2/SSs2_r is a
// quadratic form; the cache holds both (slope, and G with rows g_r / sqrt(SSs2_r)), so a
// prediction needs neither the PLS recursion nor divisions. The reference library caches slopes
// the same way. Called after every change of the RF.
template <int N>
void Lwpr::sync_cache(Sub& sub, std::size_t k) const {
  const int n = N > 0 ? N : n_in_;
  const CacheLayout L(n, cfg_.diag_only);
  if (sub.cache.size() < (k + 1) * L.stride) sub.cache.resize((k + 1) * L.stride);
  double* a = sub.cache.data() + k * L.stride;
  std::fill(a, a + L.stride, 0.0);
  const LwprRf& rf = sub.rfs[k];
  RfPtr<const double> p(rf.v.data(), n);
  for (int i = 0; i < n; ++i) a[i] = p.c[i];
  if (cfg_.diag_only) {
    for (int i = 0; i < n; ++i) a[L.d + static_cast<std::size_t>(i)] = p.D[i * (n + 1)];
  } else {
    for (int i = 0; i < n * n; ++i) a[L.d + static_cast<std::size_t>(i)] = p.D[i];
  }
  if (!rf.trustworthy) return;
  const int R = used_directions(p.n_data, rf.n_reg, n);
  double g[kLwprMaxIn * kLwprMaxIn];
  projection_gradients<N>(p.U, p.P, R, n, g);
  for (int i = 0; i < n; ++i) a[L.mean + static_cast<std::size_t>(i)] = p.mean_x[i];
  for (int r = 0; r < R; ++r) {
    const double inv_sd = 1.0 / std::sqrt(p.SSs2[r]);
    for (int i = 0; i < n; ++i) {
      a[L.slope + static_cast<std::size_t>(i)] += p.beta[r] * g[r * n + i];
      a[L.g + static_cast<std::size_t>(r * n + i)] = g[r * n + i] * inv_sd;
    }
  }
  a[L.beta0] = rf.beta0;
  a[L.noise] = p.sum_e_cv2[R - 1] / (p.sum_w[R - 1] - rf.SSp);
  a[L.trust] = 1.0;
  a[L.n_dirs] = R;
}

void Lwpr::rebuild_cache() {
  for (Sub& sub : sub_) {
    sub.cache.clear();
    // The same instantiation as update() uses, so a loaded model's cache is bitwise the same.
    dispatch_n(n_in_, [&](auto N) {
      for (std::size_t k = 0; k < sub.rfs.size(); ++k) sync_cache<N.value>(sub, k);
    });
  }
}

int Lwpr::num_rfs_total() const {
  int n = 0;
  for (const Sub& s : sub_) n += static_cast<int>(s.rfs.size());
  return n;
}

// ---------------------------------------------------------------------------------------------
// Update (lwpr.md §3)

Status Lwpr::update(std::span<const double> x, std::span<const double> y, std::span<double> yp) {
  if (!configured_) return Status::kNotConfigured;
  if (x.size() != static_cast<std::size_t>(n_in_) || y.size() != static_cast<std::size_t>(n_out_) ||
      (!yp.empty() && yp.size() != static_cast<std::size_t>(n_out_))) {
    return Status::kInvalidArgument;
  }
  if (!all_finite(x) || !all_finite(y)) return Status::kNonFinite;

  // Step 0: running statistics of the raw inputs. Welford's exact population variance (the
  // reference uses an approximate recursion; these statistics are informational only).
  ++n_data_;
  const double inv_n = 1.0 / static_cast<double>(n_data_);
  for (int i = 0; i < n_in_; ++i) {
    const double delta = x[static_cast<std::size_t>(i)] - mean_x_[static_cast<std::size_t>(i)];
    mean_x_[static_cast<std::size_t>(i)] += delta * inv_n;
    const double delta2 = x[static_cast<std::size_t>(i)] - mean_x_[static_cast<std::size_t>(i)];
    var_x_[static_cast<std::size_t>(i)] =
        (var_x_[static_cast<std::size_t>(i)] * static_cast<double>(n_data_ - 1) + delta * delta2) *
        inv_n;
  }

  double xn[kLwprMaxIn];
  for (int i = 0; i < n_in_; ++i) {
    xn[i] = x[static_cast<std::size_t>(i)] / cfg_.norm_in[static_cast<std::size_t>(i)];
  }
  for (int o = 0; o < n_out_; ++o) {
    const double yn = y[static_cast<std::size_t>(o)] / cfg_.norm_out[static_cast<std::size_t>(o)];
    double ypo = 0.0;
    dispatch_n(n_in_, [&](auto N) { ypo = update_output<N.value>(o, xn, yn); });
    if (!yp.empty())
      yp[static_cast<std::size_t>(o)] = ypo * cfg_.norm_out[static_cast<std::size_t>(o)];
  }
  return Status::kOk;
}

template <int N>
double Lwpr::update_output(int o, const double* xn, double yn) {
  Sub& sub = sub_[static_cast<std::size_t>(o)];
  const int n = N > 0 ? N : n_in_;
  double w_max = 0.0, w_sec = 0.0;
  int i_max = -1, i_sec = -1;
  double sum_w = 0.0, sum_wy = 0.0;

  const int n_rf = static_cast<int>(sub.rfs.size());
  if (q_scratch_.size() < sub.rfs.size()) q_scratch_.resize(sub.rfs.size());
  {
    const CacheLayout L(n, cfg_.diag_only);
    double* q = q_scratch_.data();
    auto fill = [&](auto diag) {
      for (std::size_t k = 0; k < sub.rfs.size(); ++k) {
        q[k] = record_distance<N, diag.value>(sub.cache.data() + k * L.stride, L, n, xn);
      }
    };
    if (cfg_.diag_only) {
      fill(std::true_type{});
    } else {
      fill(std::false_type{});
    }
  }
  if (w_scratch_.size() < sub.rfs.size()) w_scratch_.resize(sub.rfs.size());
  std::copy(q_scratch_.begin(), q_scratch_.begin() + n_rf, w_scratch_.begin());
  activations(cfg_.kernel == LwprKernel::kGaussian, w_scratch_.data(), sub.rfs.size());
  for (int k = 0; k < n_rf; ++k) {
    LwprRf& rf = sub.rfs[static_cast<std::size_t>(k)];
    const Kernel kr = kernel_derivatives(cfg_.kernel, q_scratch_[static_cast<std::size_t>(k)],
                                         w_scratch_[static_cast<std::size_t>(k)]);
    if (kr.w > w_sec) {
      if (kr.w > w_max) {
        i_sec = i_max;
        w_sec = w_max;
        i_max = k;
        w_max = kr.w;
      } else {
        i_sec = k;
        w_sec = kr.w;
      }
    }
    if (kr.w > kUpdateGate) {
      rf.w = kr.w;
      const double yk = update_rf<N>(rf, xn, yn, kr.w, kr.dwdq, kr.ddwdqdq);
      sync_cache<N>(sub, static_cast<std::size_t>(k));
      if (rf.trustworthy) {
        sum_w += kr.w;
        sum_wy += kr.w * yk;
      }
    } else {
      rf.w = 0.0;
    }
  }

  // Step 3: add an RF where no RF is active enough. Template rule of the reference; we copy the
  // template's number of PLS directions as the C library does (Matlab restarts at 2): the
  // neighbour's complexity is the best guess, and the newest direction is ignored by predictions
  // until it has data anyway.
  if (w_max <= cfg_.w_gen) {
    const LwprRf* templ = nullptr;
    if (i_max >= 0 && w_max > 0.1 * cfg_.w_gen &&
        sub.rfs[static_cast<std::size_t>(i_max)].trustworthy) {
      templ = &sub.rfs[static_cast<std::size_t>(i_max)];
    }
    LwprRf fresh;
    init_rf(fresh, templ, xn, yn);
    sub.rfs.push_back(std::move(fresh));
    sync_cache<N>(sub, sub.rfs.size() - 1);
  } else if (w_sec > cfg_.w_prune && i_sec >= 0) {
    // Step 4: prune one of the two most active RFs. We follow the Matlab code and the
    // documentation: remove the one with the larger trace(D), i.e. the narrower RF (the C library
    // removes the wider one, marked "TODO ... CHECK" there). As in C, pruning is skipped in a step
    // that added an RF. The gap is filled by the last RF.
    const double tr_max = trace_of_D(sub.rfs[static_cast<std::size_t>(i_max)], n);
    const double tr_sec = trace_of_D(sub.rfs[static_cast<std::size_t>(i_sec)], n);
    const int victim = tr_max > tr_sec ? i_max : i_sec;
    if (victim != static_cast<int>(sub.rfs.size()) - 1) {
      sub.rfs[static_cast<std::size_t>(victim)] = std::move(sub.rfs.back());
    }
    sub.rfs.pop_back();
    sub.cache.resize(sub.rfs.size() * CacheLayout(n, cfg_.diag_only).stride);
    if (static_cast<std::size_t>(victim) < sub.rfs.size()) {
      sync_cache<N>(sub, static_cast<std::size_t>(victim));
    }
    ++sub.n_pruned;
  }
  return sum_w > 0.0 ? sum_wy / sum_w : 0.0;
}

void Lwpr::init_rf(LwprRf& rf, const LwprRf* templ, const double* xn, double yn) const {
  const int n = n_in_;
  rf.v.assign(rf_block_size(n), 0.0);
  RfPtr<double> p(rf.v.data(), n);
  const std::size_t nn = static_cast<std::size_t>(n) * static_cast<std::size_t>(n);
  if (templ) {
    RfPtr<const double> t(templ->v.data(), n);
    std::copy(t.D, t.D + nn, p.D);
    std::copy(t.M, t.M + nn, p.M);
    std::copy(t.alpha, t.alpha + nn, p.alpha);
    rf.beta0 = templ->beta0;
    rf.n_reg = templ->n_reg;
  } else {
    std::copy(init_d_.begin(), init_d_.end(), p.D);
    std::copy(init_m_.begin(), init_m_.end(), p.M);
    std::copy(init_alpha_.begin(), init_alpha_.end(), p.alpha);
    rf.beta0 = yn;
    rf.n_reg = n > 1 ? 2 : 1;
  }
  std::copy(xn, xn + n, p.c);
  rf.trustworthy = false;
  rf.w = 0.0;
  rf.sum_e2 = 0.0;
  rf.SSp = 0.0;
  for (int j = 0; j < rf.n_reg; ++j) {
    p.SSs2[j] = cfg_.init_S2;
    p.U[idx(j, j, n)] = 1.0;
    p.P[idx(j, j, n)] = 1.0;
    p.sum_w[j] = kInitSumW;
    p.n_data[j] = kInitSumW;
    p.lambda[j] = cfg_.init_lambda;
  }
  for (int i = 0; i < n; ++i) {
    for (int j = i; j < n; ++j) p.b[idx(i, j, n)] = std::log(p.alpha[idx(i, j, n)] + 1e-10);
  }
}

template <int N>
double Lwpr::update_rf(LwprRf& rf, const double* xn, double yn, double w, double dwdq,
                       double ddwdqdq) {
  const int n = N > 0 ? N : n_in_;
  RfPtr<double> p(rf.v.data(), n);

  // 2.1 Means.
  const double swl = p.sum_w[0] * p.lambda[0];
  const double inv = 1.0 / (swl + w);
  double xmz[kLwprMaxIn];
  for (int i = 0; i < n; ++i) {
    p.mean_x[i] = (swl * p.mean_x[i] + w * xn[i]) * inv;
    xmz[i] = xn[i] - p.mean_x[i];
    p.var_x[i] = (swl * p.var_x[i] + w * xmz[i] * xmz[i]) * inv;
  }
  rf.beta0 = (swl * rf.beta0 + w * yn) * inv;
  const double ymz = yn - rf.beta0;

  // 2.2 Incremental weighted PLS. Residual inputs per direction with the current U, P.
  const int R = rf.n_reg;
  double xres[kLwprMaxIn * kLwprMaxIn];
  double s_old[kLwprMaxIn] = {}, e_cv[kLwprMaxIn] = {}, target[kLwprMaxIn] = {};
  std::copy(xmz, xmz + n, xres);
  for (int j = 0; j < R; ++j) {
    const double* xj = xres + j * n;
    const double* uj = p.U + j * n;
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += uj[i] * xj[i];
    s_old[j] = s;
    if (j + 1 < R) {
      const double* pj = p.P + j * n;
      double* xnext = xres + (j + 1) * n;
      for (int i = 0; i < n; ++i) xnext[i] = xj[i] - pj[i] * s;
    }
  }
  double yres = 0.0;
  for (int j = 0; j < R; ++j) {
    yres += p.beta[j] * s_old[j];
    e_cv[j] = ymz - yres;  // leave-one-out error: the statistics do not contain this sample yet
    p.sum_w[j] = p.sum_w[j] * p.lambda[j] + w;
  }
  target[0] = ymz;
  for (int j = 1; j < R; ++j) target[j] = e_cv[j - 1];

  double ws2_ss2 = 0.0;
  for (int j = 0; j < R; ++j) {
    const double lam = p.lambda[j];
    const double lam_slow = 0.9 + 0.1 * lam;  // U adapts more slowly (lwpr_aux.c)
    const double* xj = xres + j * n;
    double* sxy = p.SXY + j * n;
    const double wt = w * target[j];
    double norm2 = 0.0;
    for (int i = 0; i < n; ++i) {
      sxy[i] = lam_slow * sxy[i] + wt * xj[i];
      norm2 += sxy[i] * sxy[i];
    }
    if (norm2 > 1e-24) {
      const double inv_norm = 1.0 / std::sqrt(norm2);
      double* uj = p.U + j * n;
      for (int i = 0; i < n; ++i) uj[i] = sxy[i] * inv_norm;
    }
    const double ws = w * s_old[j];
    p.SSs2[j] = lam * p.SSs2[j] + ws * s_old[j];
    p.SSY[j] = lam * p.SSY[j] + target[j] * ws;
    double* ssx = p.SSX + j * n;
    double* pj = p.P + j * n;
    const double inv_ss2 = 1.0 / p.SSs2[j];
    for (int i = 0; i < n; ++i) {
      ssx[i] = lam * ssx[i] + ws * xj[i];
      pj[i] = ssx[i] * inv_ss2;
    }
    p.beta[j] = p.SSY[j] * inv_ss2;
    ws2_ss2 += ws * ws * inv_ss2;
  }
  rf.SSp = p.lambda[R - 1] * rf.SSp + ws2_ss2;

  // Re-project with the new U, P.
  {
    double xu[kLwprMaxIn];
    std::copy(xmz, xmz + n, xu);
    for (int j = 0; j < R; ++j) {
      const double* uj = p.U + j * n;
      double s = 0.0;
      for (int i = 0; i < n; ++i) s += uj[i] * xu[i];
      p.s[j] = s;
      if (j + 1 < R) {
        const double* pj = p.P + j * n;
        for (int i = 0; i < n; ++i) xu[i] -= pj[i] * s;
      }
    }
  }
  const int R_used = used_directions(p.n_data, R, n);
  // With a single direction that is not trusted yet (n_in = 1, first samples) the reference reads
  // e_cv[-1]; the CV error with no direction at all is ymz, which we use.
  const double e_cv_R = R_used == R ? e_cv[R - 1] : (R >= 2 ? e_cv[R - 2] : ymz);
  double ypred = 0.0;
  for (int j = 0; j < R_used; ++j) ypred += p.beta[j] * p.s[j];
  const double e = ymz - ypred;

  if (p.n_data[0] * (1.0 - p.lambda[0]) > 0.1) {
    rf.sum_e2 = rf.sum_e2 * p.lambda[R - 1] + w * e * e;
    for (int j = 0; j < R; ++j)
      p.sum_e_cv2[j] = p.sum_e_cv2[j] * p.lambda[j] + w * e_cv[j] * e_cv[j];
  }
  const double yp = ypred + rf.beta0;
  if (p.n_data[0] > 2.0 * n) rf.trustworthy = true;

  // 2.4 - 2.6
  if (cfg_.update_D) update_distance_metric<N>(rf, xn, w, dwdq, ddwdqdq, e_cv_R, e);
  check_add_projection(rf);
  const double tau = cfg_.tau_lambda;
  for (int j = 0; j < rf.n_reg; ++j) {
    p.n_data[j] = p.n_data[j] * p.lambda[j] + 1.0;
    p.lambda[j] = tau * p.lambda[j] + cfg_.final_lambda * (1.0 - tau);
  }
  return yp;
}

// lwpr.md §3.1. Gradient descent on the upper-triangular factor M of D = M^T M for the
// leave-one-out cost plus the penalty (gamma/N) sum_ij D_ij^2.
template <int N>
void Lwpr::update_distance_metric(LwprRf& rf, const double* xn, double w, double dwdq,
                                  double ddwdqdq, double e_cv, double e) {
  const int n = N > 0 ? N : n_in_;
  const int R = rf.n_reg;
  RfPtr<double> p(rf.v.data(), n);

  // Which directions have enough data for the gradient. The C library tests every direction with
  // lambda[0] (Matlab uses each direction's own lambda); we follow C.
  bool ok[kLwprMaxIn] = {};
  const double one_m_lam0 = 1.0 - p.lambda[0];
  for (int j = 0; j < R; ++j) ok[j] = p.n_data[j] * one_m_lam0 > 0.1;
  if (!ok[0]) return;

  const double pen = cfg_.penalty / n;
  double h_sum = 0.0;
  for (int j = 0; j < R; ++j) {
    if (ok[j]) h_sum += p.s[j] * p.s[j] / p.SSs2[j];
  }
  const double h = w * h_sum;  // leverage w s^T P_s s
  const double W = p.sum_w[0];
  // E: CV error sum of the last direction, or of the one before while the last is not trusted
  // (the same choice as e_cv passed in, as in C).
  const double E = R == 1 ? p.sum_e_cv2[0]
                          : (p.n_data[R - 1] > 2.0 * n ? p.sum_e_cv2[R - 1] : p.sum_e_cv2[R - 2]);
  double tm = rf.sum_e2 / (E + 1e-10);  // transient multiplier, to the 4th power, capped at 1
  tm *= tm;
  tm *= tm;
  tm = std::min(tm, 1.0);

  const double e2 = e * e;
  const double e_cv2 = e_cv * e_cv;
  double Ps[kLwprMaxIn], Pse[kLwprMaxIn];
  double dJ1dw = e_cv2 - E / W;
  for (int j = 0; j < R; ++j) {
    if (ok[j]) {
      Ps[j] = p.s[j] / p.SSs2[j];
      Pse[j] = e * Ps[j];
      dJ1dw -= 2.0 * Pse[j] * p.H[j] + 2.0 * Ps[j] * Ps[j] * p.r[j];
    } else {
      Ps[j] = Pse[j] = 0.0;
    }
  }
  dJ1dw /= W;
  const double wW = w / W;

  // Second derivative of J1 with respect to w: the reference's approximation, only for IDBD.
  double ddJ1dwdw = 0.0;
  if (cfg_.meta) {
    double sPse = 0.0;
    for (int j = 0; j < R; ++j) sPse += p.s[j] * Pse[j];
    ddJ1dwdw = 2.0 * (e2 * h_sum - e_cv2 / W) + E / (W * W);
    for (int j = 0; j < R; ++j) ddJ1dwdw += 4.0 * (Pse[j] / W + Ps[j] * sPse) * p.H[j];
    ddJ1dwdw /= W;
  }

  double d[kLwprMaxIn];
  for (int i = 0; i < n; ++i) d[i] = xn[i] - p.c[i];

  // IDBD step on one element (Sutton 1992 with the reference's clipping), then returns the step.
  const double meta_rate = cfg_.meta_rate;
  auto idbd = [&](std::size_t k, double dJdM, double ddJdMdM) {
    const double step = std::clamp(meta_rate * tm * dJdM * p.hm[k], -0.1, 0.1);
    const double b = std::clamp(p.b[k] - step, -10.0, 10.0);
    p.b[k] = b;
    const double a = std::exp(b);
    p.alpha[k] = a;
    const double decay = std::max(0.0, 1.0 - a * ddJdMdM * tm);
    p.hm[k] = p.hm[k] * decay - a * tm * dJdM;
  };

  if (cfg_.diag_only) {
    double max_m = 0.0;
    for (int i = 0; i < n; ++i) max_m = std::max(max_m, std::abs(p.M[i * (n + 1)]));
    for (int i = 0; i < n; ++i) {
      const std::size_t k = idx(i, i, n);
      const double m = p.M[k];
      const double dqdM = 2.0 * m * d[i] * d[i];
      const double dwdM = dqdM * dwdq;
      const double dJ2dM = 4.0 * pen * m * p.D[k];
      const double dJdM = wW * dJ2dM + dJ1dw * dwdM;
      if (cfg_.meta) {
        const double ddwdMdM = ddwdqdq * dqdM * dqdM + 2.0 * dwdq * d[i] * d[i];
        const double ddJ2dMdM = 4.0 * pen * (p.D[k] + 2.0 * m * m);
        idbd(k, dJdM, wW * ddJ2dMdM + ddwdMdM * dJ1dw + dwdM * dwdM * ddJ1dwdw);
      }
      // Step guard: an element whose step exceeds 0.1 max|M| is skipped and its rate halved.
      // The comparison is signed, as in the reference: only large shrinking steps of M (widening
      // the RF) are blocked.
      const double dM = p.alpha[k] * tm * dJdM;
      if (dM > 0.1 * max_m) {
        p.alpha[k] *= 0.5;
      } else {
        p.M[k] -= dM;
      }
    }
    for (int i = 0; i < n; ++i) {
      const std::size_t k = idx(i, i, n);
      p.D[k] = p.M[k] * p.M[k];
    }
  } else {
    double max_m = 0.0;
    for (int i = 0; i < n; ++i) {
      for (int j = i; j < n; ++j) max_m = std::max(max_m, std::abs(p.M[idx(i, j, n)]));
    }
    // All derivatives from the current M and D first, then the steps.
    double dJdM[kLwprMaxIn * kLwprMaxIn];
    double ddJdMdM[kLwprMaxIn * kLwprMaxIn];
    for (int r = 0; r < n; ++r) {
      double md = 0.0;      // (M d)_r
      double row_sq = 0.0;  // sum_i M_ri^2
      for (int i = r; i < n; ++i) {
        md += p.M[idx(r, i, n)] * d[i];
        row_sq += p.M[idx(r, i, n)] * p.M[idx(r, i, n)];
      }
      for (int m = r; m < n; ++m) {
        const std::size_t k = idx(r, m, n);
        double mD = 0.0;  // (M D)_rm
        for (int i = r; i < n; ++i) mD += p.M[idx(r, i, n)] * p.D[idx(i, m, n)];
        const double dqdM = 2.0 * d[m] * md;
        const double dwdM = dqdM * dwdq;
        const double dJ2dM = 4.0 * pen * mD;
        dJdM[k] = wW * dJ2dM + dJ1dw * dwdM;
        if (cfg_.meta) {
          const double ddwdMdM = ddwdqdq * dqdM * dqdM + 2.0 * dwdq * d[m] * d[m];
          const double mrm = p.M[k];
          const double ddJ2dMdM = 4.0 * pen * (p.D[idx(m, m, n)] + mrm * mrm + row_sq);
          ddJdMdM[k] = wW * ddJ2dMdM + ddwdMdM * dJ1dw + dwdM * dwdM * ddJ1dwdw;
        }
      }
    }
    for (int r = 0; r < n; ++r) {
      for (int m = r; m < n; ++m) {
        const std::size_t k = idx(r, m, n);
        if (cfg_.meta) idbd(k, dJdM[k], ddJdMdM[k]);
        const double dM = p.alpha[k] * tm * dJdM[k];
        if (dM > 0.1 * max_m) {  // signed step guard, see the diagonal case
          p.alpha[k] *= 0.5;
        } else {
          p.M[k] -= dM;
        }
      }
    }
    for (int i = 0; i < n; ++i) {
      for (int j = i; j < n; ++j) {
        double v = 0.0;
        for (int k = 0; k <= i; ++k) v += p.M[idx(k, i, n)] * p.M[idx(k, j, n)];
        p.D[idx(i, j, n)] = v;
        p.D[idx(j, i, n)] = v;
      }
    }
  }

  // Memory traces of the leave-one-out gradient.
  for (int j = 0; j < R; ++j) {
    if (ok[j]) {
      p.H[j] = p.lambda[j] * p.H[j] + (w / (1.0 - h)) * p.s[j] * e_cv * tm;
      p.r[j] = p.lambda[j] * p.r[j] + (w * w * e_cv2 / (1.0 - h)) * p.s[j] * p.s[j] * tm;
    }
  }
}

// lwpr.md §3.2.
void Lwpr::check_add_projection(LwprRf& rf) const {
  const int n = n_in_;
  const int R = rf.n_reg;
  if (R >= n) return;
  RfPtr<double> p(rf.v.data(), n);
  const double mse_r = p.sum_e_cv2[R - 1] / p.sum_w[R - 1] + 1e-10;
  const double mse_r1 = p.sum_e_cv2[R - 2] / p.sum_w[R - 2] + 1e-10;
  if (mse_r < cfg_.add_threshold * mse_r1 && p.n_data[R - 1] > 0.99 * p.n_data[0] &&
      p.n_data[R - 1] * (1.0 - p.lambda[R - 1]) > 0.5) {
    const int j = R;  // all per-direction fields of j are still zero
    p.SSs2[j] = cfg_.init_S2;
    p.U[idx(j, j, n)] = 1.0;
    p.P[idx(j, j, n)] = 1.0;
    p.sum_w[j] = kInitSumW;
    p.lambda[j] = cfg_.init_lambda;
    rf.n_reg = R + 1;
    rf.SSp = 0.0;
  }
}

// ---------------------------------------------------------------------------------------------
// Prediction (lwpr.md §4)

template <bool kWithConf>
void Lwpr::predict_output(int o, const double* xn, double cutoff,
                          LwprPrediction& out) const noexcept {
  const int n = n_in_;
  const Sub& sub = sub_[static_cast<std::size_t>(o)];
  const bool gauss = cfg_.kernel == LwprKernel::kGaussian;
  PredictSums acc;
  const CacheLayout L(n, cfg_.diag_only);
  dispatch_dims(n, cfg_.diag_only, [&](auto N, auto diag) {
    predict_records<N.value, diag.value, kWithConf>(sub.cache.data(), sub.rfs.size(), L, n, xn,
                                                    gauss, cutoff, acc);
  });
  const double no = cfg_.norm_out[static_cast<std::size_t>(o)];
  out.sum_w = acc.sum_w;
  out.w_max = acc.w_max;
  if (acc.sum_w > 0.0) {
    const double mean = acc.sum_wy / acc.sum_w;
    out.mean = mean * no;
    if constexpr (kWithConf) {
      // sum_w * (mixture variance): sum w s2 + sum w (y_k - y)^2, as the reference computes it.
      const double r = std::abs(acc.sum_conf + acc.sum_wyy - acc.sum_wy * mean);
      out.conf = std::sqrt(r) / acc.sum_w * no;
      out.variance = r / acc.sum_w * no * no;
    }
  } else {
    out.mean = 0.0;
    out.conf = kLwprNoSupport;
    out.variance = kLwprNoSupport;
  }
}

LwprPrediction Lwpr::predict_one(std::span<const double> x, int out, double cutoff) const noexcept {
  double xn[kLwprMaxIn];
  for (int i = 0; i < n_in_; ++i) {
    xn[i] = x[static_cast<std::size_t>(i)] / cfg_.norm_in[static_cast<std::size_t>(i)];
  }
  LwprPrediction p;
  predict_output<true>(out, xn, cutoff, p);
  return p;
}

Status Lwpr::predict(std::span<const double> x, std::span<LwprPrediction> out,
                     double cutoff) const noexcept {
  if (!configured_) return Status::kNotConfigured;
  if (x.size() != static_cast<std::size_t>(n_in_) ||
      out.size() != static_cast<std::size_t>(n_out_)) {
    return Status::kInvalidArgument;
  }
  if (!all_finite(x)) return Status::kNonFinite;
  double xn[kLwprMaxIn];
  for (int i = 0; i < n_in_; ++i) {
    xn[i] = x[static_cast<std::size_t>(i)] / cfg_.norm_in[static_cast<std::size_t>(i)];
  }
  for (int o = 0; o < n_out_; ++o)
    predict_output<true>(o, xn, cutoff, out[static_cast<std::size_t>(o)]);
  return Status::kOk;
}

Status Lwpr::predict_mean(std::span<const double> x, std::span<double> y,
                          double cutoff) const noexcept {
  if (!configured_) return Status::kNotConfigured;
  if (x.size() != static_cast<std::size_t>(n_in_) || y.size() != static_cast<std::size_t>(n_out_)) {
    return Status::kInvalidArgument;
  }
  if (!all_finite(x)) return Status::kNonFinite;
  double xn[kLwprMaxIn];
  for (int i = 0; i < n_in_; ++i) {
    xn[i] = x[static_cast<std::size_t>(i)] / cfg_.norm_in[static_cast<std::size_t>(i)];
  }
  for (int o = 0; o < n_out_; ++o) {
    LwprPrediction p;
    predict_output<false>(o, xn, cutoff, p);
    y[static_cast<std::size_t>(o)] = p.mean;
  }
  return Status::kOk;
}

Status Lwpr::predict_jacobian(std::span<const double> x, std::span<double> y, std::span<double> jac,
                              double cutoff) const noexcept {
  if (!configured_) return Status::kNotConfigured;
  const int n = n_in_;
  if (x.size() != static_cast<std::size_t>(n) || y.size() != static_cast<std::size_t>(n_out_) ||
      jac.size() != static_cast<std::size_t>(n_out_) * static_cast<std::size_t>(n)) {
    return Status::kInvalidArgument;
  }
  if (!all_finite(x)) return Status::kNonFinite;
  double xn[kLwprMaxIn];
  for (int i = 0; i < n; ++i)
    xn[i] = x[static_cast<std::size_t>(i)] / cfg_.norm_in[static_cast<std::size_t>(i)];
  for (int o = 0; o < n_out_; ++o) {
    const Sub& sub = sub_[static_cast<std::size_t>(o)];
    double sum_w = 0.0, sum_wy = 0.0;
    double sum_dw[kLwprMaxIn] = {}, sum_ydw_wdy[kLwprMaxIn] = {};
    for (const LwprRf& rf : sub.rfs) {
      if (!rf.trustworthy) continue;
      RfPtr<const double> p(rf.v.data(), n);
      double d[kLwprMaxIn], Dd[kLwprMaxIn];
      for (int i = 0; i < n; ++i) d[i] = xn[i] - p.c[i];
      double q = 0.0;
      for (int i = 0; i < n; ++i) {
        double t = 0.0;
        for (int j = 0; j < n; ++j) t += p.D[idx(i, j, n)] * d[j];
        Dd[i] = t;
        q += d[i] * t;
      }
      double wq = q;
      activations(cfg_.kernel == LwprKernel::kGaussian, &wq, 1);
      const Kernel kr = kernel_derivatives(cfg_.kernel, q, wq);
      if (!(kr.w > cutoff)) continue;
      const int R = used_directions(p.n_data, rf.n_reg, n);
      double g[kLwprMaxIn * kLwprMaxIn];
      projection_gradients(p.U, p.P, R, n, g);
      double xr[kLwprMaxIn], slope[kLwprMaxIn] = {};
      for (int i = 0; i < n; ++i) xr[i] = xn[i] - p.mean_x[i];
      double yk = rf.beta0;
      for (int r = 0; r < R; ++r) {
        double s = 0.0;
        for (int i = 0; i < n; ++i) s += g[r * n + i] * xr[i];
        yk += p.beta[r] * s;
        for (int i = 0; i < n; ++i) slope[i] += p.beta[r] * g[r * n + i];
      }
      sum_w += kr.w;
      sum_wy += kr.w * yk;
      for (int i = 0; i < n; ++i) {
        const double dw = 2.0 * kr.dwdq * Dd[i];
        sum_dw[i] += dw;
        sum_ydw_wdy[i] += yk * dw + kr.w * slope[i];
      }
    }
    const double no = cfg_.norm_out[static_cast<std::size_t>(o)];
    double* jrow = jac.data() + static_cast<std::size_t>(o) * static_cast<std::size_t>(n);
    if (sum_w > 0.0) {
      const double mean = sum_wy / sum_w;
      y[static_cast<std::size_t>(o)] = mean * no;
      for (int i = 0; i < n; ++i) {
        jrow[i] = (sum_ydw_wdy[i] - mean * sum_dw[i]) / sum_w * no /
                  cfg_.norm_in[static_cast<std::size_t>(i)];
      }
    } else {
      y[static_cast<std::size_t>(o)] = 0.0;
      for (int i = 0; i < n; ++i) jrow[i] = 0.0;
    }
  }
  return Status::kOk;
}

// ---------------------------------------------------------------------------------------------
// Introspection

LwprRfInfo Lwpr::rf_info(int out, int k) const {
  const LwprRf& rf = sub_.at(static_cast<std::size_t>(out)).rfs.at(static_cast<std::size_t>(k));
  const int n = n_in_;
  const std::size_t nn = static_cast<std::size_t>(n), n2 = nn * nn;
  RfPtr<const double> p(rf.v.data(), n);
  LwprRfInfo info;
  info.c.assign(p.c, p.c + nn);
  info.D.assign(p.D, p.D + n2);
  info.M.assign(p.M, p.M + n2);
  info.alpha.assign(p.alpha, p.alpha + n2);
  info.mean_x.assign(p.mean_x, p.mean_x + nn);
  info.beta.assign(p.beta, p.beta + rf.n_reg);
  info.SSs2.assign(p.SSs2, p.SSs2 + rf.n_reg);
  info.n_data.assign(p.n_data, p.n_data + rf.n_reg);
  info.lambda.assign(p.lambda, p.lambda + rf.n_reg);
  info.beta0 = rf.beta0;
  info.n_reg = rf.n_reg;
  info.trustworthy = rf.trustworthy;
  return info;
}

std::vector<LwprLinearRf> Lwpr::linear_rfs(int out) const {
  const int n = n_in_;
  const std::size_t nn = static_cast<std::size_t>(n), n2 = nn * nn;
  std::vector<LwprLinearRf> result;
  for (const LwprRf& rf : sub_.at(static_cast<std::size_t>(out)).rfs) {
    if (!rf.trustworthy) continue;
    RfPtr<const double> p(rf.v.data(), n);
    const int R = used_directions(p.n_data, rf.n_reg, n);
    double g[kLwprMaxIn * kLwprMaxIn];
    projection_gradients(p.U, p.P, R, n, g);
    LwprLinearRf lin;
    lin.center.assign(p.c, p.c + nn);
    lin.metric_M.assign(p.M, p.M + n2);
    if (cfg_.diag_only) {  // M's off-diagonal elements are not used (nor updated) in this mode
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          if (i != j) lin.metric_M[idx(i, j, n)] = 0.0;
        }
      }
    }
    lin.mean_x.assign(p.mean_x, p.mean_x + nn);
    lin.slope.assign(nn, 0.0);
    lin.var_factor.assign(n2, 0.0);
    for (int r = 0; r < R; ++r) {
      const double inv_sd = 1.0 / std::sqrt(p.SSs2[r]);
      for (int i = 0; i < n; ++i) {
        lin.slope[static_cast<std::size_t>(i)] += p.beta[r] * g[r * n + i];
        lin.var_factor[idx(r, i, n)] = g[r * n + i] * inv_sd;
      }
    }
    lin.beta0 = rf.beta0;
    lin.noise_scale = p.sum_e_cv2[R - 1] / (p.sum_w[R - 1] - rf.SSp);
    lin.n_dirs = R;
    result.push_back(std::move(lin));
  }
  return result;
}

namespace {
// Bitwise on purpose (NaN payloads and signed zeros count as differences).
// NOLINTBEGIN(bugprone-suspicious-memory-comparison)
bool bits_equal(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}
bool bits_equal(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }
// NOLINTEND(bugprone-suspicious-memory-comparison)
}  // namespace

bool Lwpr::same_state(const Lwpr& o) const {
  const LwprConfig &a = cfg_, &b = o.cfg_;
  if (configured_ != o.configured_ || n_in_ != o.n_in_ || n_out_ != o.n_out_) return false;
  if (a.n_in != b.n_in || a.n_out != b.n_out ||
      !bits_equal(a.init_D_spherical, b.init_D_spherical) ||
      !bits_equal(a.init_D_full, b.init_D_full) || !bits_equal(a.init_alpha, b.init_alpha) ||
      !bits_equal(a.init_alpha_full, b.init_alpha_full) || !bits_equal(a.w_gen, b.w_gen) ||
      !bits_equal(a.w_prune, b.w_prune) || a.diag_only != b.diag_only || a.meta != b.meta ||
      !bits_equal(a.meta_rate, b.meta_rate) || !bits_equal(a.penalty, b.penalty) ||
      !bits_equal(a.init_lambda, b.init_lambda) || !bits_equal(a.final_lambda, b.final_lambda) ||
      !bits_equal(a.tau_lambda, b.tau_lambda) || !bits_equal(a.init_S2, b.init_S2) ||
      !bits_equal(a.add_threshold, b.add_threshold) || !bits_equal(a.norm_in, b.norm_in) ||
      !bits_equal(a.norm_out, b.norm_out) || a.update_D != b.update_D || a.kernel != b.kernel) {
    return false;
  }
  if (!bits_equal(init_d_, o.init_d_) || !bits_equal(init_m_, o.init_m_) ||
      !bits_equal(init_alpha_, o.init_alpha_) || n_data_ != o.n_data_ ||
      !bits_equal(mean_x_, o.mean_x_) || !bits_equal(var_x_, o.var_x_) ||
      sub_.size() != o.sub_.size()) {
    return false;
  }
  for (std::size_t s = 0; s < sub_.size(); ++s) {
    if (sub_[s].n_pruned != o.sub_[s].n_pruned || sub_[s].rfs.size() != o.sub_[s].rfs.size())
      return false;
    for (std::size_t k = 0; k < sub_[s].rfs.size(); ++k) {
      const LwprRf &x = sub_[s].rfs[k], &y = o.sub_[s].rfs[k];
      if (x.n_reg != y.n_reg || x.trustworthy != y.trustworthy || !bits_equal(x.beta0, y.beta0) ||
          !bits_equal(x.sum_e2, y.sum_e2) || !bits_equal(x.SSp, y.SSp) || !bits_equal(x.w, y.w) ||
          !bits_equal(x.v, y.v)) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace pi2rh
// NOLINTEND(readability-identifier-naming)
