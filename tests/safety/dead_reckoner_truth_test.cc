// The dead reckoner against the truth simulator, two models written apart: in angle mode, with the
// truth's rate loop at the model's bandwidth and its disturbances off, the reckoner must follow
// the vehicle through a brake and a counter-tilt. What is left on (motor lag, body-frame drag
// against the reckoner's isotropic drag) is what the reckoner approximates; what is off is what no
// station sees (the rate disturbance, gyro noise and bias: 0.27 m/s of vx after 2 s, seed 3) or
// costs little (the truth's slower 15 /s rate loop: up to 0.07 m/s mid-manoeuvre).
#include <algorithm>
#include <cmath>

#include <doctest/doctest.h>

#include "core/setpoint.h"
#include "safety/hover_controller.h"
#include "safety/vehicle_model.h"
#include "sim/truth_sim.h"

namespace pi2rh {
namespace {

TEST_CASE("the dead reckoner follows the truth simulator in angle mode") {
  const QuadParams p;
  TruthSimConfig c;
  c.rate_loop.disturbance_rad_s = 0.0;
  c.rate_loop.gyro_noise_rad_s = 0.0;
  c.rate_loop.gyro_bias_sigma_rad_s = 0.0;
  c.rate_loop.bandwidth_per_s = p.rate_gain_per_s;
  c.rate_loop.max_rate_rp_rad_s = p.max_rate_rp_rad_s;
  c.thrust_gain.sigma = 0.0;
  c.battery_sag.rate_per_s = 0.0;
  TruthSim truth;
  REQUIRE(truth.configure(c, p, Arena{}) == Status::kOk);
  State x0{};
  x0[kPz] = 1.0;
  x0[kVx] = 0.6;
  truth.reset(3, x0);
  const HoverGains hg;
  DeadReckoner reck;
  reck.configure(p, 6.0, hg.drag_linear_per_s, hg.drag_quadratic_per_m);
  reck.reset(x0);
  const double dt = 0.002, kp = 6.0;  // the firmware's angle-mode kp (crazyflie-protocol.md §5.4)
  double worst_v = 0.0, worst_vz = 0.0, worst_angle = 0.0;
  for (int k = 0; k < 1000; ++k) {
    const double t = k * dt;
    const double pitch_sp = t < 0.5 ? -0.4 : (t < 1.0 ? 0.2 : 0.0);
    const double roll_sp = t >= 0.2 && t < 0.6 ? 0.3 : 0.0;
    Setpoint sp;
    sp.mode = SetpointMode::kAttitude;
    sp.u[kCmdP] = static_cast<float>(roll_sp);
    sp.u[kCmdQ] = static_cast<float>(pitch_sp);
    sp.u[kThrust] =
        static_cast<float>(p.mass_kg * p.gravity_m_s2 / (std::cos(roll_sp) * std::cos(pitch_sp)));
    // The vehicle side: the firmware's angle loop on the true attitude, then the truth's rate loop.
    const State& xs = truth.state();
    Control u;
    u[kCmdP] = static_cast<float>(kp * (roll_sp - xs[kRoll]));
    u[kCmdQ] = static_cast<float>(kp * (pitch_sp - xs[kPitch]));
    u[kThrust] = sp.u[kThrust];
    truth.step(u, dt);
    reck.step(dt, sp, 1.0);
    const State& xt = truth.state();
    const State& xr = reck.state();
    worst_v = std::max({worst_v, std::abs(xt[kVx] - xr[kVx]), std::abs(xt[kVy] - xr[kVy])});
    worst_vz = std::max(worst_vz, std::abs(xt[kVz] - xr[kVz]));
    worst_angle =
        std::max({worst_angle, std::abs(xt[kRoll] - xr[kRoll]), std::abs(xt[kPitch] - xr[kPitch])});
  }
  // The manoeuvre swings vx from +0.6 to -1.1 m/s and back; the vehicle's own motion, not a
  // reckoner standing still, is what these bounds ask for.
  CHECK(truth.state()[kVx] < -0.1);
  CHECK(worst_angle < 0.004);
  CHECK(worst_v < 0.006);
  CHECK(worst_vz < 0.035);
}

}  // namespace
}  // namespace pi2rh
