// The paper's running state cost (Williams, Rombokas & Daniel 2014, §5; DESIGN.md):
//   q = (x-Wx)^2 + (y-Wy)^2 + 10 (z-Wz)^2 + 1/5 (phi^2+theta^2+psi^2) + 1/10 |v|^2
//       + 100 sum_i exp(-10 (dx_i^2 + dy_i^2)) + 10 C
// with W the active waypoint, (dx_i, dy_i) the offset to obstacle i's axis and C the crash
// indicator, computed from the same Arena geometry the truth simulator collides with. C is sticky
// within a rollout: once a rollout touches anything it pays w_crash on every later step.
// Terminal cost 0. Host/device, float, no allocation.
#pragma once

#include <cmath>
#include <type_traits>

#include "core/arena.h"
#include "core/fast_math.h"
#include "core/hd.h"
#include "core/types.h"

namespace pi2rh {

struct CostParams {
  float w_xy = 1.0f;                 // per m^2, horizontal distance to the waypoint
  float w_z = 10.0f;                 // per m^2, height error
  float w_attitude = 0.2f;           // per rad^2, phi^2 + theta^2 + psi^2
  float w_velocity = 0.1f;           // per (m/s)^2
  float w_obstacle = 100.0f;         // peak of each obstacle's Gaussian bump
  float obstacle_sharpness = 10.0f;  // per m^2, exp(-k (dx^2 + dy^2))
  float w_crash = 10.0f;             // per step once crashed
  // Factor of PI^2's control-cost term, taken on the nominal control's deviation from hover:
  // per rollout step, scale * lambda * sum_c (u_c - u_hover,c) eps_c / sigma_c^2 with
  // u_hover = (0, 0, 0 rad/s, hover thrust N) and sigma the exploration noise std (channels with
  // sigma 0 add nothing); zero at a hover nominal for any eps (control/sampling_optimizer.h).
  // The paper drops the term (0).
  float control_cost_scale = 0.0f;
};
static_assert(std::is_trivially_copyable_v<CostParams>);

// The obstacle term alone (used for contour plots and tests).
// Loops run to the fixed kMaxObstacles with inactive slots masked out, so the loop unrolls and the
// rollout loop around it vectorizes. kActiveOnly (GPU threads, which do not vectorize) loops over
// the active slots only: the same value bit for bit, since a masked slot adds exactly 0 * e = 0 to
// a sum of non-negative terms.
template <bool kActiveOnly = false>
PI2RH_HD float obstacle_cost(const CostParams& c, const Arena& a, float x, float y) {
  float s = 0.0f;
  if constexpr (kActiveOnly) {
    for (int i = 0; i < a.n_obstacles; ++i) {
      const float dx = x - a.obs_x_m[i];
      const float dy = y - a.obs_y_m[i];
      s += fast_exp(-c.obstacle_sharpness * (dx * dx + dy * dy));
    }
  } else {
    PI2RH_UNROLL
    for (int i = 0; i < kMaxObstacles; ++i) {
      const float dx = x - a.obs_x_m[i];
      const float dy = y - a.obs_y_m[i];
      const float on = i < a.n_obstacles ? 1.0f : 0.0f;
      s += on * fast_exp(-c.obstacle_sharpness * (dx * dx + dy * dy));
    }
  }
  return c.w_obstacle * s;
}

// The running cost of state x without the crash term.
template <bool kActiveOnly = false>
PI2RH_HD float state_cost_base(const CostParams& c, const Arena& a, const float* x,
                               const float* goal) {
  const float ex = x[kPx] - goal[0];
  const float ey = x[kPy] - goal[1];
  const float ez = x[kPz] - goal[2];
  float q = c.w_xy * (ex * ex + ey * ey) + c.w_z * ez * ez;
  q += c.w_attitude * (x[kRoll] * x[kRoll] + x[kPitch] * x[kPitch] + x[kYaw] * x[kYaw]);
  q += c.w_velocity * (x[kVx] * x[kVx] + x[kVy] * x[kVy] + x[kVz] * x[kVz]);
  q += obstacle_cost<kActiveOnly>(c, a, x[kPx], x[kPy]);
  return q;
}

// The running cost once the sticky crash flag is known: base + w_crash while crashed.
PI2RH_HD float with_crash(const CostParams& c, float base, int crashed) {
  return base + (crashed ? c.w_crash : 0.0f);
}

// Running cost of state x (kStateDim floats) with goal (x, y, z). *crashed is the rollout's sticky
// crash flag: read and updated here.
PI2RH_HD float state_cost(const CostParams& c, const Arena& a, const float* x, const float* goal,
                          int* crashed) {
  const float q = state_cost_base(c, a, x, goal);
  *crashed |= static_cast<int>(arena_hit(a, x[kPx], x[kPy], x[kPz]));
  return with_crash(c, q, *crashed);
}

}  // namespace pi2rh
