#include "sim/crazyflie_firmware.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <numbers>
#include <string_view>

namespace pi2rh {
namespace {

// Watchdogs and thresholds (crazyflie-protocol.md §5.5).
constexpr TimeNs kWdtStabilizeNs = 500 * kNsPerMs;       // COMMANDER_WDT_TIMEOUT_STABILIZE
constexpr TimeNs kWdtShutdownNs = 2000 * kNsPerMs;       // COMMANDER_WDT_TIMEOUT_SHUTDOWN
constexpr TimeNs kEstopWatchdogNs = 1000 * kNsPerMs;     // DEFAULT_EMERGENCY_STOP_WATCHDOG_TIMEOUT
constexpr TimeNs kFlyingHysteresisNs = 2000 * kNsPerMs;  // IS_FLYING_HYSTERESIS_THRESHOLD
// RPYT thrust (§5.1).
constexpr unsigned kMinThrust = 1000;   // MIN_THRUST
constexpr unsigned kMaxThrust = 60000;  // MAX_THRUST
// Version gates (§0, §5.2, §5.6).
constexpr int kVersionManualSetpoint = 202509;
constexpr int kVersionSupervisorPort = 202604;
// Payload sizes as the firmware's structs have them.
constexpr int kRpytBytes = 14;        // 3 x float + uint16 (§5.1)
constexpr int kManualBytes = 16;      // type + 3 x float + uint16 + uint8 (§5.2)
constexpr int kNotifyBytes = 5;       // type + uint32 (§5.3)
constexpr int kExtPosBytes = 12;      // 3 x float (§6)
constexpr int kExtPoseBytes = 29;     // type + 7 x float (§6)
constexpr int kPackedItemBytes = 11;  // id + 3 x int16 + uint32 (§6)
// Errno values the param service answers with (newlib, as on Linux).
constexpr std::uint8_t kEnoent = 2;
constexpr std::uint8_t kEinval = 22;

constexpr double kRadPerDeg = std::numbers::pi / 180.0;

// Little-endian field reads at a byte offset (§4.1: packed, little-endian).
std::uint16_t rd_u16(const std::uint8_t* b) {
  return static_cast<std::uint16_t>(b[0] | (b[1] << 8));
}
std::int16_t rd_i16(const std::uint8_t* b) { return static_cast<std::int16_t>(rd_u16(b)); }
std::uint32_t rd_u32(const std::uint8_t* b) {
  return static_cast<std::uint32_t>(b[0]) | (static_cast<std::uint32_t>(b[1]) << 8) |
         (static_cast<std::uint32_t>(b[2]) << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
}
double rd_f32(const std::uint8_t* b) { return std::bit_cast<float>(rd_u32(b)); }

// The firmware's own headers: (port << 4) | channel, link bits 0 (§4.1).
std::uint8_t fw_header(int port, int channel) {
  return static_cast<std::uint8_t>((port << 4) | channel);
}

// quatcompress decoding (§6.3): 2-bit index of the largest component, then three 10-bit fields
// (sign bit, 9-bit magnitude of |q| sqrt(2) x 511) for the others in index order; the first of
// them in the highest bits.
void unpack_quat(std::uint32_t c, double q[4]) {
  const int largest = static_cast<int>(c >> 30);
  double sum = 0.0;
  int shift = 20;
  for (int i = 0; i < 4; ++i) {
    if (i == largest) continue;
    const std::uint32_t field = (c >> shift) & 0x3FFu;
    shift -= 10;
    const double mag = static_cast<double>(field & 0x1FFu) / 511.0 * std::numbers::sqrt2 / 2.0;
    q[i] = (field & 0x200u) ? -mag : mag;
    sum += mag * mag;
  }
  q[largest] = sum < 1.0 ? std::sqrt(1.0 - sum) : 0.0;
}

}  // namespace

std::string CrazyflieFirmwareConfig::validate() const {
  if (version_yyyymm < 201801 || version_yyyymm > 209912 || version_yyyymm % 100 < 1 ||
      version_yyyymm % 100 > 12)
    return "version_yyyymm";
  if (!(max_thrust_per_motor_n > 0.0) || !std::isfinite(max_thrust_per_motor_n))
    return "max_thrust_per_motor_n";
  if (supervisor_period_ns <= 0 || supervisor_period_ns > kNsPerS) return "supervisor_period_ns";
  if (!(attitude_kp_per_s >= 0.0) || !std::isfinite(attitude_kp_per_s)) return "attitude_kp_per_s";
  return {};
}

Status CrazyflieFirmware::configure(const CrazyflieFirmwareConfig& config) {
  if (!config.validate().empty()) return Status::kInvalidArgument;
  cfg_ = config;
  configured_ = true;
  booted_ = false;
  return Status::kOk;
}

void CrazyflieFirmware::reset(TimeNs boot_ns) {
  if (!configured_) return;
  const CrazyflieFirmwareConfig cfg = cfg_;
  *this = CrazyflieFirmware{};
  cfg_ = cfg;
  configured_ = true;
  booted_ = true;
  now_ns_ = boot_ns;
  next_tick_ns_ = boot_ns;
  armed_ = !cfg_.motors_require_arming;
}

double CrazyflieFirmware::units_to_n(double units) const {
  // Collective thrust of four motors at a common command v: 4 v / 65535 THRUST_MAX (§5.4).
  return 4.0 * units / 65535.0 * cfg_.max_thrust_per_motor_n;
}

FwAxisMode CrazyflieFirmware::stab_mode(int axis) const {
  return stab_mode_[axis] == 0 ? FwAxisMode::kRate : FwAxisMode::kAngle;
}

bool CrazyflieFirmware::ext_position(double position_m[3], TimeNs* arrival_ns) const {
  if (!has_ext_position_) return false;
  for (int i = 0; i < 3; ++i) position_m[i] = ext_position_m_[i];
  if (arrival_ns) *arrival_ns = ext_ns_;
  return true;
}

bool CrazyflieFirmware::ext_quaternion(double quat_xyzw[4]) const {
  if (!has_ext_quat_) return false;
  for (int i = 0; i < 4; ++i) quat_xyzw[i] = ext_quat_[i];
  return true;
}

void CrazyflieFirmware::lock(FwLockReason reason) noexcept {
  if (state_ == FwSupervisorState::kLocked) return;
  state_ = FwSupervisorState::kLocked;
  lock_reason_ = reason;
}

FirmwareCommand CrazyflieFirmware::output_at(TimeNs t) const noexcept {
  FirmwareCommand c;  // motors off
  if (state_ == FwSupervisorState::kLocked || !armed_ || source_ != Source::kCrtp) return c;
  bool level = state_ == FwSupervisorState::kWarningLevelOut;
  if (legacy()) {
    const TimeNs age = t - sp_ns_;
    if (age > kWdtShutdownNs) return c;  // the null setpoint
    level = age > kWdtStabilizeNs;
  }
  // Thrust 0 resets the controller (§5.4): its outputs, and so every motor, are 0.
  if (!(sp_.thrust_n > 0.0)) return c;
  c.thrust_n = sp_.thrust_n;
  if (level) {
    c.output = FwOutput::kLevelOut;
    c.mode[0] = c.mode[1] = FwAxisMode::kAngle;
    c.mode[2] = FwAxisMode::kRate;
    return c;
  }
  c.output = FwOutput::kSetpoint;
  for (int i = 0; i < 3; ++i) {
    c.mode[i] = sp_.mode[i];
    c.value[i] = sp_.value[i];
  }
  return c;
}

// One supervisor evaluation (firmware >= 2023.06), one transition at most.
void CrazyflieFirmware::tick(TimeNs t) noexcept {
  if (state_ == FwSupervisorState::kLocked) return;
  if (estop_requested_) return lock(FwLockReason::kEmergencyStop);
  if (estop_wdt_on_ && t - estop_wdt_ns_ > kEstopWatchdogNs)
    return lock(FwLockReason::kEmergencyStopWatchdog);
  if (output_at(t).thrust_n > 0.0) {
    thrust_seen_ = true;
    last_thrust_tick_ns_ = t;
  }
  const bool flying = thrust_seen_ && t - last_thrust_tick_ns_ < kFlyingHysteresisNs;
  // The idle high-level commander feeds the watchdog; before any setpoint nothing can fly.
  const bool fed = source_ != Source::kCrtp;
  const TimeNs age = fed ? 0 : t - sp_ns_;
  const bool warning = age > kWdtStabilizeNs;
  const bool timeout = age > kWdtShutdownNs;
  switch (state_) {
    case FwSupervisorState::kLanded:
      if (flying) state_ = FwSupervisorState::kFlying;
      break;
    case FwSupervisorState::kFlying:
      if (timeout) {
        lock(FwLockReason::kSetpointTimeout);
      } else if (warning) {
        state_ = FwSupervisorState::kWarningLevelOut;
      } else if (!flying) {
        state_ = FwSupervisorState::kLanded;
      }
      break;
    case FwSupervisorState::kWarningLevelOut:
      if (timeout) {
        lock(FwLockReason::kSetpointTimeout);
      } else if (!warning) {
        state_ = FwSupervisorState::kFlying;
      }
      break;
    case FwSupervisorState::kLocked: break;
  }
}

// The pre-2023.06 commander (§5.5): latches and the priority reset, evaluated at t.
void CrazyflieFirmware::check_legacy(TimeNs t) noexcept {
  if (estop_requested_) lock(FwLockReason::kEmergencyStop);
  if (estop_wdt_on_ && t - estop_wdt_ns_ > kEstopWatchdogNs)
    lock(FwLockReason::kEmergencyStopWatchdog);
  if (source_ == Source::kCrtp && t - sp_ns_ > kWdtStabilizeNs) priority_ = kPriorityDisable;
}

Status CrazyflieFirmware::advance_to(TimeNs t_ns) noexcept {
  if (!configured_ || !booted_) return Status::kNotConfigured;
  if (t_ns < now_ns_) return Status::kInvalidArgument;
  if (legacy()) {
    check_legacy(t_ns);
  } else {
    while (next_tick_ns_ <= t_ns) {
      tick(next_tick_ns_);
      next_tick_ns_ += cfg_.supervisor_period_ns;
      if (state_ == FwSupervisorState::kLocked && next_tick_ns_ <= t_ns) {
        // Locked is final: skip the remaining ticks.
        next_tick_ns_ +=
            ((t_ns - next_tick_ns_) / cfg_.supervisor_period_ns + 1) * cfg_.supervisor_period_ns;
      }
    }
  }
  now_ns_ = t_ns;
  return Status::kOk;
}

FirmwareCommand CrazyflieFirmware::command() const noexcept { return output_at(now_ns_); }

Control CrazyflieFirmware::rate_demand(const FirmwareCommand& cmd,
                                       const double attitude_rad[3]) const noexcept {
  Control u;
  if (cmd.output == FwOutput::kMotorsOff) return u;
  for (int i = 0; i < 3; ++i) {
    double r = cmd.value[i];
    if (cmd.mode[i] == FwAxisMode::kAngle) {
      double e = cmd.value[i] - attitude_rad[i];
      if (i == 2) e = std::remainder(e, 2.0 * std::numbers::pi);
      r = cfg_.attitude_kp_per_s * e;
    }
    u[i] = static_cast<float>(r);
  }
  u[kThrust] = static_cast<float>(cmd.thrust_n);
  return u;
}

void CrazyflieFirmware::accept(const Setpoint& sp, TimeNs t) noexcept {
  // A setpoint is taken when its priority is >= the current one (§5.3); CRTP is the highest
  // source in this model, so it always is.
  if (kPriorityCrtp < priority_) return;
  sp_ = sp;
  sp_ns_ = t;
  source_ = Source::kCrtp;
  priority_ = kPriorityCrtp;
}

FirmwareRx CrazyflieFirmware::receive(TimeNs arrival_ns, const CrtpPacket& p) noexcept {
  FirmwareRx rx;
  const Status s = advance_to(arrival_ns);
  if (s != Status::kOk) {
    rx.status = s;
    return rx;
  }
  const int port = p.header >> 4;
  const int channel = p.header & 0x03;
  FwPacketKind kind = FwPacketKind::kUnsupported;
  if ((p.header & 0xF3) == 0xF3) {
    kind = FwPacketKind::kNull;  // §2.2: dropped
  } else if (p.size > kCrtpMaxPayload) {
    kind = FwPacketKind::kMalformed;
  } else if (port == 3 && channel == 0) {
    kind = on_rpyt(p, arrival_ns);
  } else if (port == 7 && channel == 0) {
    kind = on_generic(p, arrival_ns);
  } else if (port == 7 && channel == 1) {
    kind = on_meta(p);
  } else if (port == 6) {
    kind = on_localization(p, channel, arrival_ns);
  } else if (port == 9 && cfg_.version_yyyymm >= kVersionSupervisorPort) {
    kind = on_supervisor(p, channel, rx);
  } else if (port == 13) {
    kind = on_platform(p, channel, rx);
  } else if (port == 2) {
    kind = on_param(p, channel, rx);
  } else if (port == 15 && channel == 0) {  // echo (§8)
    kind = FwPacketKind::kEcho;
    rx.has_reply = true;
    rx.reply = p;
    rx.reply.header = fw_header(15, 0);
  }
  if (legacy()) check_legacy(arrival_ns);  // an emergency stop latches at once there
  ++counts_[static_cast<int>(kind)];
  rx.kind = kind;
  return rx;
}

FwPacketKind CrazyflieFirmware::on_rpyt(const CrtpPacket& p, TimeNs t) noexcept {
  if (p.size != kRpytBytes) return FwPacketKind::kMalformed;
  const double roll_deg = rd_f32(p.data + 0);
  const double pitch_deg = rd_f32(p.data + 4);
  const double yaw_deg = rd_f32(p.data + 8);
  const unsigned raw = rd_u16(p.data + 12);
  // §5.1: the lock engages whenever the priority is DISABLE and only a zero thrust releases it.
  if (priority_ == kPriorityDisable) thrust_locked_ = true;
  if (raw == 0) thrust_locked_ = false;
  const unsigned units = (thrust_locked_ || raw < kMinThrust) ? 0 : std::min(raw, kMaxThrust);
  Setpoint sp;
  // Roll as sent; pitch: the firmware's pitch is -theta and its rate loop tracks -gyro.y, so
  // both the angle and the rate are the negated field; yaw rate: the legacy input is inverted.
  sp.mode[0] = stab_mode(0);
  sp.value[0] = roll_deg * kRadPerDeg;
  sp.mode[1] = stab_mode(1);
  sp.value[1] = -pitch_deg * kRadPerDeg;
  sp.mode[2] = stab_mode(2);
  sp.value[2] = (sp.mode[2] == FwAxisMode::kRate ? -yaw_deg : yaw_deg) * kRadPerDeg;
  sp.thrust_n = units_to_n(units);
  accept(sp, t);
  return FwPacketKind::kRpyt;
}

FwPacketKind CrazyflieFirmware::on_generic(const CrtpPacket& p, TimeNs t) noexcept {
  if (p.size < 1) return FwPacketKind::kMalformed;
  const std::uint8_t type = p.data[0];
  if (type == 0) {  // stop: the decoder zeroes the setpoint (§5.2)
    accept(Setpoint{}, t);
    return FwPacketKind::kStop;
  }
  if (type != 11 || cfg_.version_yyyymm < kVersionManualSetpoint) return FwPacketKind::kUnsupported;
  if (p.size != kManualBytes) return FwPacketKind::kMalformed;
  const double roll_deg = rd_f32(p.data + 1);
  const double pitch_deg = rd_f32(p.data + 5);
  const double yaw_rate_deg = rd_f32(p.data + 9);
  const unsigned raw = rd_u16(p.data + 13);
  const bool rate = p.data[15] == 1;  // compared == true (§5.2)
  Setpoint sp;
  sp.mode[0] = sp.mode[1] = rate ? FwAxisMode::kRate : FwAxisMode::kAngle;
  sp.value[0] = roll_deg * kRadPerDeg;
  sp.value[1] = -pitch_deg * kRadPerDeg;  // firmware pitch is -theta, as for RPYT
  sp.mode[2] = FwAxisMode::kRate;         // always a rate, not inverted
  sp.value[2] = yaw_rate_deg * kRadPerDeg;
  sp.thrust_n = units_to_n(raw);  // as-is: no lock, no clamp
  accept(sp, t);
  return FwPacketKind::kManual;
}

FwPacketKind CrazyflieFirmware::on_meta(const CrtpPacket& p) noexcept {
  if (p.size < 1 || p.data[0] != 0) return FwPacketKind::kUnsupported;
  if (p.size != kNotifyBytes) return FwPacketKind::kMalformed;
  priority_ = kPriorityLowest;
  source_ = Source::kHighLevelIdle;
  return FwPacketKind::kNotifyStop;
}

FwPacketKind CrazyflieFirmware::on_localization(const CrtpPacket& p, int channel,
                                                TimeNs t) noexcept {
  if (channel == 0) {
    if (p.size != kExtPosBytes) return FwPacketKind::kMalformed;
    for (int i = 0; i < 3; ++i) ext_position_m_[i] = rd_f32(p.data + 4 * i);
    has_ext_position_ = true;
    ext_ns_ = t;
    return FwPacketKind::kExtPosition;
  }
  if (channel != 1 || p.size < 1) return FwPacketKind::kUnsupported;
  switch (p.data[0]) {
    case 3: estop_requested_ = true; return FwPacketKind::kEmergencyStop;
    case 4:
      estop_wdt_on_ = true;
      estop_wdt_ns_ = t;
      return FwPacketKind::kEmergencyStopWatchdog;
    case 8:
      if (p.size != kExtPoseBytes) return FwPacketKind::kMalformed;
      for (int i = 0; i < 3; ++i) ext_position_m_[i] = rd_f32(p.data + 1 + 4 * i);
      for (int i = 0; i < 4; ++i) ext_quat_[i] = rd_f32(p.data + 13 + 4 * i);
      has_ext_position_ = has_ext_quat_ = true;
      ext_ns_ = t;
      return FwPacketKind::kExtPose;
    case 9: {
      const int items = (p.size - 1) / kPackedItemBytes;
      if (items < 1 || items > 2 || 1 + items * kPackedItemBytes != p.size)
        return FwPacketKind::kMalformed;
      for (int k = 0; k < items; ++k) {
        const std::uint8_t* b = p.data + 1 + k * kPackedItemBytes;
        if (b[0] != cfg_.radio_address_low_byte) continue;  // another copter's pose
        for (int i = 0; i < 3; ++i) ext_position_m_[i] = rd_i16(b + 1 + 2 * i) / 1000.0;
        unpack_quat(rd_u32(b + 7), ext_quat_);
        has_ext_position_ = has_ext_quat_ = true;
        ext_ns_ = t;
      }
      return FwPacketKind::kExtPosePacked;
    }
    default: return FwPacketKind::kUnsupported;
  }
}

FwPacketKind CrazyflieFirmware::arm(bool on, std::uint8_t reply_header, std::uint8_t reply_cmd,
                                    FirmwareRx& rx) noexcept {
  const bool success = state_ != FwSupervisorState::kLocked;
  if (success) armed_ = on;
  rx.has_reply = true;
  rx.reply = CrtpPacket{};
  rx.reply.header = reply_header;
  rx.reply.size = 3;
  rx.reply.data[0] = reply_cmd;
  rx.reply.data[1] = success ? 1 : 0;
  rx.reply.data[2] = armed_ ? 1 : 0;
  return FwPacketKind::kArm;
}

FwPacketKind CrazyflieFirmware::on_supervisor(const CrtpPacket& p, int channel,
                                              FirmwareRx& rx) noexcept {
  if (channel != 1 || p.size < 1) return FwPacketKind::kUnsupported;
  switch (p.data[0]) {
    case 1:
      if (p.size < 2) return FwPacketKind::kMalformed;
      return arm(p.data[1] != 0, fw_header(9, 1), 0x81, rx);
    case 3: estop_requested_ = true; return FwPacketKind::kEmergencyStop;
    case 4:
      estop_wdt_on_ = true;
      estop_wdt_ns_ = now_ns_;
      return FwPacketKind::kEmergencyStopWatchdog;
    default: return FwPacketKind::kUnsupported;
  }
}

FwPacketKind CrazyflieFirmware::on_platform(const CrtpPacket& p, int channel,
                                            FirmwareRx& rx) noexcept {
  if (channel != 0 || p.size < 1 || p.data[0] != 1) return FwPacketKind::kUnsupported;
  if (p.size < 2) return FwPacketKind::kMalformed;
  return arm(p.data[1] != 0, fw_header(13, 0), 0x01, rx);
}

FwPacketKind CrazyflieFirmware::on_param(const CrtpPacket& p, int channel,
                                         FirmwareRx& rx) noexcept {
  if (channel != 3 || p.size < 1 || p.data[0] != 0) return FwPacketKind::kUnsupported;
  // [0x00, group\0, name\0, type, value...] (§7).
  const char* bytes = reinterpret_cast<const char*>(p.data);
  const std::string_view all(bytes, p.size);
  const std::size_t group_end = all.find('\0', 1);
  if (group_end == std::string_view::npos) return FwPacketKind::kMalformed;
  const std::size_t name_end = all.find('\0', group_end + 1);
  if (name_end == std::string_view::npos || name_end + 1 >= all.size())
    return FwPacketKind::kMalformed;  // no type byte
  const std::string_view group = all.substr(1, group_end - 1);
  const std::string_view name = all.substr(group_end + 1, name_end - group_end - 1);
  const std::uint8_t type = p.data[name_end + 1];

  struct Entry {
    std::string_view group, name;
    std::uint8_t* value;
  };
  const Entry table[] = {
      {"flightmode", "stabModeRoll", &stab_mode_[0]},
      {"flightmode", "stabModePitch", &stab_mode_[1]},
      {"flightmode", "stabModeYaw", &stab_mode_[2]},
      {"stabilizer", "controller", &controller_},
      {"stabilizer", "estimator", &estimator_},
  };
  std::uint8_t result = kEnoent;
  for (const Entry& e : table) {
    if (e.group != group || e.name != name) continue;
    if (type != 0x08) {  // all of these are uint8 (§7 type byte)
      result = kEinval;
    } else {
      if (name_end + 2 >= all.size()) return FwPacketKind::kMalformed;  // no value byte
      *e.value = p.data[name_end + 2];
      result = 0;
    }
    break;
  }
  // Reply [0x00, group\0, name\0, result] on 2:3; it is shorter than the request.
  rx.has_reply = true;
  rx.reply = CrtpPacket{};
  rx.reply.header = fw_header(2, 3);
  std::memcpy(rx.reply.data, p.data, name_end + 1);
  rx.reply.data[name_end + 1] = result;
  rx.reply.size = static_cast<std::uint8_t>(name_end + 2);
  return FwPacketKind::kParamSet;
}

}  // namespace pi2rh
