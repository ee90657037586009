// A model of the Crazyflie firmware's command handling, vehicle side: CRTP packets in (with their
// arrival times), out what the controller is asked for at any time: body rates or angles and
// collective thrust, levelled, or motors off. Written from the firmware's decoders as
// ../shared/reference/crazyflie-protocol.md describes them (cited by section), with its own field
// parsing and unit and sign conversions: it does not use drivers/crtp.h.
// Used by `pi2rh sim-vehicle`; the lockstep shell uses the simpler setpoint-level
// sim/sim_firmware.h (the same watchdogs on core/setpoint.h setpoints, no CRTP).
//
// What it models
//   RPYT 3:0 (§5.1): thrust locked while the commander priority is DISABLE (at boot; on firmware
//     before 2023.06 also after every 500 ms watchdog), unlocked by a packet with thrust == 0;
//     locked or raw < 1000 -> 0, capped at 60000. Roll/pitch rate or angle by
//     flightmode.stabModeRoll/Pitch (0 rate, else angle; default angle), yaw by stabModeYaw
//     (default rate); the firmware pitch is -theta (so q = -field), the legacy yaw-rate input is
//     inverted (r = -field).
//   Generic 7:0 (§5.2): type 0 stop (all zero: motors off, watchdog fed); type 11 manual on
//     firmware >= 2025.09: rate == 1 -> roll/pitch rates, else angles; yaw always a rate, not
//     inverted; thrust as-is. Other types are counted as unsupported and change nothing.
//   Notify-stop 7:1 (§5.3): priority relaxed to the lowest source (1, HIGHLEVEL). The idle
//     high-level commander then takes over: null setpoints, motors off, the watchdog fed
//     (interpretation of §5.3 "any other source can take over" and §5.5's landing advice; the
//     note does not spell out what the high-level commander sends).
//   Supervisor, firmware >= 2023.06 (§5.5), evaluated every supervisor_period_ns (25 Hz): setpoint
//     age > 500 ms while flying -> WarningLevelOut (roll/pitch angle 0, yaw rate 0, thrust kept)
//     until a fresh setpoint; age > 2000 ms while flying or levelling -> Locked (motors off until
//     reset()). "Flying" = thrust above 0 at a supervisor tick within the last 2000 ms. Emergency
//     stop and a > 1000 ms gap in the (once started) e-stop watchdog also lock, at the next tick.
//   Before 2023.06 (§5.5 "Older firmware"): no supervisor; evaluated continuously: age > 500 ms
//     -> levelled and priority DISABLE (re-locking RPYT thrust), > 2000 ms -> motors off, nothing
//     locks; an emergency stop locks at once.
//   Arming (§5.6): auto-armed unless motors_require_arming; 9:1 (>= 2026.04) and 13:0 arm/disarm
//     with replies [0x81|0x01, success, isArmed]; disarmed -> motors off.
//   Params (§7): 2:3 SET_BY_NAME for the uint8 flightmode.stabModeRoll/Pitch/Yaw and
//     stabilizer.controller/estimator, with the firmware's reply; other names answer ENOENT.
//   Also 6:0 / 6:1 ext position and poses (stored), 15:0 echo (replied), null packets (dropped).
// Commander priorities: only CRTP sources exist here, so every setpoint is accepted.
// Not modelled: position/velocity setpoint types, the controllers (a pure P attitude loop in
// rate_demand() stands in for the attitude PID), yaw-rate integration into a heading setpoint
// (§5.4), pre-flight checks, tumble/crash detection, THRUST_MIN per motor, the controller choice.
//
// Floats are taken as sent (the firmware does not check them either): a NaN field comes out NaN.
// Times are the caller's clock (ns), non-decreasing; reset(boot_ns) is power-on.
// Real-time: receive(), advance_to() and command() are noexcept and allocation-free; advance_to()
// runs one supervisor tick per period elapsed.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "core/status.h"
#include "core/time.h"
#include "core/types.h"
#include "drivers/link.h"  // CrtpPacket (a plain struct: nothing of drivers/ is linked)

namespace pi2rh {

struct CrazyflieFirmwareConfig {
  // Firmware tag as yyyymm (§0): < 202306 the pre-supervisor commander; >= 202509 the manual
  // setpoint (type 11); >= 202604 the supervisor port 9.
  int version_yyyymm = 202608;
  double max_thrust_per_motor_n = 0.12;  // THRUST_MAX, CF 2.1+ propellers (§5.4)
  bool motors_require_arming = false;    // CONFIG_MOTORS_REQUIRE_ARMING, default n on CF2 (§5.6)
  TimeNs supervisor_period_ns = 40 * kNsPerMs;  // supervisor at 25 Hz (§5.5)
  std::uint8_t radio_address_low_byte = 0xE7;   // id of packed poses: default address E7E7E7E7E7
  double attitude_kp_per_s = 6.0;               // attitude kp (§5.4), used by rate_demand()

  // Empty when usable, else the first offending field.
  std::string validate() const;
};

enum class FwAxisMode : std::uint8_t { kRate, kAngle };

enum class FwOutput : std::uint8_t {
  kMotorsOff,  // thrust 0: no setpoint yet, a zero-thrust or stop setpoint, disarmed, locked
  kSetpoint,   // the latest setpoint as decoded
  kLevelOut,   // the 500 ms watchdog: roll/pitch angle 0, yaw rate 0, the setpoint's thrust
};

enum class FwSupervisorState : std::uint8_t { kLanded, kFlying, kWarningLevelOut, kLocked };
enum class FwLockReason : std::uint8_t {
  kNone,
  kSetpointTimeout,  // 2 s without a setpoint while flying (>= 2023.06)
  kEmergencyStop,
  kEmergencyStopWatchdog,
};

// What a received packet was taken as.
enum class FwPacketKind : std::uint8_t {
  kRpyt,
  kStop,
  kManual,
  kNotifyStop,
  kExtPosition,
  kExtPose,
  kExtPosePacked,
  kParamSet,
  kArm,
  kEmergencyStop,
  kEmergencyStopWatchdog,
  kEcho,
  kNull,
  kUnsupported,  // a port, channel or type this firmware version (or model) does not handle
  kMalformed,    // wrong size for its kind; ignored
  kCount,
};

// Angles and rates in pi2rh's convention (FLU body frame, roll phi, pitch theta, yaw psi).
struct FirmwareCommand {
  FwOutput output = FwOutput::kMotorsOff;
  FwAxisMode mode[3] = {FwAxisMode::kRate, FwAxisMode::kRate, FwAxisMode::kRate};  // roll..yaw
  double value[3] = {};  // per axis: rate in rad/s (kRate) or angle in rad (kAngle)
  double thrust_n = 0.0;

  // A setpoint with all three axes in rate mode: (value, thrust_n) is then a Control.
  bool is_rate_command() const {
    return output == FwOutput::kSetpoint && mode[0] == FwAxisMode::kRate &&
           mode[1] == FwAxisMode::kRate && mode[2] == FwAxisMode::kRate;
  }
};

struct FirmwareRx {
  Status status = Status::kOk;  // kInvalidArgument: arrival before the model's time (not applied)
  FwPacketKind kind = FwPacketKind::kUnsupported;
  bool has_reply = false;  // the firmware answers (arming, params, echo): send `reply` down
  CrtpPacket reply;
};

class CrazyflieFirmware {
 public:
  static constexpr int kPriorityDisable = 0;  // §5.3
  static constexpr int kPriorityLowest = 1;   // = HIGHLEVEL
  static constexpr int kPriorityCrtp = 2;

  // kInvalidArgument when the config does not validate.
  Status configure(const CrazyflieFirmwareConfig& config);
  // Power-on at boot_ns: parameters at their defaults, priority DISABLE, thrust locked, no
  // setpoint, unlocked supervisor. Does nothing before a successful configure().
  void reset(TimeNs boot_ns);

  // Advances to arrival_ns, then applies the packet (a supervisor tick at exactly arrival_ns
  // runs before it). kNotConfigured before configure() and reset().
  FirmwareRx receive(TimeNs arrival_ns, const CrtpPacket& packet) noexcept;
  // Runs the watchdogs up to t_ns. kInvalidArgument (nothing done) when t_ns < now_ns().
  Status advance_to(TimeNs t_ns) noexcept;
  // What the controller is asked for now (at now_ns()).
  FirmwareCommand command() const noexcept;
  FirmwareCommand command_at(TimeNs t_ns) noexcept {
    (void)advance_to(t_ns);
    return command();
  }
  // The body rates and thrust the rate loop would get for cmd at the given attitude (roll, pitch,
  // yaw): rate axes as commanded, angle axes through a P loop kp (angle - attitude), yaw error
  // wrapped to [-pi, pi]; motors off -> all zero.
  Control rate_demand(const FirmwareCommand& cmd, const double attitude_rad[3]) const noexcept;

  TimeNs now_ns() const { return now_ns_; }
  FwSupervisorState supervisor_state() const { return state_; }
  FwLockReason lock_reason() const { return lock_reason_; }
  bool thrust_locked() const { return thrust_locked_; }  // the RPYT thrust lock
  int priority() const { return priority_; }
  bool armed() const { return armed_; }
  FwAxisMode stab_mode(int axis) const;  // flightmode.stabModeRoll/Pitch/Yaw as the decoder sees it
  std::uint8_t param_controller() const { return controller_; }
  std::uint8_t param_estimator() const { return estimator_; }
  // The latest external position (6:0, or a pose's position) and pose quaternion (x, y, z, w);
  // false before the first.
  bool ext_position(double position_m[3], TimeNs* arrival_ns = nullptr) const;
  bool ext_quaternion(double quat_xyzw[4]) const;
  std::uint64_t count(FwPacketKind kind) const { return counts_[static_cast<int>(kind)]; }

 private:
  enum class Source : std::uint8_t { kNone, kCrtp, kHighLevelIdle };
  struct Setpoint {
    FwAxisMode mode[3] = {FwAxisMode::kRate, FwAxisMode::kRate, FwAxisMode::kRate};
    double value[3] = {};
    double thrust_n = 0.0;
  };

  bool legacy() const { return cfg_.version_yyyymm < 202306; }
  double units_to_n(double units) const;
  FirmwareCommand output_at(TimeNs t) const noexcept;
  void tick(TimeNs t) noexcept;
  void lock(FwLockReason reason) noexcept;
  void check_legacy(TimeNs t) noexcept;
  void accept(const Setpoint& sp, TimeNs t) noexcept;
  FwPacketKind on_rpyt(const CrtpPacket& p, TimeNs t) noexcept;
  FwPacketKind on_generic(const CrtpPacket& p, TimeNs t) noexcept;
  FwPacketKind on_meta(const CrtpPacket& p) noexcept;
  FwPacketKind on_localization(const CrtpPacket& p, int channel, TimeNs t) noexcept;
  FwPacketKind on_supervisor(const CrtpPacket& p, int channel, FirmwareRx& rx) noexcept;
  FwPacketKind on_platform(const CrtpPacket& p, int channel, FirmwareRx& rx) noexcept;
  FwPacketKind on_param(const CrtpPacket& p, int channel, FirmwareRx& rx) noexcept;
  FwPacketKind arm(bool on, std::uint8_t reply_header, std::uint8_t reply_cmd,
                   FirmwareRx& rx) noexcept;

  CrazyflieFirmwareConfig cfg_;
  bool configured_ = false;
  bool booted_ = false;
  TimeNs now_ns_ = 0;
  TimeNs next_tick_ns_ = 0;

  // Commander.
  Source source_ = Source::kNone;
  Setpoint sp_;
  TimeNs sp_ns_ = 0;
  int priority_ = kPriorityDisable;
  bool thrust_locked_ = true;
  std::uint8_t stab_mode_[3] = {1, 1, 0};  // roll, pitch angle; yaw rate (§5.1 defaults)
  std::uint8_t controller_ = 0;
  std::uint8_t estimator_ = 0;
  bool armed_ = true;

  // Supervisor.
  FwSupervisorState state_ = FwSupervisorState::kLanded;
  FwLockReason lock_reason_ = FwLockReason::kNone;
  bool thrust_seen_ = false;
  TimeNs last_thrust_tick_ns_ = 0;
  bool estop_requested_ = false;
  bool estop_wdt_on_ = false;
  TimeNs estop_wdt_ns_ = 0;

  bool has_ext_position_ = false;
  bool has_ext_quat_ = false;
  double ext_position_m_[3] = {};
  double ext_quat_[4] = {0.0, 0.0, 0.0, 1.0};
  TimeNs ext_ns_ = 0;

  std::array<std::uint64_t, static_cast<int>(FwPacketKind::kCount)> counts_{};
};

}  // namespace pi2rh
