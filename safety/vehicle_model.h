// What the commander knows about the vehicle beyond the estimate: a dead reckoner for the cycles
// without a usable estimate, and the thrust gain learned in flight.
//
// DeadReckoner: the analytic rigid body (models/rigid_body.h) driven by the setpoints the station
// sent, explicit Euler per commander step. kRate: body rates follow the command at the model's
// rate gain; kAttitude: the firmware's attitude P loop (kp 6, crazyflie-protocol.md §5.4) makes
// the roll and pitch rate commands from the angle errors, the yaw rate is the setpoint's, and the
// rates follow them as in kRate (fifth session: with the attitude first-order at 6 /s the
// reckoner ran ahead of the vehicle; real-time blind landings after a 3 s dropout 1 s into the
// short task, --seed 1-12: 10 landed against 8, lockstep paper task blinded 3 s at 5, 9,
// 13 s: 20 of 24 against 18); kStop: no thrust. Thrust is scaled by the learned gain. Drag as the
// hover controller models it: the optimizer's model leaves it out, but it decides how far a blind
// stop from 3 m/s runs (1.5 m/s^2 of the ~5 m/s^2 a blind hold brakes with; without it 3 more of 24
// lockstep flights blinded for 3 s crashed instead of landing). Open loop: it drifts with the
// model's error and the vehicle's unseen disturbances, which is why blind flight is short and ends
// in a landing.
//
// ThrustGainEstimator: the vertical force balance over the last few seconds, weighted least
// squares with exponential forgetting (time constant tau, counted in weighted seconds):
//   gain = sum lambda^k w_k (dv_z + g dt)_k / sum lambda^k w_k (T cos(roll) cos(pitch) / m dt)_k
// plus a prior of gain 1 worth p = prior_s e^(-W / prior_fade_s) seconds of hover, W the weighted
// seconds of data so far: it steadies the first few steps and is gone after a fraction of a
// second of hover. (Sixth session: forgotten like the data, the 0.2 s prior was still a quarter
// of the weight 1 s into the short task, after the 0.5 s start hold, and pulled a true 0.92
// towards 1: 0.948 learned at a dropout with every other effect off, 0.952 with all on; a blind
// descent at +3 % gain sinks 0.3 m/s^2 slower than the reckoner expects, and lands harder.)
// w = cos^4(tilt) / (1 + (v / 1 m/s)^2): the gain is wanted for hovering and blind descents, and
// fast tilted flight adds what the balance leaves out (body-z drag: 0.011 + 0.004 |v| N s/m in the
// truth simulator, ~10 % of the weight at 3 m/s and 0.5 rad).
// T is the motor output, not the command: the command through the first-order motor lag with
// separate up and down time constants (CrazyS: 12.5 / 25 ms, crazyflie-protocol.md §11). With the
// optimizer's thrust jumping every 20 ms, the faster rise makes the mean output exceed the mean
// command by a few per cent, which the raw command would have read as a higher gain (+3 % on the
// paper task, enough to sink a blind descent by 0.3 m/s^2).
// dv_z is the change of the estimated vertical velocity over a commander step and T the thrust
// commanded over it, so the velocity noise telescopes instead of adding up. The truth simulator's
// per-flight gain is N(1, 0.08) clipped to [0.6, 1.4] plus battery sag (sim/truth_sim.h); without
// this, 8 % of thrust error is 0.8 m/s^2, 2.4 m of height after 2.5 s of blind descent.
//
// Pure; every method is noexcept and allocation-free.
#pragma once

#include "core/setpoint.h"
#include "core/types.h"
#include "models/quad_params.h"

namespace pi2rh {

class DeadReckoner {
 public:
  // Drag as the hover controller's feed-forward models it (safety/hover_controller.h HoverGains):
  // a = -(drag_linear_per_s + drag_quadratic_per_m |v|) v, isotropic.
  void configure(const QuadParams& params, double onboard_attitude_gain_per_s,
                 double drag_linear_per_s = 0.0, double drag_quadratic_per_m = 0.0) noexcept {
    params_ = params;
    k_att_ = onboard_attitude_gain_per_s;
    drag_linear_ = drag_linear_per_s;
    drag_quadratic_ = drag_quadratic_per_m;
  }
  void reset(const State& x) noexcept { x_ = x; }
  // Advances by dt_s under the setpoint in effect over that interval.
  void step(double dt_s, const Setpoint& sp, double thrust_gain) noexcept;
  const State& state() const noexcept { return x_; }
  // The acceleration (world, m/s^2) the setpoint's thrust and the drag give at the current state.
  void acceleration(const Setpoint& sp, double thrust_gain, double out[3]) const noexcept;

 private:
  QuadParams params_;
  double k_att_ = 6.0;
  double drag_linear_ = 0.0, drag_quadratic_ = 0.0;
  State x_;
};

class ThrustGainEstimator {
 public:
  void configure(const QuadParams& params, double time_constant_s, double prior_s, double min_gain,
                 double max_gain, double motor_tau_up_s, double motor_tau_down_s) noexcept;
  void reset() noexcept;
  // One commander step of dt_s: the estimated vertical velocity changed by dvz_m_s while
  // thrust_n was commanded, at the estimated roll, pitch and speed.
  void update(double dt_s, double dvz_m_s, double thrust_n, double roll, double pitch,
              double speed_m_s) noexcept;
  double gain() const noexcept { return gain_; }

 private:
  double g_ = 9.81, m_ = 0.029;
  double tau_s_ = 2.0, prior_s_ = 0.2, min_ = 0.6, max_ = 1.4;
  double tau_up_s_ = 0.0125, tau_down_s_ = 0.025;
  double num_ = 0.0, den_ = 0.0;  // the data's sums, forgotten at tau_s_
  double weight_s_ = 0.0;         // W: weighted seconds of data since reset()
  double gain_ = 1.0;
  double motor_n_ = -1.0;  // modelled motor output (N); < 0: not started
};

}  // namespace pi2rh
