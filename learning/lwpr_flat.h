// A trained LWPR model in a flat, trivially copyable, fixed-capacity layout, with host/device
// prediction (mean and the mixture variance of Williams et al. 2014, Eq. 1). Plain float arrays,
// no Eigen, no virtual calls, no exceptions, no allocation: the same code runs in CPU and CUDA
// rollouts. Build one with export_lwpr_flat() (learning/lwpr_flat_export.h); it is a snapshot and
// does not follow later updates of the Lwpr.
//
// Why no PLS at prediction time: with U and P fixed, each RF's prediction is affine in the input,
// y_k = beta0 + b . (xn - mean_x) with b the exact slope, and sum_r s_r^2/SSs2_r is a quadratic
// form (xn - mean_x)^T Q (xn - mean_x). We export the upper-triangular factor T of Q = T^T T (a
// Givens QR of the scaled projection gradients), so the form is |T (xn - mean_x)|^2 >= 0.
//
// Semantics equal Lwpr::predict (same RFs: trustworthy ones with w > cutoff), in float:
//   mean = sum_k w_k y_k / sum_k w_k,
//   var  = sum_k (w_k / sum_j w_j) ((y_k - mean)^2 + s2_k),  s2_k = noise_k (1 + w_k |T_k xr|^2),
// both in output units (var in units^2). With no active RF: mean = 0, var = kLwprFlatNoSupport,
// and the returned weight sum is 0.
//
// Layout: structure of arrays, [output][coefficient][rf], so the host loop vectorizes across RFs
// and, on the GPU, all threads of a warp read the same address (a broadcast).
#pragma once

#include <type_traits>

#include "core/fast_math.h"
#include "core/hd.h"

// Full unrolling of the fixed-size inner loops, so that the host compiler vectorizes the loop
// over RFs (GCC only vectorizes innermost loops).
// (Under nvcc the host pass gets no pragma: the frontend rejects GCC's and GCC rejects nvcc's.)
#if defined(__CUDA_ARCH__)
#define PI2RH_LWPR_UNROLL _Pragma("unroll")
#elif defined(__CUDACC__)
#define PI2RH_LWPR_UNROLL
#elif defined(__clang__)
#define PI2RH_LWPR_UNROLL _Pragma("clang loop unroll(full)")
#elif defined(__GNUC__)
#define PI2RH_LWPR_UNROLL _Pragma("GCC unroll 64")
#else
#define PI2RH_LWPR_UNROLL
#endif

namespace pi2rh {

inline constexpr float kLwprFlatNoSupport = 1e20f;  // as kLwprNoSupport (lwpr_aux.c uses 1e20)

template <int MaxIn, int MaxOut, int MaxRf>
struct LwprFlat {
  static_assert(MaxIn >= 1 && MaxIn <= 8, "flat export supports up to 8 inputs");
  static_assert(MaxOut >= 1, "at least one output");
  static_assert(MaxRf >= 16 && MaxRf % 16 == 0, "RF capacity must be a positive multiple of 16");
  static constexpr int kMaxIn = MaxIn;
  static constexpr int kMaxOut = MaxOut;
  static constexpr int kMaxRf = MaxRf;
  static constexpr int kTri = MaxIn * (MaxIn + 1) / 2;  // packed upper triangle, row by row

  int n_in;
  int n_out;
  int kernel;                // 0 Gaussian, 1 bisquare (LwprKernel)
  int diag_only;             // 1: M is diagonal (the distance uses only m[i][i])
  float cutoff;              // RFs count when w > cutoff
  float inv_norm_in[MaxIn];  // unused inputs: 0
  float norm_out[MaxOut];
  int n_rf[MaxOut];
  // Unused inputs and RFs must be zero (export_lwpr_flat zeroes them): the host path evaluates
  // RFs in blocks of 16 and masks the ones beyond n_rf. Rows are 64-byte aligned for SIMD loads.
  alignas(64) float c[MaxOut][MaxIn][MaxRf];  // centre, normalized input
  float m[MaxOut][kTri][MaxRf];               // upper-triangular M, D = M^T M
  float mean_x[MaxOut][MaxIn][MaxRf];
  float slope[MaxOut][MaxIn][MaxRf];  // d y_k / d xn
  float beta0[MaxOut][MaxRf];
  float t[MaxOut][kTri][MaxRf];  // upper-triangular T, Q = T^T T
  float noise[MaxOut][MaxRf];    // sum_e_cv2 / (sum_w - SSp)
};

// The quadrotor dynamics model of the paper: inputs phi, theta, psi, F; outputs x'', y'', z''
// with 15, 15 and 24 RFs (Williams et al. 2014, as summarized in DESIGN.md).
using LwprFlatQuad = LwprFlat<4, 3, 32>;
static_assert(std::is_trivially_copyable_v<LwprFlatQuad>);

namespace lwpr_flat_detail {

// Index of (i, j), j >= i, in a row-by-row packed upper triangle of an I x I matrix.
template <int I>
PI2RH_HD constexpr int tri_index(int i, int j) {
  return i * I - i * (i - 1) / 2 + (j - i);
}

// Weight, local prediction and local variance of RF k of output o at normalized input xn.
template <bool kBisquare, bool kVar, bool kDiag, int I, int O, int R>
PI2RH_HD void eval_rf(const LwprFlat<I, O, R>& f, int o, int k, const float* xn, float& w_out,
                      float& y_out, float& v_out) {
  float d[I];
  PI2RH_LWPR_UNROLL
  for (int i = 0; i < I; ++i) d[i] = xn[i] - f.c[o][i][k];
  float q = 0.0f;
  if constexpr (kDiag) {
    PI2RH_LWPR_UNROLL
    for (int i = 0; i < I; ++i) {
      const float z = f.m[o][tri_index<I>(i, i)][k] * d[i];
      q += z * z;
    }
  } else {
    PI2RH_LWPR_UNROLL
    for (int i = 0; i < I; ++i) {
      float z = 0.0f;
      PI2RH_LWPR_UNROLL
      for (int j = i; j < I; ++j) z += f.m[o][tri_index<I>(i, j)][k] * d[j];
      q += z * z;
    }
  }
  float w;
  if constexpr (kBisquare) {
    const float t = 1.0f - 0.25f * q;
    w = t > 0.0f ? t * t : 0.0f;
  } else {
    w = fast_exp(-0.5f * q);  // core/fast_math.h, the same polynomial on host and device
  }
  w = w > f.cutoff ? w : 0.0f;
  float xr[I];
  float y = f.beta0[o][k];
  PI2RH_LWPR_UNROLL
  for (int i = 0; i < I; ++i) {
    xr[i] = xn[i] - f.mean_x[o][i][k];
    y += f.slope[o][i][k] * xr[i];
  }
  w_out = w;
  y_out = y;
  if constexpr (kVar) {
    float qv = 0.0f;
    PI2RH_LWPR_UNROLL
    for (int i = 0; i < I; ++i) {
      float z = 0.0f;
      PI2RH_LWPR_UNROLL
      for (int j = i; j < I; ++j) z += f.t[o][tri_index<I>(i, j)][k] * xr[j];
      qv += z * z;
    }
    v_out = f.noise[o][k] * (1.0f + w * qv);
  } else {
    v_out = 0.0f;
  }
}

template <bool kBisquare, bool kVar, bool kDiag, int I, int O, int R>
PI2RH_HD float predict_blocked_k(const LwprFlat<I, O, R>& f, int o, const float* xn, float* mean,
                                 float* var) {
  // Blocks of 16 RFs (one AVX-512 vector of floats): unused RFs beyond n_rf are zero in the
  // export, give finite values, and are masked out below, so no scalar remainder loop runs.
  constexpr int kB = 16;
  float w[R], y[R], v[R];
  const int n = f.n_rf[o];
  const int n_pad = (n + kB - 1) / kB * kB;
  for (int kb = 0; kb < n_pad; kb += kB) {
    for (int l = 0; l < kB; ++l) {
      eval_rf<kBisquare, kVar, kDiag>(f, o, kb + l, xn, w[kb + l], y[kb + l], v[kb + l]);
    }
  }
  for (int k = n; k < n_pad; ++k) w[k] = 0.0f;
  float aw[kB] = {}, awy[kB] = {};
  for (int kb = 0; kb < n_pad; kb += kB) {
    for (int l = 0; l < kB; ++l) {
      aw[l] += w[kb + l];
      awy[l] += w[kb + l] * y[kb + l];
    }
  }
  float sw = 0.0f, swy = 0.0f;
  for (int l = 0; l < kB; ++l) {
    sw += aw[l];
    swy += awy[l];
  }
  if (!(sw > 0.0f)) {
    *mean = 0.0f;
    if (var) *var = kLwprFlatNoSupport;
    return 0.0f;
  }
  const float mu = swy / sw;
  *mean = mu * f.norm_out[o];
  if constexpr (kVar) {
    float a2[kB] = {};
    for (int kb = 0; kb < n_pad; kb += kB) {
      for (int l = 0; l < kB; ++l) {
        const float dy = y[kb + l] - mu;
        a2[l] += w[kb + l] * (v[kb + l] + dy * dy);
      }
    }
    float s2 = 0.0f;
    for (int l = 0; l < kB; ++l) s2 += a2[l];
    *var = s2 / sw * f.norm_out[o] * f.norm_out[o];
  }
  return sw;
}

template <bool kBisquare, bool kVar, bool kDiag, int I, int O, int R>
PI2RH_HD float predict_fused_k(const LwprFlat<I, O, R>& f, int o, const float* xn, float* mean,
                               float* var) {
  // One pass; sums of y are shifted by the first active RF's prediction to avoid cancellation.
  float sw = 0.0f, swd = 0.0f, swdd = 0.0f, swv = 0.0f, shift = 0.0f;
  const int n = f.n_rf[o];
  for (int k = 0; k < n; ++k) {
    float w, y, v;
    eval_rf<kBisquare, kVar, kDiag>(f, o, k, xn, w, y, v);
    if (w > 0.0f) {
      if (sw == 0.0f) shift = y;
      const float d = y - shift;
      sw += w;
      swd += w * d;
      if constexpr (kVar) {
        swdd += w * d * d;
        swv += w * v;
      }
    }
  }
  if (!(sw > 0.0f)) {
    *mean = 0.0f;
    if (var) *var = kLwprFlatNoSupport;
    return 0.0f;
  }
  const float dbar = swd / sw;
  *mean = (shift + dbar) * f.norm_out[o];
  if constexpr (kVar) {
    const float spread = swdd - swd * dbar;  // sum w (y_k - mean)^2
    *var = (swv + (spread > 0.0f ? spread : 0.0f)) / sw * f.norm_out[o] * f.norm_out[o];
  }
  return sw;
}

// Dispatch on the runtime diag_only flag (uniform across calls, so the branch is free).
template <bool kBisquare, bool kVar, int I, int O, int R>
PI2RH_HD float predict_blocked_d(const LwprFlat<I, O, R>& f, int o, const float* xn, float* mean,
                                 float* var) {
  return f.diag_only ? predict_blocked_k<kBisquare, kVar, true>(f, o, xn, mean, var)
                     : predict_blocked_k<kBisquare, kVar, false>(f, o, xn, mean, var);
}
template <bool kBisquare, bool kVar, int I, int O, int R>
PI2RH_HD float predict_fused_d(const LwprFlat<I, O, R>& f, int o, const float* xn, float* mean,
                               float* var) {
  return f.diag_only ? predict_fused_k<kBisquare, kVar, true>(f, o, xn, mean, var)
                     : predict_fused_k<kBisquare, kVar, false>(f, o, xn, mean, var);
}

}  // namespace lwpr_flat_detail

// Normalized input of a raw input x (n_in values); xn has room for MaxIn, unused entries are 0.
template <int I, int O, int R>
PI2RH_HD void lwpr_flat_normalize(const LwprFlat<I, O, R>& f, const float* x, float* xn) {
  for (int i = 0; i < I; ++i) xn[i] = i < f.n_in ? x[i] * f.inv_norm_in[i] : 0.0f;
}

// One output at a normalized input. var may be null (mean only, cheaper). Returns sum_k w_k.
// Blocked: per-RF values in stack arrays, reductions in 16 lanes (fast on CPUs). Fused: one pass,
// no arrays (for GPU threads). Both give the same values to float rounding.
template <int I, int O, int R>
PI2RH_HD float lwpr_flat_predict_blocked(const LwprFlat<I, O, R>& f, int o, const float* xn,
                                         float* mean, float* var) {
  namespace d = lwpr_flat_detail;
  if (f.kernel == 1) {
    return var ? d::predict_blocked_d<true, true>(f, o, xn, mean, var)
               : d::predict_blocked_d<true, false>(f, o, xn, mean, var);
  }
  return var ? d::predict_blocked_d<false, true>(f, o, xn, mean, var)
             : d::predict_blocked_d<false, false>(f, o, xn, mean, var);
}

template <int I, int O, int R>
PI2RH_HD float lwpr_flat_predict_fused(const LwprFlat<I, O, R>& f, int o, const float* xn,
                                       float* mean, float* var) {
  namespace d = lwpr_flat_detail;
  if (f.kernel == 1) {
    return var ? d::predict_fused_d<true, true>(f, o, xn, mean, var)
               : d::predict_fused_d<true, false>(f, o, xn, mean, var);
  }
  return var ? d::predict_fused_d<false, true>(f, o, xn, mean, var)
             : d::predict_fused_d<false, false>(f, o, xn, mean, var);
}

template <int I, int O, int R>
PI2RH_HD float lwpr_flat_predict_one(const LwprFlat<I, O, R>& f, int o, const float* xn,
                                     float* mean, float* var) {
#if defined(__CUDA_ARCH__)
  return lwpr_flat_predict_fused(f, o, xn, mean, var);
#else
  return lwpr_flat_predict_blocked(f, o, xn, mean, var);
#endif
}

// All outputs at a raw input x (n_in values): mean[n_out], var[n_out] or null. Where no RF is
// active var is kLwprFlatNoSupport (1e20): a rollout that samples sqrt(var) noise must clamp it or
// check support with lwpr_flat_predict_one, which returns the weight sum.
template <int I, int O, int R>
PI2RH_HD void lwpr_flat_predict(const LwprFlat<I, O, R>& f, const float* x, float* mean,
                                float* var) {
  float xn[I];
  lwpr_flat_normalize(f, x, xn);
  for (int o = 0; o < f.n_out; ++o) {
    lwpr_flat_predict_one(f, o, xn, mean + o, var ? var + o : nullptr);
  }
}

}  // namespace pi2rh
