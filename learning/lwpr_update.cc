// Lwpr training step (lwpr.md §3): activations, the per-RF update (means and incremental PLS,
// §3 step 2), the projection check (§3.2), RF creation (step 3) and pruning (step 4). The
// distance-metric step (§3.1) is in lwpr_distance_metric.cc.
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
using lwpr_detail::record_distance;
using lwpr_detail::rf_block_size;
using lwpr_detail::RfPtr;
using lwpr_detail::used_directions;

namespace {

constexpr double kUpdateGate = 1e-3;  // only RFs with w > this are updated (lwpr_aux.c)
constexpr double kInitSumW = 1e-10;   // sum_w and n_data of a new direction (lwpr_aux_init_rf)

double trace_of_D(const LwprRf& rf, int n) {
  RfPtr<const double> p(rf.v.data(), n);
  double t = 0.0;
  for (int i = 0; i < n; ++i) t += p.D[idx(i, i, n)];
  return t;
}

}  // namespace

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
    // Step 4: prune one of the two most active RFs, chosen by trace(D) (LwprPruneRule): the
    // narrower (Matlab, the documentation) or the wider (the C library). As in C, pruning is
    // skipped in a step that added an RF. The gap is filled by the last RF.
    const double tr_max = trace_of_D(sub.rfs[static_cast<std::size_t>(i_max)], n);
    const double tr_sec = trace_of_D(sub.rfs[static_cast<std::size_t>(i_sec)], n);
    const bool remove_max =
        cfg_.prune_rule == LwprPruneRule::kNarrower ? tr_max > tr_sec : tr_max < tr_sec;
    const int victim = remove_max ? i_max : i_sec;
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

}  // namespace pi2rh
// NOLINTEND(readability-identifier-naming)
