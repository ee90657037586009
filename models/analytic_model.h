// The paper's analytic quadrotor model (Williams, Rombokas & Daniel 2014, §4): first-order
// body-rate response r_dot = 25 (r_des - r), Euler-angle kinematics, m a = R e3 F - m g e3,
// propagated with explicit Euler. Host/device; satisfies DynamicsModel (models/dynamics.h).
#pragma once

#include "core/hd.h"
#include "models/dynamics.h"
#include "models/quad_params.h"
#include "models/rigid_body.h"

namespace pi2rh {

struct AnalyticModel {
  static constexpr int kNoiseDim = 0;
  QuadParams p;

  PI2RH_HD const QuadParams& params() const { return p; }

  PI2RH_HD void derivative(const float x[kStateDim], const float u[kControlDim],
                           float xdot[kStateDim]) const {
    rigid_body_derivative<float>(x, u, u[kThrust], p.mass_kg, p.gravity_m_s2, p.rate_gain_per_s,
                                 nullptr, xdot);
  }

  PI2RH_HD void step(float x[kStateDim], const float u[kControlDim], float dt_s,
                     const float* /*noise*/) const noexcept {
    float xdot[kStateDim];
    derivative(x, u, xdot);
    PI2RH_UNROLL
    for (int i = 0; i < kStateDim; ++i) x[i] += dt_s * xdot[i];
  }
};
static_assert(DynamicsModel<AnalyticModel>);

}  // namespace pi2rh
