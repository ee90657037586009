// Physical parameters of the Crazyflie 2.1 as the analytic model sees it. Defaults and sources:
// ../shared/reference/crazyflie-protocol.md §11 (firmware platform_defaults_cf2.h, Förster 2015).
#pragma once

#include <type_traits>

#include "core/hd.h"

namespace pi2rh {

struct QuadParams {
  float mass_kg = 0.029f;                // firmware CF_MASS (platform_defaults_cf2.h)
  float arm_length_m = 0.046f;           // firmware ARM_LENGTH, CoM to motor
  float max_thrust_per_motor_n = 0.12f;  // 2.1+ props (platform_defaults_cf2.h)
  float inertia_kg_m2[3] = {16.571710e-6f, 16.655602e-6f, 29.261652e-6f};  // Förster 2015 diag
  float gravity_m_s2 = 9.81f;
  float rate_gain_per_s = 25.0f;  // the paper's rate response r_dot = 25 (r_des - r)
  // Command limits the planner respects (clamped inside every rollout).
  float max_rate_rp_rad_s = 6.0f;   // roll/pitch rate command
  float max_rate_yaw_rad_s = 3.0f;  // yaw rate command
  float min_thrust_n = 0.0f;

  // Positive mass, gravity, rate gain and limits.
  bool valid() const {
    return mass_kg > 0.0f && gravity_m_s2 > 0.0f && rate_gain_per_s > 0.0f &&
           max_thrust_per_motor_n > 0.0f && max_rate_rp_rad_s > 0.0f && max_rate_yaw_rad_s > 0.0f &&
           min_thrust_n >= 0.0f;
  }
  PI2RH_HD float max_thrust_n() const { return 4.0f * max_thrust_per_motor_n; }
  PI2RH_HD float hover_thrust_n() const { return mass_kg * gravity_m_s2; }
};
static_assert(std::is_trivially_copyable_v<QuadParams>);

}  // namespace pi2rh
