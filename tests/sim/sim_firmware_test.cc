// The simulated firmware (sim/sim_firmware.h): pass-through, the angle-mode attitude loop by
// hand, and the 500 ms / 2000 ms watchdogs of crazyflie-protocol.md §5.5 at their boundaries.
#include "sim/sim_firmware.h"

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

constexpr TimeNs kMs = kNsPerMs;

Setpoint rate(float p, float q, float r, float f) {
  Setpoint s;
  s.mode = SetpointMode::kRate;
  s.u[kCmdP] = p;
  s.u[kCmdQ] = q;
  s.u[kCmdR] = r;
  s.u[kThrust] = f;
  return s;
}

SimFirmware make(double bias_sigma = 0.0) {
  SimFirmwareConfig c;
  c.attitude_bias_sigma_rad = bias_sigma;
  SimFirmware fw;
  REQUIRE(fw.configure(c) == Status::kOk);
  fw.reset(1, 0, rate(0, 0, 0, 0.3f));
  return fw;
}

TEST_CASE("rate setpoints pass through") {
  SimFirmware fw = make();
  fw.on_setpoint(10 * kMs, rate(1.0f, -2.0f, 0.5f, 0.31f));
  const Control u = fw.rate_command(12 * kMs, State{});
  CHECK(u[kCmdP] == 1.0f);
  CHECK(u[kCmdQ] == -2.0f);
  CHECK(u[kCmdR] == 0.5f);
  CHECK(u[kThrust] == 0.31f);
  CHECK(fw.state() == FirmwareState::kNormal);
}

TEST_CASE("angle mode: p = kp (roll_sp - roll), q = kp (pitch_sp - pitch), yaw rate passed") {
  SimFirmware fw = make();
  Setpoint a;
  a.mode = SetpointMode::kAttitude;
  a.u[kCmdP] = 0.1f;
  a.u[kCmdQ] = -0.2f;
  a.u[kCmdR] = 0.3f;
  a.u[kThrust] = 0.29f;
  fw.on_setpoint(0, a);
  State x;
  x[kRoll] = 0.05;
  x[kPitch] = 0.1;
  const Control u = fw.rate_command(kMs, x);
  CHECK(u[kCmdP] == doctest::Approx(6.0 * (0.1 - 0.05)).epsilon(1e-6));
  CHECK(u[kCmdQ] == doctest::Approx(6.0 * (-0.2 - 0.1)).epsilon(1e-6));
  CHECK(u[kCmdR] == 0.3f);
  CHECK(u[kThrust] == 0.29f);
  // With an onboard attitude bias the loop levels the biased estimate, not the truth.
  SimFirmware biased = make(0.01);
  biased.on_setpoint(0, a);
  const double* b = biased.attitude_bias_rad();
  CHECK(b[0] != 0.0);
  const Control ub = biased.rate_command(kMs, x);
  CHECK(ub[kCmdP] == doctest::Approx(6.0 * (0.1 - 0.05 - b[0])).epsilon(1e-6));
}

TEST_CASE("watchdogs: level-out after 500 ms, a fresh setpoint recovers, lock after 2 s") {
  SimFirmware fw = make();
  fw.on_setpoint(0, rate(2.0f, 0, 0, 0.33f));
  State tilted;
  tilted[kRoll] = 0.2;
  // At exactly 500 ms the setpoint is still in force ("older than" 500 ms levels out).
  CHECK(fw.rate_command(500 * kMs, tilted)[kCmdP] == 2.0f);
  CHECK(fw.state() == FirmwareState::kNormal);
  // Past it: roll and pitch to 0 in angle mode, yaw rate 0, the thrust kept.
  const Control lo = fw.rate_command(501 * kMs, tilted);
  CHECK(fw.state() == FirmwareState::kLevelOut);
  CHECK(lo[kCmdP] == doctest::Approx(-6.0 * 0.2).epsilon(1e-6));
  CHECK(lo[kCmdR] == 0.0f);
  CHECK(lo[kThrust] == 0.33f);
  CHECK(fw.level_outs() == 1);
  // A setpoint arrives: back to normal.
  fw.on_setpoint(600 * kMs, rate(0.5f, 0, 0, 0.3f));
  CHECK(fw.rate_command(601 * kMs, tilted)[kCmdP] == 0.5f);
  CHECK(fw.state() == FirmwareState::kNormal);
  // Silence again: level-out at 1101 ms, motors off and locked after 2600 ms.
  fw.rate_command(1101 * kMs, tilted);
  CHECK(fw.level_outs() == 2);
  CHECK(fw.rate_command(2600 * kMs, tilted)[kThrust] == 0.3f);  // level-out keeps thrust
  const Control off = fw.rate_command(2601 * kMs, tilted);
  CHECK(fw.locked());
  CHECK(fw.locked_at_ns() == 2601 * kMs);
  for (int c = 0; c < kControlDim; ++c) CHECK(off[c] == 0.0f);
  // Latched: a new setpoint does not unlock ("reboot required").
  fw.on_setpoint(2700 * kMs, rate(0, 0, 0, 0.3f));
  CHECK(fw.rate_command(2701 * kMs, tilted)[kThrust] == 0.0f);
  CHECK(fw.locked());
  fw.reset(1, 3000 * kMs, rate(0, 0, 0, 0.3f));
  CHECK(!fw.locked());
}

TEST_CASE("a stop setpoint switches the motors off without latching") {
  SimFirmware fw = make();
  fw.on_setpoint(0, Setpoint{});
  CHECK(fw.rate_command(kMs, State{})[kThrust] == 0.0f);
  fw.on_setpoint(2 * kMs, rate(0, 0, 0, 0.3f));
  CHECK(fw.rate_command(3 * kMs, State{})[kThrust] == 0.3f);
}

TEST_CASE("firmware config ranges") {
  SimFirmwareConfig c;
  CHECK(c.validate().empty());
  c.shutdown_timeout_ms = 400.0;  // before the level-out
  CHECK(c.validate().find("shutdown_timeout_ms") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
