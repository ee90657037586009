#include "sim/sim_firmware.h"

#include <utility>

#include "core/range_check.h"
#include "sim/sim_random.h"

namespace pi2rh {
namespace {

constexpr std::uint64_t kStreamFirmware = 21;

}  // namespace

std::string SimFirmwareConfig::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // The firmware's values are 500 and 2000 ms; a test may shorten or lengthen them, keeping the
  // order (level-out first).
  check(in_range("level_out_timeout_ms", level_out_timeout_ms, 10.0, 10000.0, "ms"));
  check(in_range("shutdown_timeout_ms", shutdown_timeout_ms, level_out_timeout_ms, 60000.0,
                 "ms (from level_out_timeout_ms)"));
  // The truth's rate loop is 15 /s (sim/truth_sim.h): an attitude gain above 25 /s would not be
  // inside it.
  check(in_range("attitude_gain_per_s", attitude_gain_per_s, 0.5, 25.0, "1/s"));
  // 0.1 rad is an uncalibrated accelerometer (6 deg).
  check(in_range("attitude_bias_sigma_rad", attitude_bias_sigma_rad, 0.0, 0.1, "rad"));
  return e;
}

const char* to_string(FirmwareState s) {
  switch (s) {
    case FirmwareState::kNormal: return "normal";
    case FirmwareState::kLevelOut: return "level_out";
    case FirmwareState::kLocked: return "locked";
  }
  return "?";
}

Status SimFirmware::configure(const SimFirmwareConfig& config) {
  configured_ = false;
  if (!config.validate().empty()) return Status::kInvalidArgument;
  cfg_ = config;
  configured_ = true;
  reset(0, 0, Setpoint{});
  return Status::kOk;
}

void SimFirmware::reset(std::uint64_t seed, TimeNs now_ns, const Setpoint& initial) noexcept {
  SimRng rng;
  rng.seed(seed, kStreamFirmware);
  for (double& b : bias_) b = cfg_.attitude_bias_sigma_rad * rng.normal();
  last_ = initial;
  last_ns_ = now_ns;
  state_ = FirmwareState::kNormal;
  level_outs_ = 0;
  locked_at_ns_ = -1;
}

void SimFirmware::on_setpoint(TimeNs t_ns, const Setpoint& sp) noexcept {
  if (t_ns < last_ns_) return;
  last_ = sp;
  last_ns_ = t_ns;
}

Control SimFirmware::rate_command(TimeNs t_ns, const State& truth) noexcept {
  Control u;
  if (!configured_ || state_ == FirmwareState::kLocked) return u;
  const double age_ms = static_cast<double>(t_ns - last_ns_) * 1e-6;
  if (age_ms > cfg_.shutdown_timeout_ms) {
    state_ = FirmwareState::kLocked;
    locked_at_ns_ = t_ns;
    return u;
  }
  const bool level_out = age_ms > cfg_.level_out_timeout_ms;
  if (level_out && state_ != FirmwareState::kLevelOut) ++level_outs_;
  state_ = level_out ? FirmwareState::kLevelOut : FirmwareState::kNormal;
  if (last_.mode == SetpointMode::kStop) return u;
  const double k = cfg_.attitude_gain_per_s;
  if (level_out || last_.mode == SetpointMode::kAttitude) {
    const double roll_sp = level_out ? 0.0 : static_cast<double>(last_.u[kCmdP]);
    const double pitch_sp = level_out ? 0.0 : static_cast<double>(last_.u[kCmdQ]);
    u[kCmdP] = static_cast<float>(k * (roll_sp - (truth[kRoll] + bias_[0])));
    u[kCmdQ] = static_cast<float>(k * (pitch_sp - (truth[kPitch] + bias_[1])));
    u[kCmdR] = level_out ? 0.0f : last_.u[kCmdR];
    u[kThrust] = last_.u[kThrust];
    return u;
  }
  return last_.u;
}

}  // namespace pi2rh
