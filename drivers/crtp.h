// CRTP, station side: headers and the packets pi2rh sends to a Crazyflie, with the inverse
// decoders (for logs and round-trip tests). Every layout, sign and unit here is from
// ../shared/reference/crazyflie-protocol.md (cited by section); "the note" below means that file.
//
// Units. Control is FLU body rates in rad/s and collective thrust in N (core/types.h); this file is
// the only place where they become degrees and firmware thrust units (DESIGN.md: degrees only at
// the CRTP boundary). Thrust: with battery compensation a motor command v in [0, 65535] means
// v/65535 * THRUST_MAX newtons per motor, so a collective command T (all four motors at T) is
// 4 T/65535 THRUST_MAX newtons (§5.4, derived there). Encoding rounds to the nearest unit, so the
// thrust quantum is 4 THRUST_MAX/65535 = 7.32 uN at 0.12 N per motor, and clamps:
//   manual (7:0 type 11) [0, 65535]: the firmware uses the value as-is (§5.2);
//   RPYT   (3:0)         0 below MIN_THRUST 1000, at most MAX_THRUST 60000 (§5.1): the firmware
//                        does the same, so the packet says what the vehicle will do.
//
// Signs (§5.1, §5.2, derived from the PID rate loop tracking pitch against -gyro.y):
//   manual: roll = p, pitch = -q, yawrate = +r, rate flag exactly 1      (deg/s)
//   RPYT:   roll = p, pitch = -q, yaw = -r (legacy yaw input inverted)   (deg/s, rate mode)
// RPYT needs flightmode.stabModeRoll = stabModePitch = 0 (rate) first: param_set_u8() packs that.
//
// Headers: port << 4 | link bits << 2 | channel (§4.1); link bits default to 11 as cflib writes
// them; a radio driver with safelink overwrites them (§2.4). Multi-byte fields little-endian.
//
// Real-time: everything here is noexcept, bounded and allocation-free, except param_set_u8()'s
// string handling, which is still allocation-free.
#pragma once

#include <cstdint>
#include <string_view>

#include "core/status.h"
#include "core/types.h"
#include "drivers/link.h"

namespace pi2rh::crtp {

// §4.2 (firmware crtp.h).
enum class Port : std::uint8_t {
  kConsole = 0,
  kParam = 2,
  kSetpoint = 3,  // commander: ch 0 legacy RPYT
  kMem = 4,
  kLog = 5,
  kLocalization = 6,     // ch 0 ext position, ch 1 generic (ext pose, legacy e-stop)
  kSetpointGeneric = 7,  // ch 0 typed setpoints, ch 1 meta commands
  kSetpointHighLevel = 8,
  kSupervisor = 9,  // firmware >= 2026.04 (protocol 12)
  kPlatform = 13,
  kLink = 15,  // ch 0 echo, ch 3 null
};

inline constexpr std::uint8_t kDefaultLinkBits = 0b11;  // §4.1: cflib always writes 11

constexpr std::uint8_t make_header(Port port, int channel,
                                   std::uint8_t link_bits = kDefaultLinkBits) {
  return static_cast<std::uint8_t>(((static_cast<unsigned>(port) & 0x0Fu) << 4) |
                                   ((link_bits & 0x03u) << 2) | (channel & 0x03));
}
constexpr int header_port(std::uint8_t h) { return h >> 4; }
constexpr int header_channel(std::uint8_t h) { return h & 0x03; }
constexpr int header_link_bits(std::uint8_t h) { return (h >> 2) & 0x03; }
// Port 15 channel 3, any link bits (§2.2 CRTP_IS_NULL_PACKET): dropped by firmware and clients.
constexpr bool is_null_header(std::uint8_t h) { return (h & 0xF3) == 0xF3; }

// Payload sizes (each is static_assert'ed against its packed wire struct in crtp.cc).
inline constexpr int kRpytPayload = 14;         // §5.1: f32 roll, pitch, yaw, u16 thrust
inline constexpr int kManualPayload = 1 + 15;   // §5.2: type 11, f32 x3, u16, u8
inline constexpr int kStopPayload = 1;          // §5.2: type 0
inline constexpr int kNotifyStopPayload = 5;    // §5.3: 0x00, u32 remainValidMillisecs
inline constexpr int kExtPositionPayload = 12;  // §6: f32 x, y, z
inline constexpr int kExtPosePayload = 1 + 28;  // §6: type 8, f32 x, y, z, qx, qy, qz, qw
inline constexpr int kExtPosePackedItem = 11;   // §6: u8 id, i16 x, y, z mm, u32 quat
inline constexpr int kExtPosePackedPayload = 1 + kExtPosePackedItem;  // type 9, one item

// Generic setpoint types (§5.2) and the other command bytes used here.
inline constexpr std::uint8_t kGenericTypeStop = 0;
inline constexpr std::uint8_t kGenericTypeManual = 11;  // firmware >= 2025.09
inline constexpr std::uint8_t kMetaNotifyStop = 0;      // §5.3
inline constexpr std::uint8_t kLocExtPose = 8;          // §6, 6:1
inline constexpr std::uint8_t kLocExtPosePacked = 9;    // §6, 6:1
inline constexpr std::uint8_t kLocEmergencyStop = 3;    // §5.6, 6:1 (deprecated)
inline constexpr std::uint8_t kLocEmergencyStopWatchdog = 4;
inline constexpr std::uint8_t kSupervisorArm = 1;  // §5.6, 9:1
inline constexpr std::uint8_t kSupervisorEmergencyStop = 3;
inline constexpr std::uint8_t kSupervisorEmergencyStopWatchdog = 4;
inline constexpr std::uint8_t kPlatformArm = 1;     // §5.6, 13:0 (deprecated)
inline constexpr std::uint8_t kParamSetByName = 0;  // §7, 2:3 misc
inline constexpr std::uint8_t kParamTypeU8 = 0x08;  // §7 type byte

// Thrust units (§5.1, §5.4).
inline constexpr std::uint16_t kRpytMinThrust = 1000;   // MIN_THRUST: below it thrust is 0
inline constexpr std::uint16_t kRpytMaxThrust = 60000;  // MAX_THRUST: cap

struct ThrustScale {
  double max_thrust_per_motor_n = 0.12;  // THRUST_MAX, CF 2.1+ propellers (§5.4); 0.18 N with TUK
  double full_scale_n() const { return 4.0 * max_thrust_per_motor_n; }  // 65535 units
};

// Collective thrust in N -> units, rounded to nearest, clamped to [0, 65535]; NaN -> 0.
std::uint16_t thrust_to_units(double thrust_n, const ThrustScale& scale) noexcept;
// The RPYT form: thrust_to_units(), then < 1000 -> 0 and > 60000 -> 60000 (§5.1).
std::uint16_t rpyt_thrust_units(double thrust_n, const ThrustScale& scale) noexcept;
double units_to_thrust(std::uint16_t units, const ThrustScale& scale) noexcept;

// The wire fields, in firmware units and signs (degrees, deg/s, thrust units).
struct RpytFields {
  float roll = 0.0f;
  float pitch = 0.0f;
  float yaw = 0.0f;
  std::uint16_t thrust = 0;
};
struct ManualFields {
  float roll = 0.0f;
  float pitch = 0.0f;
  float yaw_rate = 0.0f;
  std::uint16_t thrust = 0;
  std::uint8_t rate = 1;  // 1: roll/pitch are rates; anything else: angles (§5.2)
};

CrtpPacket pack_rpyt(const RpytFields& f) noexcept;      // 3:0
CrtpPacket pack_manual(const ManualFields& f) noexcept;  // 7:0 type 11
// false (out untouched) unless the packet is that kind (port, channel, type) at its exact size.
bool unpack_rpyt(const CrtpPacket& p, RpytFields& out) noexcept;
bool unpack_manual(const CrtpPacket& p, ManualFields& out) noexcept;

// Control (FLU rad/s, N) <-> wire fields, with the signs and clamps above.
RpytFields rpyt_from_control(const Control& u, const ThrustScale& scale) noexcept;
ManualFields manual_from_control(const Control& u, const ThrustScale& scale) noexcept;
Control control_from_rpyt(const RpytFields& f, const ThrustScale& scale) noexcept;
Control control_from_manual(const ManualFields& f, const ThrustScale& scale) noexcept;

enum class RateSetpointFormat : std::uint8_t {
  kManual,  // 7:0 type 11, rate = 1: firmware >= 2025.09, no param changes, no thrust lock (§5.2)
  kRpyt,    // 3:0 with stabModeRoll/Pitch = 0; send one all-zero packet first (thrust lock, §5.1)
};

// The rate setpoint for u. kNonFinite (out untouched) when any entry of u is NaN or infinite.
Status encode_rate_setpoint(const Control& u, RateSetpointFormat format, const ThrustScale& scale,
                            CrtpPacket& out) noexcept;
// The angle-mode setpoint for u = roll, pitch (rad), yaw rate (rad/s), thrust (N): type 11 with
// rate = 0 (§5.2), the same signs and thrust units as its rate form. kNonFinite for a NaN or
// infinite entry; kInvalidArgument for kRpyt, whose roll/pitch mode is a parameter set before the
// flight (flightmode.stabModeRoll/Pitch, §5.1), not a field of the packet.
Status encode_attitude_setpoint(const Control& u, RateSetpointFormat format,
                                const ThrustScale& scale, CrtpPacket& out) noexcept;
// The inverse, station side: kInvalidArgument when p is not a rate setpoint of that format (for
// manual: rate flag != 1, which the firmware would fly as angles).
Status decode_rate_setpoint(const CrtpPacket& p, RateSetpointFormat format,
                            const ThrustScale& scale, Control& out) noexcept;

// Fixed packets.
CrtpPacket stop_setpoint() noexcept;  // 7C 00: all-zero setpoint, motors off, not latching (§5.2)
// 7D 00 <u32>: hand the commander back (priority relaxed, §5.3); the firmware ignores the time.
CrtpPacket notify_setpoint_stop(std::uint32_t remain_valid_ms = 0) noexcept;
CrtpPacket null_packet() noexcept;  // FF: poll for downlink (§1.8, §2.2)

// Arming and emergency stop (§5.6): port 9 on firmware >= 2026.04 (protocol 12), otherwise the
// deprecated forms, 13:0 for arming and 6:1 for the e-stop and its watchdog.
enum class SupervisorPath : std::uint8_t { kSupervisorPort, kLegacy };
CrtpPacket arm_request(bool arm, SupervisorPath path) noexcept;    // 9D 01 xx / DC 01 xx
CrtpPacket emergency_stop(SupervisorPath path) noexcept;           // 9D 03 / 6D 03, latching
CrtpPacket emergency_stop_watchdog(SupervisorPath path) noexcept;  // 9D 04 / 6D 04, >= 1 Hz

// External position / pose for the Kalman estimator (§6), world frame z up, metres.
// kNonFinite (out untouched) for a NaN or infinite input.
Status encode_ext_position(const double position_m[3], CrtpPacket& out) noexcept;  // 6:0
// 6:1 type 8; attitude roll, pitch, yaw (Z-Y-X, DESIGN.md), sent as a unit quaternion x, y, z, w.
Status encode_ext_pose(const double position_m[3], const double attitude_rad[3],
                       CrtpPacket& out) noexcept;
// 6:1 type 9 with one item: id is the last byte of the vehicle's radio address; position in
// whole millimetres (rounded), kInvalidArgument beyond the int16 range (+-32.767 m).
Status encode_ext_pose_packed(std::uint8_t id, const double position_m[3],
                              const double attitude_rad[3], CrtpPacket& out) noexcept;
bool decode_ext_position(const CrtpPacket& p, double position_m[3]) noexcept;
bool decode_ext_pose(const CrtpPacket& p, double position_m[3], double quat_xyzw[4]) noexcept;

// Z-Y-X Euler (roll, pitch, yaw) -> unit quaternion x, y, z, w with w >= 0.
void quaternion_from_euler(const double attitude_rad[3], double quat_xyzw[4]) noexcept;
// quatcompress (§6.3): 2-bit index of the largest |component| (made positive), then the other
// three in index order, each a sign bit and round(511 |q| / sqrt(1/2)) in 9 bits.
std::uint32_t compress_quaternion(const double quat_xyzw[4]) noexcept;
void decompress_quaternion(std::uint32_t packed, double quat_xyzw[4]) noexcept;

// 2:3 SET_BY_NAME of a uint8 parameter (§7): [0x00, group\0, name\0, 0x08, value]. Needs no TOC;
// the firmware answers on 2:3 with [0x00, group\0, name\0, result]. kInvalidArgument when a name
// is empty, holds a NUL, or the payload would exceed 30 bytes.
Status param_set_u8(std::string_view group, std::string_view name, std::uint8_t value,
                    CrtpPacket& out) noexcept;

}  // namespace pi2rh::crtp
