// Lwpr prediction (lwpr.md §4): the per-RF cache of affine local models, the mean / confidence /
// variance predictors, and the Jacobian. All predictors are const, noexcept and allocation-free.
#include <algorithm>
#include <cmath>
#include <type_traits>

#include "learning/lwpr.h"
#include "learning/lwpr_internal.h"

// The algorithm keeps the notation of lwpr.md and the paper (D, M, R, SSs2, dJdM, ...), so the
// lower_case naming check is off in this file.
// NOLINTBEGIN(readability-identifier-naming)
namespace pi2rh {

using lwpr_detail::activations;
using lwpr_detail::all_finite;
using lwpr_detail::CacheLayout;
using lwpr_detail::dispatch_n;
using lwpr_detail::idx;
using lwpr_detail::Kernel;
using lwpr_detail::kernel_derivatives;
using lwpr_detail::projection_gradients;
using lwpr_detail::record_distance;
using lwpr_detail::RfPtr;
using lwpr_detail::used_directions;

namespace {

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

}  // namespace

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

// update_output<N> (lwpr_update.cc) calls these.
template void Lwpr::sync_cache<0>(Sub&, std::size_t) const;
template void Lwpr::sync_cache<1>(Sub&, std::size_t) const;
template void Lwpr::sync_cache<2>(Sub&, std::size_t) const;
template void Lwpr::sync_cache<3>(Sub&, std::size_t) const;
template void Lwpr::sync_cache<4>(Sub&, std::size_t) const;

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

}  // namespace pi2rh
// NOLINTEND(readability-identifier-naming)
