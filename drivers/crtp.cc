#include "drivers/crtp.h"

#include <bit>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <initializer_list>
#include <numbers>

namespace pi2rh::crtp {
namespace {

// The firmware reads its packets by casting packed little-endian structs (§4.1); these mirror
// them and are copied byte for byte, which is only right on a little-endian host.
static_assert(std::endian::native == std::endian::little, "CRTP wire structs assume little-endian");

struct [[gnu::packed]] RpytWire {  // §5.1 CommanderCrtpLegacyValues
  float roll;
  float pitch;
  float yaw;
  std::uint16_t thrust;
};
static_assert(sizeof(RpytWire) == kRpytPayload);
static_assert(offsetof(RpytWire, thrust) == 12);

struct [[gnu::packed]] ManualWire {  // §5.2 type 11
  std::uint8_t type;
  float roll;
  float pitch;
  float yaw_rate;
  std::uint16_t thrust;
  std::uint8_t rate;
};
static_assert(sizeof(ManualWire) == kManualPayload);
static_assert(offsetof(ManualWire, thrust) == 13 && offsetof(ManualWire, rate) == 15);

struct [[gnu::packed]] NotifyStopWire {  // §5.3
  std::uint8_t type;
  std::uint32_t remain_valid_ms;
};
static_assert(sizeof(NotifyStopWire) == kNotifyStopPayload);

struct [[gnu::packed]] ExtPositionWire {  // §6 CrtpExtPosition
  float x;
  float y;
  float z;
};
static_assert(sizeof(ExtPositionWire) == kExtPositionPayload);

struct [[gnu::packed]] ExtPoseWire {  // §6 CrtpExtPose, quaternion x, y, z, w
  std::uint8_t type;
  float x;
  float y;
  float z;
  float qx;
  float qy;
  float qz;
  float qw;
};
static_assert(sizeof(ExtPoseWire) == kExtPosePayload);

struct [[gnu::packed]] PackedPoseItemWire {  // §6 EXT_POSE_PACKED item
  std::uint8_t id;
  std::int16_t x_mm;
  std::int16_t y_mm;
  std::int16_t z_mm;
  std::uint32_t quat;
};
static_assert(sizeof(PackedPoseItemWire) == kExtPosePackedItem);

struct [[gnu::packed]] ExtPosePackedWire {
  std::uint8_t type;
  PackedPoseItemWire item;
};
static_assert(sizeof(ExtPosePackedWire) == kExtPosePackedPayload);

static_assert(kExtPosePayload <= kCrtpMaxPayload && kManualPayload <= kCrtpMaxPayload);

constexpr double kDegPerRad = 180.0 / std::numbers::pi;
constexpr double kRadPerDeg = std::numbers::pi / 180.0;
constexpr double kSqrtHalf = 0.70710678118654752440;  // 1/sqrt(2), quatcompress's scale (§6.3)

template <typename W>
CrtpPacket make_packet(std::uint8_t header, const W& wire) noexcept {
  static_assert(sizeof(W) <= kCrtpMaxPayload);
  CrtpPacket p;
  p.header = header;
  p.size = static_cast<std::uint8_t>(sizeof(W));
  std::memcpy(p.data, &wire, sizeof(W));
  return p;
}

CrtpPacket make_bytes(std::uint8_t header, std::initializer_list<std::uint8_t> bytes) noexcept {
  CrtpPacket p;
  p.header = header;
  for (std::uint8_t b : bytes) p.data[p.size++] = b;
  return p;
}

bool is_port(const CrtpPacket& p, Port port, int channel) noexcept {
  return header_port(p.header) == static_cast<int>(port) && header_channel(p.header) == channel;
}

template <typename W>
bool read_wire(const CrtpPacket& p, W& wire) noexcept {
  if (p.size != sizeof(W)) return false;
  std::memcpy(&wire, p.data, sizeof(W));
  return true;
}

// -v, but +0 for 0: a zero rate goes out as 00 00 00 00, not as -0 (80 00 00 00).
double negate(float v) noexcept { return 0.0 - static_cast<double>(v); }

bool all_finite(const double* v, int n) noexcept {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

}  // namespace

std::uint16_t thrust_to_units(double thrust_n, const ThrustScale& scale) noexcept {
  if (!(thrust_n > 0.0)) return 0;  // also NaN
  const double units = thrust_n / scale.full_scale_n() * 65535.0;
  if (!(units < 65535.0)) return 65535;
  return static_cast<std::uint16_t>(std::lround(units));
}

std::uint16_t rpyt_thrust_units(double thrust_n, const ThrustScale& scale) noexcept {
  const std::uint16_t u = thrust_to_units(thrust_n, scale);
  if (u < kRpytMinThrust) return 0;
  return u > kRpytMaxThrust ? kRpytMaxThrust : u;
}

double units_to_thrust(std::uint16_t units, const ThrustScale& scale) noexcept {
  return static_cast<double>(units) / 65535.0 * scale.full_scale_n();
}

CrtpPacket pack_rpyt(const RpytFields& f) noexcept {
  RpytWire w{};
  w.roll = f.roll;
  w.pitch = f.pitch;
  w.yaw = f.yaw;
  w.thrust = f.thrust;
  return make_packet(make_header(Port::kSetpoint, 0), w);
}

CrtpPacket pack_manual(const ManualFields& f) noexcept {
  ManualWire w{};
  w.type = kGenericTypeManual;
  w.roll = f.roll;
  w.pitch = f.pitch;
  w.yaw_rate = f.yaw_rate;
  w.thrust = f.thrust;
  w.rate = f.rate;
  return make_packet(make_header(Port::kSetpointGeneric, 0), w);
}

bool unpack_rpyt(const CrtpPacket& p, RpytFields& out) noexcept {
  RpytWire w{};
  if (!is_port(p, Port::kSetpoint, 0) || !read_wire(p, w)) return false;
  out.roll = w.roll;
  out.pitch = w.pitch;
  out.yaw = w.yaw;
  out.thrust = w.thrust;
  return true;
}

bool unpack_manual(const CrtpPacket& p, ManualFields& out) noexcept {
  ManualWire w{};
  if (!is_port(p, Port::kSetpointGeneric, 0) || !read_wire(p, w)) return false;
  if (w.type != kGenericTypeManual) return false;
  out.roll = w.roll;
  out.pitch = w.pitch;
  out.yaw_rate = w.yaw_rate;
  out.thrust = w.thrust;
  out.rate = w.rate;
  return true;
}

RpytFields rpyt_from_control(const Control& u, const ThrustScale& scale) noexcept {
  RpytFields f;
  f.roll = static_cast<float>(static_cast<double>(u[kCmdP]) * kDegPerRad);
  f.pitch = static_cast<float>(negate(u[kCmdQ]) * kDegPerRad);
  f.yaw = static_cast<float>(negate(u[kCmdR]) * kDegPerRad);
  f.thrust = rpyt_thrust_units(u[kThrust], scale);
  return f;
}

ManualFields manual_from_control(const Control& u, const ThrustScale& scale) noexcept {
  ManualFields f;
  f.roll = static_cast<float>(static_cast<double>(u[kCmdP]) * kDegPerRad);
  f.pitch = static_cast<float>(negate(u[kCmdQ]) * kDegPerRad);
  f.yaw_rate = static_cast<float>(static_cast<double>(u[kCmdR]) * kDegPerRad);
  f.thrust = thrust_to_units(u[kThrust], scale);
  f.rate = 1;
  return f;
}

Control control_from_rpyt(const RpytFields& f, const ThrustScale& scale) noexcept {
  Control u;
  u[kCmdP] = static_cast<float>(static_cast<double>(f.roll) * kRadPerDeg);
  u[kCmdQ] = static_cast<float>(negate(f.pitch) * kRadPerDeg);
  u[kCmdR] = static_cast<float>(negate(f.yaw) * kRadPerDeg);
  u[kThrust] = static_cast<float>(units_to_thrust(f.thrust, scale));
  return u;
}

Control control_from_manual(const ManualFields& f, const ThrustScale& scale) noexcept {
  Control u;
  u[kCmdP] = static_cast<float>(static_cast<double>(f.roll) * kRadPerDeg);
  u[kCmdQ] = static_cast<float>(negate(f.pitch) * kRadPerDeg);
  u[kCmdR] = static_cast<float>(static_cast<double>(f.yaw_rate) * kRadPerDeg);
  u[kThrust] = static_cast<float>(units_to_thrust(f.thrust, scale));
  return u;
}

Status encode_rate_setpoint(const Control& u, RateSetpointFormat format, const ThrustScale& scale,
                            CrtpPacket& out) noexcept {
  for (int i = 0; i < kControlDim; ++i)
    if (!std::isfinite(u[i])) return Status::kNonFinite;
  out = format == RateSetpointFormat::kManual ? pack_manual(manual_from_control(u, scale))
                                              : pack_rpyt(rpyt_from_control(u, scale));
  return Status::kOk;
}

Status encode_attitude_setpoint(const Control& u, RateSetpointFormat format,
                                const ThrustScale& scale, CrtpPacket& out) noexcept {
  for (int i = 0; i < kControlDim; ++i)
    if (!std::isfinite(u[i])) return Status::kNonFinite;
  if (format != RateSetpointFormat::kManual) return Status::kInvalidArgument;
  ManualFields f = manual_from_control(u, scale);
  f.rate = 0;
  out = pack_manual(f);
  return Status::kOk;
}

Status decode_rate_setpoint(const CrtpPacket& p, RateSetpointFormat format,
                            const ThrustScale& scale, Control& out) noexcept {
  if (format == RateSetpointFormat::kManual) {
    ManualFields f;
    if (!unpack_manual(p, f) || f.rate != 1) return Status::kInvalidArgument;
    out = control_from_manual(f, scale);
  } else {
    RpytFields f;
    if (!unpack_rpyt(p, f)) return Status::kInvalidArgument;
    out = control_from_rpyt(f, scale);
  }
  return Status::kOk;
}

CrtpPacket stop_setpoint() noexcept {
  return make_bytes(make_header(Port::kSetpointGeneric, 0), {kGenericTypeStop});
}

CrtpPacket notify_setpoint_stop(std::uint32_t remain_valid_ms) noexcept {
  NotifyStopWire w{};
  w.type = kMetaNotifyStop;
  w.remain_valid_ms = remain_valid_ms;
  return make_packet(make_header(Port::kSetpointGeneric, 1), w);
}

CrtpPacket null_packet() noexcept {
  CrtpPacket p;
  p.header = 0xFF;
  return p;
}

CrtpPacket arm_request(bool arm, SupervisorPath path) noexcept {
  const std::uint8_t a = arm ? 1 : 0;
  return path == SupervisorPath::kSupervisorPort
             ? make_bytes(make_header(Port::kSupervisor, 1), {kSupervisorArm, a})
             : make_bytes(make_header(Port::kPlatform, 0), {kPlatformArm, a});
}

CrtpPacket emergency_stop(SupervisorPath path) noexcept {
  return path == SupervisorPath::kSupervisorPort
             ? make_bytes(make_header(Port::kSupervisor, 1), {kSupervisorEmergencyStop})
             : make_bytes(make_header(Port::kLocalization, 1), {kLocEmergencyStop});
}

CrtpPacket emergency_stop_watchdog(SupervisorPath path) noexcept {
  return path == SupervisorPath::kSupervisorPort
             ? make_bytes(make_header(Port::kSupervisor, 1), {kSupervisorEmergencyStopWatchdog})
             : make_bytes(make_header(Port::kLocalization, 1), {kLocEmergencyStopWatchdog});
}

Status encode_ext_position(const double position_m[3], CrtpPacket& out) noexcept {
  if (!all_finite(position_m, 3)) return Status::kNonFinite;
  ExtPositionWire w{};
  w.x = static_cast<float>(position_m[0]);
  w.y = static_cast<float>(position_m[1]);
  w.z = static_cast<float>(position_m[2]);
  out = make_packet(make_header(Port::kLocalization, 0), w);
  return Status::kOk;
}

Status encode_ext_pose(const double position_m[3], const double attitude_rad[3],
                       CrtpPacket& out) noexcept {
  if (!all_finite(position_m, 3) || !all_finite(attitude_rad, 3)) return Status::kNonFinite;
  double q[4];
  quaternion_from_euler(attitude_rad, q);
  ExtPoseWire w{};
  w.type = kLocExtPose;
  w.x = static_cast<float>(position_m[0]);
  w.y = static_cast<float>(position_m[1]);
  w.z = static_cast<float>(position_m[2]);
  w.qx = static_cast<float>(q[0]);
  w.qy = static_cast<float>(q[1]);
  w.qz = static_cast<float>(q[2]);
  w.qw = static_cast<float>(q[3]);
  out = make_packet(make_header(Port::kLocalization, 1), w);
  return Status::kOk;
}

Status encode_ext_pose_packed(std::uint8_t id, const double position_m[3],
                              const double attitude_rad[3], CrtpPacket& out) noexcept {
  if (!all_finite(position_m, 3) || !all_finite(attitude_rad, 3)) return Status::kNonFinite;
  std::int16_t mm[3];
  for (int i = 0; i < 3; ++i) {
    const double v = std::round(position_m[i] * 1000.0);
    if (v < -32768.0 || v > 32767.0) return Status::kInvalidArgument;
    mm[i] = static_cast<std::int16_t>(v);
  }
  double q[4];
  quaternion_from_euler(attitude_rad, q);
  ExtPosePackedWire w{};
  w.type = kLocExtPosePacked;
  w.item.id = id;
  w.item.x_mm = mm[0];
  w.item.y_mm = mm[1];
  w.item.z_mm = mm[2];
  w.item.quat = compress_quaternion(q);
  out = make_packet(make_header(Port::kLocalization, 1), w);
  return Status::kOk;
}

bool decode_ext_position(const CrtpPacket& p, double position_m[3]) noexcept {
  ExtPositionWire w{};
  if (!is_port(p, Port::kLocalization, 0) || !read_wire(p, w)) return false;
  position_m[0] = w.x;
  position_m[1] = w.y;
  position_m[2] = w.z;
  return true;
}

bool decode_ext_pose(const CrtpPacket& p, double position_m[3], double quat_xyzw[4]) noexcept {
  ExtPoseWire w{};
  if (!is_port(p, Port::kLocalization, 1) || !read_wire(p, w) || w.type != kLocExtPose)
    return false;
  position_m[0] = w.x;
  position_m[1] = w.y;
  position_m[2] = w.z;
  quat_xyzw[0] = w.qx;
  quat_xyzw[1] = w.qy;
  quat_xyzw[2] = w.qz;
  quat_xyzw[3] = w.qw;
  return true;
}

void quaternion_from_euler(const double attitude_rad[3], double q[4]) noexcept {
  // q = q_z(yaw) * q_y(pitch) * q_x(roll), the quaternion of R = Rz Ry Rx.
  const double cr = std::cos(0.5 * attitude_rad[0]), sr = std::sin(0.5 * attitude_rad[0]);
  const double cp = std::cos(0.5 * attitude_rad[1]), sp = std::sin(0.5 * attitude_rad[1]);
  const double cy = std::cos(0.5 * attitude_rad[2]), sy = std::sin(0.5 * attitude_rad[2]);
  q[0] = sr * cp * cy - cr * sp * sy;
  q[1] = cr * sp * cy + sr * cp * sy;
  q[2] = cr * cp * sy - sr * sp * cy;
  q[3] = cr * cp * cy + sr * sp * sy;
  if (q[3] < 0.0)
    for (int i = 0; i < 4; ++i) q[i] = -q[i];
}

std::uint32_t compress_quaternion(const double q[4]) noexcept {
  int largest = 0;
  for (int i = 1; i < 4; ++i)
    if (std::fabs(q[i]) > std::fabs(q[largest])) largest = i;
  const double sign = q[largest] < 0.0 ? -1.0 : 1.0;  // -q is the same rotation
  std::uint32_t packed = static_cast<std::uint32_t>(largest);
  for (int i = 0; i < 4; ++i) {
    if (i == largest) continue;
    const double v = sign * q[i];
    long mag = std::lround(511.0 * std::fabs(v) / kSqrtHalf);
    if (mag > 511) mag = 511;  // only for a quaternion that is not normalised
    packed = (packed << 10) | (v < 0.0 ? 1u << 9 : 0u) | static_cast<std::uint32_t>(mag);
  }
  return packed;
}

void decompress_quaternion(std::uint32_t packed, double q[4]) noexcept {
  const int largest = static_cast<int>(packed >> 30);
  double sum_sq = 0.0;
  for (int i = 3; i >= 0; --i) {  // the last component sits in the lowest 10 bits
    if (i == largest) continue;
    const double mag = static_cast<double>(packed & 511u) / 511.0 * kSqrtHalf;
    q[i] = (packed & (1u << 9)) ? -mag : mag;
    sum_sq += mag * mag;
    packed >>= 10;
  }
  q[largest] = std::sqrt(sum_sq < 1.0 ? 1.0 - sum_sq : 0.0);
}

Status param_set_u8(std::string_view group, std::string_view name, std::uint8_t value,
                    CrtpPacket& out) noexcept {
  if (group.empty() || name.empty() || group.find('\0') != std::string_view::npos ||
      name.find('\0') != std::string_view::npos)
    return Status::kInvalidArgument;
  const std::size_t size = 1 + group.size() + 1 + name.size() + 1 + 2;
  if (size > static_cast<std::size_t>(kCrtpMaxPayload)) return Status::kInvalidArgument;
  CrtpPacket p;
  p.header = make_header(Port::kParam, 3);
  std::size_t n = 0;
  p.data[n++] = kParamSetByName;
  std::memcpy(p.data + n, group.data(), group.size());
  n += group.size();
  p.data[n++] = 0;
  std::memcpy(p.data + n, name.data(), name.size());
  n += name.size();
  p.data[n++] = 0;
  p.data[n++] = kParamTypeU8;
  p.data[n++] = value;
  p.size = static_cast<std::uint8_t>(n);
  out = p;
  return Status::kOk;
}

}  // namespace pi2rh::crtp
