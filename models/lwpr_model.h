// The LWPR-learned quadrotor model of the paper (Williams, Rombokas & Daniel 2014, §4.2): three
// LWPR regressions predict the world-frame accelerations x'', y'', z'' from (phi, theta, psi, F)
// — the input set is configurable (adding velocities lets the model see drag) — while position,
// attitude kinematics and the body-rate response stay analytic (r_dot = 25 (r_des - r)).
// Propagated with explicit Euler like the analytic model. Host/device; satisfies DynamicsModel.
//
// kNoiseDim = 3: for sampled sub-rollouts (control/subrollout.h), noise (3 standard normals)
// perturbs each acceleration by its predicted standard deviation, sigma^2 the Eq. 1 mixture
// variance or the confidence bound squared (`variance`; models/lwpr_accel.h); null noise = mean
// prediction. Every path (step, step_tile, accel_tile, the CUDA kernels) evaluates the receptive
// fields with the expressions of models/lwpr_accel.h in the same order, so they agree bit for bit.
// The model refers to the flat export through a pointer, which must outlive it (on the GPU: a
// device pointer).
#pragma once

#include <cmath>
#include <type_traits>

#include "core/fast_math.h"
#include "core/hd.h"
#include "learning/lwpr_flat.h"
#include "models/lwpr_accel.h"
#include "models/dynamics.h"
#include "models/quad_params.h"
#include "models/rigid_body.h"

namespace pi2rh {

enum class LwprFeature : int { kRoll = 0, kPitch, kYaw, kThrust, kVx, kVy, kVz };
inline constexpr int kMaxLwprInputs = 7;

struct LwprInputSet {
  int n = 4;  // the paper's (phi, theta, psi, F)
  LwprFeature feature[kMaxLwprInputs] = {
      LwprFeature::kRoll, LwprFeature::kPitch, LwprFeature::kYaw, LwprFeature::kThrust,
      LwprFeature::kVx,   LwprFeature::kVy,    LwprFeature::kVz};
};
static_assert(std::is_trivially_copyable_v<LwprInputSet>);

// Feature values of state x and control u (F = commanded collective thrust, N).
PI2RH_HD void lwpr_features(const LwprInputSet& s, const float* x, const float* u, float* out) {
  for (int i = 0; i < s.n; ++i) {
    switch (s.feature[i]) {
      case LwprFeature::kRoll: out[i] = x[kRoll]; break;
      case LwprFeature::kPitch: out[i] = x[kPitch]; break;
      case LwprFeature::kYaw: out[i] = x[kYaw]; break;
      case LwprFeature::kThrust: out[i] = u[kThrust]; break;
      case LwprFeature::kVx: out[i] = x[kVx]; break;
      case LwprFeature::kVy: out[i] = x[kVy]; break;
      case LwprFeature::kVz: out[i] = x[kVz]; break;
    }
  }
}

// Flat capacities: 4 inputs for the paper's set, 8 for extended sets; 128 RFs per output.
using LwprFlatQuad4 = LwprFlat<4, 3, 128>;
using LwprFlatQuad8 = LwprFlat<8, 3, 128>;

template <class Flat>
struct LwprModelT {
  using FlatType = Flat;
  static constexpr int kNoiseDim = 3;
  QuadParams p;
  LwprInputSet inputs;
  const Flat* flat = nullptr;
  LwprVariance variance = LwprVariance::kMixture;  // sigma^2 of sampled steps

  PI2RH_HD const QuadParams& params() const { return p; }

  // Where no receptive field supports the input (sum of weights 0: outside the training data)
  // the analytic acceleration stands in, with this variance ((m/s^2)^2), rather than LWPR's
  // zero mean and 1e20 variance.
  static constexpr float kUnsupportedVariance = kLwprUnsupportedVariance;

  // True when no input is a velocity: the accelerations then depend on attitude and thrust only,
  // which the M sub-rollouts of a rollout share at every step (their controls are the rollout's
  // and the attitude kinematics do not see the accelerations), so one prediction per rollout step
  // serves all of them (the CPU sub-rollout tile path and the CUDA fast kernel use this).
  PI2RH_HD bool shared_prediction() const {
    for (int i = 0; i < inputs.n; ++i) {
      const LwprFeature f = inputs.feature[i];
      if (f == LwprFeature::kVx || f == LwprFeature::kVy || f == LwprFeature::kVz) return false;
    }
    return true;
  }

  // Normalized LWPR input at (x, u): Flat::kMaxIn values, unused ones 0; the values of
  // lwpr_features and lwpr_flat_normalize, in a loop of fixed trip count (GPU threads keep xn in
  // registers).
  PI2RH_HD void normalized_input(const float* x, const float* u, float* xn) const {
    constexpr int kF = Flat::kMaxIn < kMaxLwprInputs ? Flat::kMaxIn : kMaxLwprInputs;
    PI2RH_UNROLL
    for (int i = kF; i < Flat::kMaxIn; ++i) xn[i] = 0.0f;  // beyond any input set
    PI2RH_UNROLL
    for (int i = 0; i < kF; ++i) {
      float v = 0.f;
      if (i < inputs.n) {
        switch (inputs.feature[i]) {
          case LwprFeature::kRoll: v = x[kRoll]; break;
          case LwprFeature::kPitch: v = x[kPitch]; break;
          case LwprFeature::kYaw: v = x[kYaw]; break;
          case LwprFeature::kThrust: v = u[kThrust]; break;
          case LwprFeature::kVx: v = x[kVx]; break;
          case LwprFeature::kVy: v = x[kVy]; break;
          case LwprFeature::kVz: v = x[kVz]; break;
        }
      }
      xn[i] = i < flat->n_in ? v * flat->inv_norm_in[i] : 0.0f;
    }
  }

  // Mean (and, when var is not null, sigma^2 by `variance`) of the three accelerations at (x, u);
  // prior holds the analytic model's accelerations (the mean where no RF is active).
  PI2RH_HD void acceleration(const float* x, const float* u, const float prior[3], float mean[3],
                             float* var) const {
    float xn[Flat::kMaxIn];
    normalized_input(x, u, xn);
    for (int o = 0; o < 3; ++o) {
      if (var)
        lwpr_output<true>(*flat, o, xn, prior[o], variance, &mean[o], &var[o]);
      else
        lwpr_output<false>(*flat, o, xn, prior[o], variance, &mean[o], nullptr);
    }
  }

  PI2RH_HD void step(float x[kStateDim], const float u[kControlDim], float dt_s,
                     const float* noise) const noexcept {
    float xdot[kStateDim];
    rigid_body_derivative<float>(x, u, u[kThrust], p.mass_kg, p.gravity_m_s2, p.rate_gain_per_s,
                                 nullptr, xdot);
    const float prior[3] = {xdot[kVx], xdot[kVy], xdot[kVz]};
    float a[3], v[3];
    acceleration(x, u, prior, a, noise ? v : nullptr);
    if (noise) {
      for (int i = 0; i < 3; ++i) a[i] += sqrtf(v[i]) * noise[i];
    }
    xdot[kVx] = a[0];
    xdot[kVy] = a[1];
    xdot[kVz] = a[2];
    PI2RH_UNROLL
    for (int i = 0; i < kStateDim; ++i) x[i] += dt_s * xdot[i];
  }

  // Step a tile of W rollouts at once, mean prediction (the same function as step()
  // with null noise, to float rounding). Loops run over receptive fields outside and rollouts
  // inside, so the rollout loop vectorizes; the optimizer uses this when the model has it.
  // Bisquare kernels are not supported here (is_tile_capable() tells).
  bool is_tile_capable() const { return flat->kernel == 0; }

  // Also compiled for the device (W = 1 there): the CUDA backend steps the mean model with the
  // same arithmetic as the CPU tile path.
  template <int W>
  PI2RH_HD void step_tile(float (&x)[kStateDim][W], const float (&u)[kControlDim][W],
                          float dt_s) const noexcept {
    constexpr int I = Flat::kMaxIn;
    const Flat& f = *flat;
    alignas(64) float xdot[kStateDim][W];
    alignas(64) float xn[I][W];
    for (int j = 0; j < W; ++j) {
      float xs[kStateDim], us[kControlDim], xd[kStateDim];
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xs[i] = x[i][j];
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) us[c] = u[c][j];
      rigid_body_derivative<float>(xs, us, us[kThrust], p.mass_kg, p.gravity_m_s2,
                                   p.rate_gain_per_s, nullptr, xd);
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xdot[i][j] = xd[i];
    }
    // Features row by row (the feature choice is uniform across the tile).
    for (int i = 0; i < I; ++i) {
      const float scale = i < inputs.n ? f.inv_norm_in[i] : 0.f;
      const float* row = x[kRoll];
      if (i < inputs.n) {
        switch (inputs.feature[i]) {
          case LwprFeature::kRoll: row = x[kRoll]; break;
          case LwprFeature::kPitch: row = x[kPitch]; break;
          case LwprFeature::kYaw: row = x[kYaw]; break;
          case LwprFeature::kThrust: row = u[kThrust]; break;
          case LwprFeature::kVx: row = x[kVx]; break;
          case LwprFeature::kVy: row = x[kVy]; break;
          case LwprFeature::kVz: row = x[kVz]; break;
        }
      }
      for (int j = 0; j < W; ++j) xn[i][j] = row[j] * scale;
    }
    for (int o = 0; o < 3; ++o) {
      alignas(64) float sw[W] = {}, swy[W] = {};
      const int n = f.n_rf[o];
      const bool diag = f.diag_only != 0;
      for (int k = 0; k < n; ++k) {
        float cc[I], mean_x[I], slope[I], mdiag[I];
        for (int i = 0; i < I; ++i) {
          cc[i] = f.c[o][i][k];
          mean_x[i] = f.mean_x[o][i][k];
          slope[i] = f.slope[o][i][k];
          mdiag[i] = f.m[o][lwpr_flat_detail::tri_index<I>(i, i)][k];
        }
        const float beta0 = f.beta0[o][k];
        const float cutoff = f.cutoff;
        if (diag) {
          for (int j = 0; j < W; ++j) {
            float q = 0.f, y = beta0;
            PI2RH_UNROLL
            for (int i = 0; i < I; ++i) {
              const float z = mdiag[i] * (xn[i][j] - cc[i]);
              q += z * z;
              y += slope[i] * (xn[i][j] - mean_x[i]);
            }
            float w = fast_exp(-0.5f * q);
            w = w > cutoff ? w : 0.f;
            sw[j] += w;
            swy[j] += w * y;
          }
        } else {
          float m[Flat::kTri];
          for (int t = 0; t < Flat::kTri; ++t) m[t] = f.m[o][t][k];
          for (int j = 0; j < W; ++j) {
            float q = 0.f, y = beta0;
            PI2RH_UNROLL
            for (int i = 0; i < I; ++i) {
              float z = 0.f;
              PI2RH_UNROLL
              for (int l = i; l < I; ++l)
                z += m[lwpr_flat_detail::tri_index<I>(i, l)] * (xn[l][j] - cc[l]);
              q += z * z;
              y += slope[i] * (xn[i][j] - mean_x[i]);
            }
            float w = fast_exp(-0.5f * q);
            w = w > cutoff ? w : 0.f;
            sw[j] += w;
            swy[j] += w * y;
          }
        }
      }
      const float norm_out = f.norm_out[o];
      for (int j = 0; j < W; ++j) {
        xdot[kVx + o][j] = sw[j] > 0.f ? swy[j] / sw[j] * norm_out : xdot[kVx + o][j];
      }
    }
    for (int i = 0; i < kStateDim; ++i) {
      for (int j = 0; j < W; ++j) x[i][j] += dt_s * xdot[i][j];
    }
  }
  // The tile form of acceleration() for sampled sub-rollouts (host; Gaussian kernels, as
  // step_tile): xdot = the rigid-body derivative of each lane with the learned mean accelerations,
  // var[o][j] = sigma^2 by `variance`. Receptive fields outside, lanes inside (vectorizes); each
  // lane's arithmetic is lwpr_add_rf's, so the values equal acceleration()'s bit for bit.
  template <int W>
  void accel_tile(const float (&x)[kStateDim][W], const float (&u)[kControlDim][W],
                  float (&xdot)[kStateDim][W], float (&var)[3][W]) const noexcept {
    constexpr int I = Flat::kMaxIn;
    const Flat& f = *flat;
    for (int j = 0; j < W; ++j) {
      float xs[kStateDim], us[kControlDim], xd[kStateDim];
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xs[i] = x[i][j];
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) us[c] = u[c][j];
      rigid_body_derivative<float>(xs, us, us[kThrust], p.mass_kg, p.gravity_m_s2,
                                   p.rate_gain_per_s, nullptr, xd);
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xdot[i][j] = xd[i];
    }
    alignas(64) float xn[I][W];
    for (int j = 0; j < W; ++j) {
      float xs[kStateDim], us[kControlDim], xl[I];
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xs[i] = x[i][j];
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) us[c] = u[c][j];
      normalized_input(xs, us, xl);
      for (int i = 0; i < I; ++i) xn[i][j] = xl[i];
    }
    const bool diag = f.diag_only != 0;
    for (int o = 0; o < 3; ++o) {
      alignas(64) float sw[W] = {}, swy[W] = {}, swd[W] = {}, swdd[W] = {}, swv[W] = {};
      alignas(64) float shift[W];
      const float norm_out = f.norm_out[o];
      for (int j = 0; j < W; ++j) shift[j] = xdot[kVx + o][j] / norm_out;
      const int n = f.n_rf[o];
      for (int k = 0; k < n; ++k) {
        float cc[I], mean_x[I], slope[I], m[Flat::kTri], tt[Flat::kTri];
        for (int i = 0; i < I; ++i) {
          cc[i] = f.c[o][i][k];
          mean_x[i] = f.mean_x[o][i][k];
          slope[i] = f.slope[o][i][k];
        }
        for (int t = 0; t < Flat::kTri; ++t) {
          m[t] = f.m[o][t][k];
          tt[t] = f.t[o][t][k];
        }
        const float beta0 = f.beta0[o][k], noise = f.noise[o][k], cutoff = f.cutoff;
        for (int j = 0; j < W; ++j) {
          float q = 0.f, y = beta0, xr[I];
          PI2RH_UNROLL
          for (int i = 0; i < I; ++i) {
            if (diag) {
              const float z = m[lwpr_flat_detail::tri_index<I>(i, i)] * (xn[i][j] - cc[i]);
              q += z * z;
            } else {
              float z = 0.f;
              PI2RH_UNROLL
              for (int l = i; l < I; ++l)
                z += m[lwpr_flat_detail::tri_index<I>(i, l)] * (xn[l][j] - cc[l]);
              q += z * z;
            }
            xr[i] = xn[i][j] - mean_x[i];
            y += slope[i] * xr[i];
          }
          float w = fast_exp(-0.5f * q);
          w = w > cutoff ? w : 0.f;
          float qv = 0.f;
          PI2RH_UNROLL
          for (int i = 0; i < I; ++i) {
            float z = 0.f;
            PI2RH_UNROLL
            for (int l = i; l < I; ++l) z += tt[lwpr_flat_detail::tri_index<I>(i, l)] * xr[l];
            qv += z * z;
          }
          const float v = noise * (1.0f + w * qv);
          const float d = y - shift[j];
          sw[j] += w;
          swy[j] += w * y;
          swd[j] += w * d;
          swdd[j] += w * d * d;
          swv[j] += w * v;
        }
      }
      for (int j = 0; j < W; ++j) {
        LwprSums sums;
        sums.sw = sw[j];
        sums.swy = swy[j];
        sums.swd = swd[j];
        sums.swdd = swdd[j];
        sums.swv = swv[j];
        const float prior = xdot[kVx + o][j];
        lwpr_finish<true>(sums, norm_out, prior, variance, &xdot[kVx + o][j], &var[o][j]);
      }
    }
  }
};

using LwprModel4 = LwprModelT<LwprFlatQuad4>;
using LwprModel8 = LwprModelT<LwprFlatQuad8>;
static_assert(DynamicsModel<LwprModel4>);
static_assert(DynamicsModel<LwprModel8>);

}  // namespace pi2rh
