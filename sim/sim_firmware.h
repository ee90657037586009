// The vehicle's side of the link, minimally: what the Crazyflie firmware does with the setpoints
// that reach it, before its rate loop (which the truth simulator models). Pure: time is passed in.
// The lockstep shell's setpoint-level watchdog model; sim/crazyflie_firmware.h is the full
// CRTP-level firmware model behind `pi2rh sim-vehicle` (same 500 ms / 2 s watchdogs, from packets).
//
//   kRate setpoint      passed through: body rates + thrust go to the rate loop
//   kAttitude setpoint  the onboard attitude loop: p = kp (roll_sp - roll_hat),
//                       q = kp (pitch_sp - pitch_hat), r = yaw-rate setpoint; kp the firmware's
//                       attitude kp 6 (platform_defaults_cf2.h, crazyflie-protocol.md §5.4);
//                       roll_hat, pitch_hat the onboard IMU attitude: the true one plus a
//                       per-flight bias (accelerometer calibration; assumed 0.01 rad std)
//   kStop setpoint      motors off (the generic stop setpoint, not latching, §5.2)
//   watchdogs           setpoint older than 500 ms: level-out (roll = pitch = 0 in angle mode,
//                       yaw rate 0, the last thrust kept); older than 2000 ms: motors off and
//                       Locked until reset ("reboot required")
//                       (COMMANDER_WDT_TIMEOUT_STABILIZE / _SHUTDOWN, crazyflie-protocol.md §5.5)
// The firmware's 25 Hz supervisor granularity (40 ms) and its tumble detection are not modelled.
//
// rate_command() is noexcept, bounded and allocation-free.
#pragma once

#include <cstdint>
#include <string>

#include "core/setpoint.h"
#include "core/status.h"
#include "core/time.h"
#include "core/types.h"

namespace pi2rh {

struct SimFirmwareConfig {
  double level_out_timeout_ms = 500.0;    // COMMANDER_WDT_TIMEOUT_STABILIZE (§5.5)
  double shutdown_timeout_ms = 2000.0;    // COMMANDER_WDT_TIMEOUT_SHUTDOWN (§5.5)
  double attitude_gain_per_s = 6.0;       // attitude kp, roll and pitch (§5.4)
  double attitude_bias_sigma_rad = 0.01;  // onboard roll/pitch error, per flight (assumed)
  std::string validate() const;
};

enum class FirmwareState : int { kNormal = 0, kLevelOut, kLocked };
const char* to_string(FirmwareState s);

class SimFirmware {
 public:
  Status configure(const SimFirmwareConfig& config);
  // Time now_ns with `initial` as the setpoint just received; the bias is drawn from the seed.
  void reset(std::uint64_t seed, TimeNs now_ns, const Setpoint& initial) noexcept;
  // A setpoint reached the vehicle at t_ns.
  void on_setpoint(TimeNs t_ns, const Setpoint& sp) noexcept;
  // The command its rate loop gets at t_ns, the vehicle being in state `truth`. Updates the
  // watchdog state (kLocked latches).
  Control rate_command(TimeNs t_ns, const State& truth) noexcept;

  FirmwareState state() const noexcept { return state_; }
  std::uint64_t level_outs() const noexcept { return level_outs_; }  // entries into level-out
  bool locked() const noexcept { return state_ == FirmwareState::kLocked; }
  TimeNs locked_at_ns() const noexcept { return locked_at_ns_; }
  const double* attitude_bias_rad() const noexcept { return bias_; }

 private:
  SimFirmwareConfig cfg_;
  bool configured_ = false;
  Setpoint last_;
  TimeNs last_ns_ = 0;
  FirmwareState state_ = FirmwareState::kNormal;
  std::uint64_t level_outs_ = 0;
  TimeNs locked_at_ns_ = -1;
  double bias_[2] = {};
};

}  // namespace pi2rh
