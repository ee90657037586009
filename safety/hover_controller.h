// The hover controller: cascaded position -> attitude -> rate control, producing the same
// rate + thrust commands the optimizer does (and, for the vehicle's angle mode, the attitude
// setpoint of the middle stage). Used for hover-hold, take-off and landing.
//
//   position   a = a_ref + drag(v_ref) + kp (p_ref - p) + kd (v_ref - v); |a_xy| <= max_accel_xy,
//              a_z in [-max_accel_down, max_accel_up]
//   attitude   thrust vector f = a + g e3, tilt limited to max_tilt; with the reference yaw psi_d,
//              pitch_d = atan2(f_x', f_z), roll_d = atan2(-f_y', |(f_x', f_z)|), f' = Rz(-psi_d) f
//              (models/rigid_body.h: body z = (c psi s th c phi + s psi s phi, ..., c th c phi));
//              thrust T = m (f . b_z) / g_hat, b_z the current body z axis, g_hat the thrust gain
//   rate       Euler-angle rates k_att (angle_d - angle) (yaw: k_yaw) plus the reference's jerk
//              feed-forward (d pitch_d / dt = j_x' / f_z, d roll_d / dt = -j_y' / f_z: the tilt
//              rate that turns the acceleration as the reference does; without it the attitude
//              loop's ~0.17 s lag leaves ~3 m/s^2 behind a 20 m/s^3 turn), turned into body
//              rates by the inverse Z-Y-X kinematics; rates and thrust clamped to the vehicle
//              limits
//
// Tuning (tests/safety/hover_closed_loop_test.cc and the lockstep stall test, on the realistic
// truth simulator): the truth's rate loop is 15 /s (sim/truth_sim.h), so the attitude loop
// theta'' = 15 (k_att e - theta') has omega_n = sqrt(15 k_att) = 12 rad/s and zeta 0.61 at
// k_att = 10; the position loop at kp = 12, kd = 6 (omega_n 3.5 rad/s, zeta 0.87) stays a factor
// ~3.5 below it. Softer gains (kp 9, kd 5, k_att 8) left holds engaged at 4 m/s 0.14 m off their
// braking path; these, with the jerk feed-forward, 0.07 m.
//
// Pure: compute() is const, noexcept and allocation-free.
#pragma once

#include <string>

#include "core/status.h"
#include "core/types.h"
#include "models/quad_params.h"

namespace pi2rh {

struct HoverGains {
  double pos_kp_per_s2 = 12.0;
  double vel_kd_per_s = 6.0;
  double max_accel_xy_m_s2 = 8.0;    // tilt ~39 deg at 1 g vertical
  double max_accel_up_m_s2 = 5.0;    // 0.48 N lifts 29 g at 6.7 m/s^2 above 1 g (§11)
  double max_accel_down_m_s2 = 5.0;  // half a g of free fall
  double max_tilt_rad = 0.7;
  double attitude_gain_per_s = 10.0;
  double yaw_gain_per_s = 3.0;
  // Drag feed-forward on the reference velocity, a_drag = -(linear + quadratic |v|) v per unit
  // mass: the truth simulator's body drag (sim/truth_sim.h: 0.0086 N s/m and 0.002 N s^2/m^2 in x
  // and y, CrazySim rotorDrag, crazyflie-protocol.md §11) over the 29 g mass. At 3 m/s that is
  // 1.5 m/s^2, which a braking reference would otherwise meet as a 0.15 m tracking error.
  double drag_linear_per_s = 0.30;
  double drag_quadratic_per_m = 0.069;
  std::string validate() const;
};

// Where the controller should be: position, velocity, acceleration and jerk (world, m, m/s,
// m/s^2, m/s^3) and the yaw to hold (rad).
struct HoverReference {
  double p[3] = {};
  double v[3] = {};
  double a[3] = {};
  double j[3] = {};  // jerk, m/s^3 (feed-forward only)
  double yaw = 0.0;
};

struct HoverCommand {
  Control rates;     // body rates p, q, r (rad/s) + thrust (N): a kRate setpoint
  Control attitude;  // roll, pitch (rad), yaw rate (rad/s) + thrust (N): a kAttitude setpoint
  double accel_m_s2[3] = {};  // the position stage's output after its limits
};

class HoverController {
 public:
  Status configure(const HoverGains& gains, const QuadParams& params);
  // x: the state to act on (estimate or dead reckoning); thrust_gain: actual / commanded thrust.
  void compute(const State& x, const HoverReference& ref, double thrust_gain,
               HoverCommand* out) const noexcept;
  const HoverGains& gains() const noexcept { return g_; }

 private:
  HoverGains g_;
  QuadParams params_;
};

}  // namespace pi2rh
