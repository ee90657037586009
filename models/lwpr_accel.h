// The learned accelerations as every rollout evaluates them: the CPU per-rollout and tile paths and
// the CUDA kernels all run these expressions in this order, so the backends round alike (the
// equivalence tests in tests/gpu compare them bit for bit). Host/device, no allocation.
//
// Per output o at normalized input xn (LwprFlat, learning/lwpr_flat.h): the receptive fields in
// index order k = 0 .. n_rf - 1, each with weight w_k (Gaussian or bisquare of the metric distance,
// 0 at or below the cutoff) and local prediction y_k = beta0 + slope . (xn - mean_x), summed one
// after the other:
//   mean = (sum w y / sum w) norm_out   (the analytic prior where sum w = 0: no support)
// and, for sampled sub-rollouts, sigma^2 from the same pass: with the local variances
// v_k = noise_k (1 + w_k |T_k (xn - mean_x)|^2) and the spread of the y_k taken about the prior
// (shift s = prior / norm_out, so the one-pass sums do not cancel),
//   spread  = sum w (y - s)^2 - (sum w (y - s))^2 / sum w       (= sum w (y - mean)^2)
//   mixture = (sum w v + spread) / sum w  norm_out^2             (the paper's Eq. 1)
//   conf^2  = mixture / sum w                                    (LWPR's confidence bound squared)
// conf^2 grows as the support sum w thins out away from the data, the mixture variance does not.
// conf^2 is capped at kLwprUnsupportedVariance, the variance used where no RF is active at all, so
// that less support never claims more certainty than none.
#pragma once

#include "core/fast_math.h"
#include "core/hd.h"
#include "learning/lwpr_flat.h"

namespace pi2rh {

enum class LwprVariance : int { kMixture = 0, kConfidence };

// sigma^2 ((m/s^2)^2) where no receptive field supports the input: the analytic acceleration
// stands in as the mean, with sigma = 2 m/s^2 (about 0.2 g).
inline constexpr float kLwprUnsupportedVariance = 4.0f;

// The per-output sums of one evaluation.
struct LwprSums {
  float sw = 0.f, swy = 0.f;               // sum w, sum w y
  float swd = 0.f, swdd = 0.f, swv = 0.f;  // sum w (y - s), sum w (y - s)^2, sum w v
};

// Mean (and when kVar, sigma^2 >= 0) of one output from its sums.
template <bool kVar>
PI2RH_HD void lwpr_finish(const LwprSums& s, float norm_out, float prior, LwprVariance mode,
                          float* mean, float* var) {
  const bool supported = s.sw > 0.f;
  *mean = supported ? s.swy / s.sw * norm_out : prior;
  if constexpr (kVar) {
    if (!supported) {
      *var = kLwprUnsupportedVariance;
      return;
    }
    const float dbar = s.swd / s.sw;
    const float spread = s.swdd - s.swd * dbar;
    const float mix = (s.swv + (spread > 0.f ? spread : 0.f)) / s.sw * norm_out * norm_out;
    float v = mix;
    if (mode == LwprVariance::kConfidence) {
      v = mix / s.sw;
      v = v < kLwprUnsupportedVariance ? v : kLwprUnsupportedVariance;
    }
    *var = v > 0.f ? v : 0.f;
  }
}

// Adds receptive field k of output o at xn (I values) to the sums (nothing where its weight is 0).
// kDiag: M is diagonal; kBisquare: bisquare kernel, else Gaussian. shift: the spread's shift (kVar
// only).
template <bool kVar, bool kDiag, bool kBisquare, int I, int O, int R>
PI2RH_HD void lwpr_add_rf(const LwprFlat<I, O, R>& f, int o, int k, const float* xn, float shift,
                          LwprSums* s) {
  float q = 0.f;
  PI2RH_LWPR_UNROLL
  for (int i = 0; i < I; ++i) {
    if constexpr (kDiag) {
      const float z = f.m[o][lwpr_flat_detail::tri_index<I>(i, i)][k] * (xn[i] - f.c[o][i][k]);
      q += z * z;
    } else {
      float z = 0.f;
      PI2RH_LWPR_UNROLL
      for (int l = i; l < I; ++l)
        z += f.m[o][lwpr_flat_detail::tri_index<I>(i, l)][k] * (xn[l] - f.c[o][l][k]);
      q += z * z;
    }
  }
  float w;
  if constexpr (kBisquare) {
    const float t = 1.0f - 0.25f * q;
    w = t > 0.0f ? t * t : 0.0f;
  } else {
    w = fast_exp(-0.5f * q);
  }
  w = w > f.cutoff ? w : 0.f;
  // An inactive field adds exactly 0 to every sum (w y, w (y - s), ... are +-0 for finite y, and
  // no sum is -0): skipping it changes no bit (the tile form, which does not skip, checks this).
  if (!(w > 0.f)) return;
  float xr[I];
  float y = f.beta0[o][k];
  PI2RH_LWPR_UNROLL
  for (int i = 0; i < I; ++i) {
    xr[i] = xn[i] - f.mean_x[o][i][k];
    y += f.slope[o][i][k] * xr[i];
  }
  s->sw += w;
  s->swy += w * y;
  if constexpr (kVar) {
    float qv = 0.f;
    PI2RH_LWPR_UNROLL
    for (int i = 0; i < I; ++i) {
      float z = 0.f;
      PI2RH_LWPR_UNROLL
      for (int l = i; l < I; ++l) z += f.t[o][lwpr_flat_detail::tri_index<I>(i, l)][k] * xr[l];
      qv += z * z;
    }
    const float v = f.noise[o][k] * (1.0f + w * qv);
    const float d = y - shift;
    s->swd += w * d;
    s->swdd += w * d * d;
    s->swv += w * v;
  }
}

namespace lwpr_accel_detail {
template <bool kVar, bool kDiag, bool kBisquare, int I, int O, int R>
PI2RH_HD void output_k(const LwprFlat<I, O, R>& f, int o, const float* xn, float prior,
                       LwprVariance mode, float* mean, float* var) {
  LwprSums s;
  const float shift = kVar ? prior / f.norm_out[o] : 0.f;
  const int n = f.n_rf[o];
  for (int k = 0; k < n; ++k) lwpr_add_rf<kVar, kDiag, kBisquare>(f, o, k, xn, shift, &s);
  lwpr_finish<kVar>(s, f.norm_out[o], prior, mode, mean, var);
}
}  // namespace lwpr_accel_detail

// Mean and, when kVar, sigma^2 (mode) of output o at normalized input xn (Flat::kMaxIn values,
// unused inputs 0); prior: the analytic acceleration, the mean where no RF is active.
template <bool kVar, int I, int O, int R>
PI2RH_HD void lwpr_output(const LwprFlat<I, O, R>& f, int o, const float* xn, float prior,
                          LwprVariance mode, float* mean, float* var) {
  namespace d = lwpr_accel_detail;
  if (f.kernel == 1) {
    if (f.diag_only)
      d::output_k<kVar, true, true>(f, o, xn, prior, mode, mean, var);
    else
      d::output_k<kVar, false, true>(f, o, xn, prior, mode, mean, var);
  } else {
    if (f.diag_only)
      d::output_k<kVar, true, false>(f, o, xn, prior, mode, mean, var);
    else
      d::output_k<kVar, false, false>(f, o, xn, prior, mode, mean, var);
  }
}

}  // namespace pi2rh
