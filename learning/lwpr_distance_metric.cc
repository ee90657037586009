// Lwpr distance-metric learning (lwpr.md §3.1): one stochastic gradient step on the Cholesky
// factor M of each updated RF's metric D = M^T M, with optional IDBD learning rates.
#include <algorithm>
#include <cmath>

#include "learning/lwpr.h"
#include "learning/lwpr_internal.h"

// The algorithm keeps the notation of lwpr.md and the paper (D, M, R, SSs2, dJdM, ...), so the
// lower_case naming check is off in this file.
// NOLINTBEGIN(readability-identifier-naming)
namespace pi2rh {

using lwpr_detail::idx;
using lwpr_detail::RfPtr;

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

// update_rf<N> (lwpr_update.cc) calls these.
template void Lwpr::update_distance_metric<0>(LwprRf&, const double*, double, double, double,
                                              double, double);
template void Lwpr::update_distance_metric<1>(LwprRf&, const double*, double, double, double,
                                              double, double);
template void Lwpr::update_distance_metric<2>(LwprRf&, const double*, double, double, double,
                                              double, double);
template void Lwpr::update_distance_metric<3>(LwprRf&, const double*, double, double, double,
                                              double, double);
template void Lwpr::update_distance_metric<4>(LwprRf&, const double*, double, double, double,
                                              double, double);

}  // namespace pi2rh
// NOLINTEND(readability-identifier-naming)
