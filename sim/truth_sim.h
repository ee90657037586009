// The truth simulator: the "real vehicle" of every simulated flight. Double precision, classic RK4
// with substeps of at most max_substep_s, zero-order hold of the command over each step().
//
// It integrates the same rigid body as the analytic model (models/rigid_body.h) plus what a real
// Crazyflie has and the model lacks, each effect set by its own values:
//   motor lag        first-order thrust response, separate up/down time constants
//   thrust gain      per-flight gain error drawn from the seed, times a battery-sag factor of time
//   drag             linear + quadratic, BODY frame: f_b = -(k1 + k2 |v_b|) .* v_b, v_b = R^T v
//                    (velocity relative to still air; wind enters as a force)
//   rate loop        onboard rate controller: its own bandwidth, command saturation, angular-
//                    acceleration limit, gyro noise and bias, coloured rate disturbance
//   thrust limit     the collective command is clamped to [min, max] before the gain
//   wind             world-frame force: constant mean + Ornstein-Uhlenbeck gusts (off by default)
//   gust             one world-frame force pulse at a set time (fault injection; off by default)
//   mass             a true mass different from QuadParams::mass_kg (off by default)
// TruthSimConfig{} is the "realistic" vehicle (wind and a different true mass are off by default);
// TruthSimConfig::ideal() sets every effect to its neutral value, and then the simulator integrates
// exactly the analytic model's equations (with RK4).
//
// Pure: no clocks, threads or I/O. step() is noexcept, bounded and allocation-free; the same seed
// and command sequence give bit-identical states.
#pragma once

#include <cstdint>
#include <string>

#include "core/arena.h"
#include "core/status.h"
#include "core/types.h"
#include "models/quad_params.h"
#include "sim/sim_random.h"

namespace pi2rh {

// Every value below acts on its own: there are no enable switches. An effect is off when its
// values are neutral (a zero std, rate or coefficient; an infinite limit; 0 for "the model's
// value" where noted), which is what ideal() sets. So a value given on top of ideal() takes effect.

// First-order thrust response with separate up/down time constants; both 0: no lag (the thrust
// follows the command at once). CrazyS Crazyflie rotor time constants, crazyflie-protocol.md §11
// (applied here to thrust).
struct TruthMotorLag {
  double tau_up_s = 0.0125;
  double tau_down_s = 0.025;
};

// Per-flight thrust-gain error g0 ~ N(1, sigma), clipped to [min_gain, max_gain]: calibration,
// propeller and mass uncertainty in one number. sigma 0: g0 = 1. Assumed value; no public
// identification at hand.
struct TruthThrustGain {
  double sigma = 0.08;
  double min_gain = 0.6;
  double max_gain = 1.4;
};

enum class SagShape : int { kLinear = 0, kExponential };

// Battery sag s(t), multiplying the thrust gain (t = time since reset). Both shapes start at 1
// with slope -rate_per_s and never go below floor:
//   kLinear:      s = max(1 - rate_per_s t, floor)
//   kExponential: s = floor + (1 - floor) exp(-rate_per_s t / (1 - floor))
// rate_per_s 0 (or floor 1): no sag. The firmware's battery compensation is only "approximately
// linear" (crazyflie-protocol.md §5.4); the defaults (-0.2 %/s, i.e. -6 % after 30 s) are assumed.
struct TruthBatterySag {
  SagShape shape = SagShape::kLinear;
  double rate_per_s = 0.002;
  double floor = 0.85;
};

// Body-frame drag, per body axis x, y, z; all 0: no drag. Linear default: CrazySim rotorDrag
// 9.1785e-7 N s/(m rad) times the hover rotor speed sum (4 x 2355 rad/s, from k_F = 1.28192e-8
// and 29 g), both crazyflie-protocol.md §11; z and the quadratic terms (0.5 rho Cd A, Cd ~ 1 on the
// frame's side and top areas) are estimates.
struct TruthDrag {
  double linear_n_s_m[3] = {0.0086, 0.0086, 0.011};
  double quadratic_n_s2_m2[3] = {0.002, 0.002, 0.004};
};

// Onboard rate loop, per body axis:
//   r_dot = clamp(bandwidth (sat(r_cmd) + d - (r + bias + noise)), +-max_accel)
// noise is white, drawn once per substep (so its effect scales with sqrt(max_substep_s)); bias is
// drawn once per flight; d is a coloured disturbance (OU): the slowly varying torques the
// firmware's rate PID leaves partly uncorrected (centre-of-mass offset, propeller imbalance,
// airflow). A 1 mm CoM offset alone is 17 rad/s^2, ~1 rad/s of P-only rate error at 15 /s, which
// the PID's integral (ki/kp = 2 /s, crazyflie-protocol.md §5.4) removes over ~0.5 s.
// bandwidth_per_s 0: the loop runs at QuadParams::rate_gain_per_s (the model's 25 /s). Limits
// +infinity: none. Stds 0: none. Bandwidth, saturation, noise and disturbance are assumed values.
// Acceleration limits: the torque left from the 0.12 N per-motor limit at hover, on the 0.0325 m
// roll/pitch arm and the 0.007 m thrust-to-torque ratio, over the Förster inertia
// (crazyflie-protocol.md §11): about 380 and 45 rad/s^2.
struct TruthRateLoop {
  double bandwidth_per_s = 15.0;
  double max_rate_rp_rad_s = 5.0;  // command saturation
  double max_rate_yaw_rad_s = 2.5;
  double max_accel_rp_rad_s2 = 380.0;
  double max_accel_yaw_rad_s2 = 45.0;
  double gyro_noise_rad_s = 0.05;            // white, drawn once per substep
  double gyro_bias_sigma_rad_s = 0.02;       // per axis, drawn once per flight
  double disturbance_rad_s = 0.25;           // stationary std of d, per axis
  double disturbance_time_constant_s = 0.5;  // correlation time of d
};

// Collective thrust limit: the command is clamped to [min_thrust_n, max_thrust_n] and then scaled
// by the thrust gain, so a weak battery also lowers the reachable thrust. 4 x 0.12 N
// (crazyflie-protocol.md §5.4, 2.1+ propellers); propellers only push (0). -inf / +inf: no clamp.
struct TruthThrustLimit {
  double min_thrust_n = 0.0;
  double max_thrust_n = 0.48;
};

// World-frame wind force: mean_force_n + OU gusts with stationary std gust_sigma_n per axis and
// correlation time gust_time_constant_s, sampled exactly once per substep. All 0 (the default): no
// wind.
struct TruthWind {
  double mean_force_n[3] = {0.0, 0.0, 0.0};
  double gust_sigma_n = 0.0;
  double gust_time_constant_s = 0.5;
};

// A force pulse (world frame, N) over [start_s, start_s + duration_s) of simulated time, on top
// of the wind: a gust that shoves the vehicle, e.g. out of the geofence (fault injection). Applied
// per substep (from the substep's start time). duration_s 0 (the default): none.
struct TruthGust {
  double start_s = 0.0;
  double duration_s = 0.0;
  double force_n[3] = {0.0, 0.0, 0.0};
};

// The true mass; 0 (the default): QuadParams::mass_kg, the model's. A CF 2.1 with markers is ~32 g.
struct TruthMass {
  double mass_kg = 0.0;
};

struct TruthSimConfig {
  double max_substep_s = 0.001;  // RK4 substep bound
  TruthMotorLag motor_lag;
  TruthThrustGain thrust_gain;
  TruthBatterySag battery_sag;
  TruthDrag drag;
  TruthRateLoop rate_loop;
  TruthThrustLimit thrust_limit;
  TruthWind wind;
  TruthGust gust;
  TruthMass mass;

  // Every effect off (neutral values): the simulator then follows the analytic model's equations.
  static TruthSimConfig ideal();
  // Empty when every value is within its physical range (the ranges and their reasons are in
  // truth_sim.cc), else a message naming the first offending field, e.g. "thrust_gain.sigma".
  std::string validate() const;
};

struct ContactEvent {
  Contact kind = Contact::kNone;
  double time_s = 0.0;        // sim time of the substep that ended in contact
  double position_m[3] = {};  // where the vehicle stopped
  double impact_velocity_m_s[3] =
      {};  // its velocity at contact (a landing is a slow floor contact)
};

class TruthSim {
 public:
  // Validates the config; kInvalidArgument when it (or the params) is unusable.
  Status configure(const TruthSimConfig& config, const QuadParams& params, const Arena& arena);

  // Time 0, the given state, per-flight draws (thrust gain, gyro bias, initial gust and rate
  // disturbance) from the seed. The motor output starts at true mass x g, so a hover start does not
  // dip. An initial state already in contact is reported at time 0. Does nothing before a
  // successful configure().
  void reset(std::uint64_t seed, const State& initial);

  // Advances by dt_s > 0 under cmd (held). Once in contact the vehicle stays where it stopped, with
  // zero velocity and rates, and only time advances. A command with any non-finite entry is
  // ignored as a whole and counted: the last valid command stays in effect (as the firmware keeps
  // its last setpoint, crazyflie-protocol.md §5.5), and before the first valid one that is zero
  // rates at the true mass's hover thrust (what reset() assumes). Does nothing before configure()
  // and reset(), or for dt_s <= 0.
  void step(const Control& cmd, double dt_s) noexcept;

  const State& state() const { return x_; }
  double time_s() const { return t_s_; }
  Contact contact() const { return contact_.kind; }
  const ContactEvent& contact_event() const { return contact_; }

  // For logging.
  double thrust_gain() const;                             // effective gain now (draw x sag)
  double thrust_gain_draw() const { return gain0_; }      // per-flight factor
  double actual_thrust_n() const { return thrust_n_; }    // motor output now
  const double* wind_force_n() const { return wind_n_; }  // world frame, 0 when wind is off
  const double* gyro_bias_rad_s() const { return bias_; }
  const double* rate_disturbance_rad_s() const { return dist_; }
  double true_mass_kg() const { return mass_kg_; }
  // step() calls since reset() whose command had a NaN or infinite entry.
  std::uint64_t nonfinite_commands() const { return nonfinite_commands_; }
  const TruthSimConfig& config() const { return cfg_; }

 private:
  static constexpr int kN = kStateDim + 1;  // rigid body + actual thrust

  struct Held {  // inputs held over one substep
    double rate_cmd[3];
    double thrust_cmd_n;
    double wind_n[3];
  };

  double sag(double t_s) const;
  void derivative(double t_s, const double y[kN], const Held& in, double dy[kN]) const;
  void check_contact() noexcept;

  TruthSimConfig cfg_;
  QuadParams params_;
  Arena arena_;
  bool configured_ = false;
  bool reset_done_ = false;
  double mass_kg_ = 0.0;
  double rate_gain_ = 0.0;
  bool lag_on_ = false;
  bool drag_on_ = false;

  State x_;
  double thrust_n_ = 0.0;
  double t_s_ = 0.0;
  double last_cmd_[kControlDim] = {};  // the last finite command, as applied
  std::uint64_t nonfinite_commands_ = 0;
  double gain0_ = 1.0;
  double bias_[3] = {};
  double wind_n_[3] = {};
  double dist_[3] = {};
  ContactEvent contact_;
  SimRng rng_gyro_;
  SimRng rng_wind_;
  SimRng rng_dist_;
};

}  // namespace pi2rh
