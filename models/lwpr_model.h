// The LWPR-learned quadrotor model of the paper (Williams, Rombokas & Daniel 2014, §4.2): three
// LWPR regressions predict the world-frame accelerations x'', y'', z'' from (phi, theta, psi, F)
// — the input set is configurable (adding velocities lets the model see drag) — while position,
// attitude kinematics and the body-rate response stay analytic (r_dot = 25 (r_des - r)).
// Propagated with explicit Euler like the analytic model. Host/device; satisfies DynamicsModel.
//
// kNoiseDim = 3: for sampled sub-rollouts, noise (3 standard normals) perturbs each acceleration
// by its predicted standard deviation (the paper's Eq. 1 variance); null noise = mean prediction.
// The model refers to the flat export through a pointer, which must outlive it (on the GPU: a
// device pointer).
#pragma once

#include <cmath>
#include <type_traits>

#include "core/hd.h"
#include "learning/lwpr_flat.h"
#include "models/dynamics.h"
#include "models/quad_params.h"
#include "models/rigid_body.h"

namespace pi2rh {

enum class LwprFeature : int { kRoll = 0, kPitch, kYaw, kThrust, kVx, kVy, kVz };
inline constexpr int kMaxLwprInputs = 7;

struct LwprInputSet {
  int n = 4;  // the paper's (phi, theta, psi, F)
  LwprFeature feature[kMaxLwprInputs] = {LwprFeature::kRoll, LwprFeature::kPitch, LwprFeature::kYaw,
                                         LwprFeature::kThrust, LwprFeature::kVx, LwprFeature::kVy,
                                         LwprFeature::kVz};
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
  static constexpr int kNoiseDim = 3;
  QuadParams p;
  LwprInputSet inputs;
  const Flat* flat = nullptr;

  PI2RH_HD const QuadParams& params() const { return p; }

  // Where no receptive field supports the input (sum of weights 0: outside the training data)
  // the analytic acceleration stands in, with this variance ((m/s^2)^2), rather than LWPR's
  // zero mean and 1e20 variance.
  static constexpr float kUnsupportedVariance = 4.0f;

  // Mean (and, when var is not null, variance) of the three accelerations at (x, u); prior holds
  // the analytic model's accelerations.
  PI2RH_HD void acceleration(const float* x, const float* u, const float prior[3], float mean[3],
                             float* var) const {
    float in[Flat::kMaxIn] = {};
    lwpr_features(inputs, x, u, in);
    float xn[Flat::kMaxIn];
    lwpr_flat_normalize(*flat, in, xn);
    for (int o = 0; o < 3; ++o) {
      float v = 0.f;
      const float sum_w = lwpr_flat_predict_one(*flat, o, xn, &mean[o], var ? &v : nullptr);
      const bool supported = sum_w > 0.f;
      mean[o] = supported ? mean[o] : prior[o];
      if (var) var[o] = supported ? v : kUnsupportedVariance;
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
      for (int i = 0; i < 3; ++i) a[i] += sqrtf(v[i] > 0.f ? v[i] : 0.f) * noise[i];
    }
    xdot[kVx] = a[0];
    xdot[kVy] = a[1];
    xdot[kVz] = a[2];
    PI2RH_UNROLL
    for (int i = 0; i < kStateDim; ++i) x[i] += dt_s * xdot[i];
  }
};

using LwprModel4 = LwprModelT<LwprFlatQuad4>;
using LwprModel8 = LwprModelT<LwprFlatQuad8>;
static_assert(DynamicsModel<LwprModel4>);
static_assert(DynamicsModel<LwprModel8>);

}  // namespace pi2rh
