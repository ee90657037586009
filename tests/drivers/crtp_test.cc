// The CRTP encoder against crazyflie-protocol.md: every example frame of the note byte for byte,
// the thrust map, signs and clamps from hand derivations, and encode -> decode round trips.
#include "drivers/crtp.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <string>

#include <doctest/doctest.h>

namespace pi2rh::crtp {
namespace {

// "3C 00 20 ..." : header then payload, as the note writes its frames.
std::string hex(const CrtpPacket& p) {
  std::string s;
  char b[4];
  std::snprintf(b, sizeof b, "%02X", p.header);
  s += b;
  for (int i = 0; i < p.size; ++i) {
    std::snprintf(b, sizeof b, " %02X", p.data[i]);
    s += b;
  }
  return s;
}

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = 180.0 / kPi;
// Float32 rounding, relative (round to nearest): 2^-24.
const double kF32 = std::ldexp(1.0, -24);
// One thrust unit at 0.12 N per motor: 4 x 0.12 / 65535 N (§5.4).
constexpr double kLsb = 0.48 / 65535.0;

Control ctl(double p, double q, double r, double f) {
  Control u;
  u[kCmdP] = static_cast<float>(p);
  u[kCmdQ] = static_cast<float>(q);
  u[kCmdR] = static_cast<float>(r);
  u[kThrust] = static_cast<float>(f);
  return u;
}

TEST_CASE("header byte: port, link bits, channel (§4.1) and null packets (§2.2)") {
  CHECK(make_header(Port::kSetpoint, 0) == 0x3C);
  CHECK(make_header(Port::kSetpointGeneric, 0) == 0x7C);
  CHECK(make_header(Port::kSetpointGeneric, 1) == 0x7D);
  CHECK(make_header(Port::kLocalization, 0) == 0x6C);
  CHECK(make_header(Port::kLocalization, 1) == 0x6D);
  CHECK(make_header(Port::kSupervisor, 1) == 0x9D);
  CHECK(make_header(Port::kPlatform, 0) == 0xDC);
  CHECK(make_header(Port::kParam, 3) == 0x2F);
  CHECK(make_header(Port::kSetpoint, 0, 0) == 0x30);  // the firmware's own headers: link bits 0
  CHECK(make_header(Port::kLink, 3, 2) == 0xFB);
  CHECK(header_port(0x2F) == 2);
  CHECK(header_channel(0x2F) == 3);
  CHECK(header_link_bits(0x2F) == 3);
  CHECK(header_link_bits(0x34) == 1);
  for (std::uint8_t h : {0xF3, 0xF7, 0xFB, 0xFF}) CHECK(is_null_header(h));
  for (std::uint8_t h : {0xF0, 0xF2, 0x33, 0x73, 0xE3}) CHECK_FALSE(is_null_header(h));
  CHECK(hex(null_packet()) == "FF");
}

TEST_CASE("the note's example frames, byte for byte") {
  // §5.1: roll 10, pitch field -5, yaw 0, thrust 30000.
  CHECK(hex(pack_rpyt({10.0f, -5.0f, 0.0f, 30000})) ==
        "3C 00 00 20 41 00 00 A0 C0 00 00 00 00 30 75");
  // §5.2: p 10, q 5, r 20 deg/s, thrust 30000: roll 10, pitch -5, yawrate +20, rate 1.
  CHECK(hex(pack_manual({10.0f, -5.0f, 20.0f, 30000, 1})) ==
        "7C 0B 00 00 20 41 00 00 A0 C0 00 00 A0 41 30 75 01");
  CHECK(hex(stop_setpoint()) == "7C 00");                               // §5.2 type 0
  CHECK(hex(notify_setpoint_stop()) == "7D 00 00 00 00 00");            // §5.3
  CHECK(hex(notify_setpoint_stop(0x01020304)) == "7D 00 04 03 02 01");  // u32 little-endian
  // §5.6.
  CHECK(hex(arm_request(true, SupervisorPath::kSupervisorPort)) == "9D 01 01");
  CHECK(hex(arm_request(false, SupervisorPath::kSupervisorPort)) == "9D 01 00");
  CHECK(hex(emergency_stop(SupervisorPath::kSupervisorPort)) == "9D 03");
  CHECK(hex(emergency_stop_watchdog(SupervisorPath::kSupervisorPort)) == "9D 04");
  CHECK(hex(arm_request(true, SupervisorPath::kLegacy)) == "DC 01 01");
  CHECK(hex(emergency_stop(SupervisorPath::kLegacy)) == "6D 03");
  CHECK(hex(emergency_stop_watchdog(SupervisorPath::kLegacy)) == "6D 04");
  // §6: ext position (1, -0.5, 0.25).
  CrtpPacket p;
  const double pos[3] = {1.0, -0.5, 0.25};
  REQUIRE(encode_ext_position(pos, p) == Status::kOk);
  CHECK(hex(p) == "6C 00 00 80 3F 00 00 00 BF 00 00 80 3E");
  // §7: SET_BY_NAME frames.
  REQUIRE(param_set_u8("flightmode", "stabModeRoll", 0, p) == Status::kOk);
  CHECK(p.size == 27);
  CHECK(hex(p) ==
        "2F 00 66 6C 69 67 68 74 6D 6F 64 65 00 73 74 61 62 4D 6F 64 65 52 6F 6C 6C 00 08 00");
  REQUIRE(param_set_u8("flightmode", "stabModePitch", 0, p) == Status::kOk);
  CHECK(p.size == 28);
  CHECK(hex(p) ==
        "2F 00 66 6C 69 67 68 74 6D 6F 64 65 00 73 74 61 62 4D 6F 64 65 50 69 74 63 68 00 08 00");
  REQUIRE(param_set_u8("stabilizer", "controller", 1, p) == Status::kOk);
  CHECK(hex(p) == "2F 00 73 74 61 62 69 6C 69 7A 65 72 00 63 6F 6E 74 72 6F 6C 6C 65 72 00 08 01");
  REQUIRE(param_set_u8("stabilizer", "estimator", 2, p) == Status::kOk);
  CHECK(hex(p) == "2F 00 73 74 61 62 69 6C 69 7A 65 72 00 65 73 74 69 6D 61 74 6F 72 00 08 02");
  // §6.3 sanity values: identity and yaw 0.5 rad.
  const double identity[4] = {0.0, 0.0, 0.0, 1.0};
  CHECK(compress_quaternion(identity) == 0xC0000000u);
  const double yaw_half[4] = {0.0, 0.0, std::sin(0.25), std::cos(0.25)};
  CHECK(compress_quaternion(yaw_half) == 0xC00000B3u);
}

TEST_CASE("packed ext pose: one item, millimetres and compressed quaternion (§6)") {
  // id E7, (1, -0.5, 0.25) m = 1000, -500, 250 mm = E8 03, 0C FE, FA 00; identity C0000000 LE.
  CrtpPacket p;
  const double pos[3] = {1.0, -0.5, 0.25}, att[3] = {0.0, 0.0, 0.0};
  REQUIRE(encode_ext_pose_packed(0xE7, pos, att, p) == Status::kOk);
  CHECK(hex(p) == "6D 09 E7 E8 03 0C FE FA 00 00 00 00 C0");
  const double far[3] = {0.0, 32.768, 0.0};  // 32768 mm: past int16
  CHECK(encode_ext_pose_packed(0xE7, far, att, p) == Status::kInvalidArgument);
  const double edge[3] = {0.0, -32.768, 32.767};
  CHECK(encode_ext_pose_packed(0xE7, edge, att, p) == Status::kOk);
  CHECK(hex(p) == "6D 09 E7 00 00 00 80 FF 7F 00 00 00 C0");
}

TEST_CASE("thrust: N to units and back, rounding and clamps (§5.1, §5.4)") {
  const ThrustScale s;  // 0.12 N per motor
  CHECK(s.full_scale_n() == doctest::Approx(0.48).epsilon(1e-15));
  // Hover of 29 g: 0.029 x 9.81 / 0.48 x 65535 = 38841.78 -> 38842 (the note: ~38 800).
  CHECK(thrust_to_units(0.029 * 9.81, s) == 38842);
  CHECK(thrust_to_units(0.48, s) == 65535);
  CHECK(thrust_to_units(1000.4 * kLsb, s) == 1000);
  CHECK(thrust_to_units(1000.6 * kLsb, s) == 1001);
  CHECK(thrust_to_units(0.0, s) == 0);
  CHECK(thrust_to_units(-0.1, s) == 0);
  CHECK(thrust_to_units(std::numeric_limits<double>::quiet_NaN(), s) == 0);
  CHECK(thrust_to_units(1.0, s) == 65535);
  CHECK(thrust_to_units(std::numeric_limits<double>::infinity(), s) == 65535);
  // Thrust upgrade kit, 0.18 N per motor: 0.288 N is 0.4 of 0.72 N = 26214 units.
  CHECK(thrust_to_units(0.288, ThrustScale{0.18}) == 26214);
  CHECK(units_to_thrust(65535, s) == doctest::Approx(0.48).epsilon(1e-15));
  CHECK(units_to_thrust(30000, s) == doctest::Approx(30000 * kLsb).epsilon(1e-15));
  // RPYT: below MIN_THRUST 1000 the firmware gives 0, above MAX_THRUST it caps at 60000.
  CHECK(rpyt_thrust_units(999.4 * kLsb, s) == 0);
  CHECK(rpyt_thrust_units(1000.4 * kLsb, s) == 1000);
  CHECK(rpyt_thrust_units(60000.4 * kLsb, s) == 60000);
  CHECK(rpyt_thrust_units(60001.0 * kLsb, s) == 60000);
  CHECK(rpyt_thrust_units(0.48, s) == 60000);
  CHECK(rpyt_thrust_units(-1.0, s) == 0);
}

TEST_CASE("signs: manual sends (p, -q, +r), RPYT (p, -q, -r), in deg/s (§5.1, §5.2)") {
  const ThrustScale s;
  const Control u = ctl(0.1, 0.2, -0.3, 0.25);
  const double p = static_cast<double>(u[kCmdP]) * kDeg;  // 5.7296 deg/s
  const double q = static_cast<double>(u[kCmdQ]) * kDeg;
  const double r = static_cast<double>(u[kCmdR]) * kDeg;
  // One float32 rounding of the degree value.
  const ManualFields m = manual_from_control(u, s);
  CHECK(m.roll == doctest::Approx(p).epsilon(kF32).scale(0));
  CHECK(m.pitch == doctest::Approx(-q).epsilon(kF32).scale(0));
  CHECK(m.yaw_rate == doctest::Approx(r).epsilon(kF32).scale(0));
  CHECK(m.rate == 1);
  CHECK(m.thrust == 34133);  // 0.25 / 0.48 x 65535 = 34132.8
  CHECK(m.roll > 5.7f);
  CHECK(m.pitch < -11.4f);
  CHECK(m.yaw_rate < -17.1f);
  const RpytFields y = rpyt_from_control(u, s);
  CHECK(y.roll == doctest::Approx(p).epsilon(kF32).scale(0));
  CHECK(y.pitch == doctest::Approx(-q).epsilon(kF32).scale(0));
  CHECK(y.yaw == doctest::Approx(-r).epsilon(kF32).scale(0));
  CHECK(y.yaw > 17.1f);
  CHECK(y.thrust == 34133);
}

TEST_CASE("encode_rate_setpoint: packets, and non-finite controls refused") {
  const ThrustScale s;
  CrtpPacket p;
  REQUIRE(encode_rate_setpoint(ctl(0, 0, 0, 0), RateSetpointFormat::kRpyt, s, p) == Status::kOk);
  CHECK(hex(p) == "3C 00 00 00 00 00 00 00 00 00 00 00 00 00 00");  // the unlocking zero packet
  REQUIRE(encode_rate_setpoint(ctl(0, 0, 0, 0.48), RateSetpointFormat::kManual, s, p) ==
          Status::kOk);
  CHECK(hex(p) == "7C 0B 00 00 00 00 00 00 00 00 00 00 00 00 FF FF 01");
  const float bad[] = {std::numeric_limits<float>::quiet_NaN(),
                       std::numeric_limits<float>::infinity(),
                       -std::numeric_limits<float>::infinity()};
  for (int i = 0; i < kControlDim; ++i) {
    for (float b : bad) {
      Control u = ctl(0.1, 0.1, 0.1, 0.2);
      u[i] = b;
      CrtpPacket untouched = stop_setpoint();
      CHECK(encode_rate_setpoint(u, RateSetpointFormat::kManual, s, untouched) ==
            Status::kNonFinite);
      CHECK(encode_rate_setpoint(u, RateSetpointFormat::kRpyt, s, untouched) == Status::kNonFinite);
      CHECK(hex(untouched) == "7C 00");
    }
  }
}

TEST_CASE("rate setpoints: encode -> decode round trips within the wire's quantization") {
  // Rates: float32 on the wire, then float32 in Control again: two roundings, <= 2^-23 relative
  // (plus double-rounding noise, far below). Thrust: half a unit, 3.66 uN, plus the float32
  // rounding of the decoded value (<= 0.48 x 2^-24 = 2.9e-8 N).
  const ThrustScale s;
  const double thrust_tol = 0.5 * kLsb + 0.48 * kF32;
  const Control cases[] = {ctl(0, 0, 0, 0),
                           ctl(1.5, -2.5, 0.75, 0.29),
                           ctl(-6.0, 6.0, -3.0, 0.1),
                           ctl(1e-4, -1e-5, 3e-6, 0.3333),
                           ctl(20.0, -20.0, 15.0, 0.47),
                           ctl(-0.01, 0.02, -0.03, 0.0102),
                           ctl(0.5, 0.5, 0.5, 0.005)};
  for (RateSetpointFormat fmt : {RateSetpointFormat::kManual, RateSetpointFormat::kRpyt}) {
    for (const Control& u : cases) {
      CrtpPacket p;
      REQUIRE(encode_rate_setpoint(u, fmt, s, p) == Status::kOk);
      CHECK(p.size == (fmt == RateSetpointFormat::kManual ? kManualPayload : kRpytPayload));
      Control d;
      REQUIRE(decode_rate_setpoint(p, fmt, s, d) == Status::kOk);
      for (int i = 0; i < 3; ++i) {
        const double tol = 2.0 * kF32 * std::fabs(u[i]) * (1.0 + 1e-6);
        CHECK(std::fabs(d[i] - u[i]) <= tol);
      }
      // RPYT: 0.47 N is past MAX_THRUST (60000 units = 0.43946 N), 0.005 N (683 units) below
      // MIN_THRUST (1000 units = 0.00732 N).
      double want = u[kThrust];
      if (fmt == RateSetpointFormat::kRpyt && want > 60000 * kLsb) want = 60000 * kLsb;
      if (fmt == RateSetpointFormat::kRpyt && want < 999.5 * kLsb) want = 0.0;
      CHECK(std::fabs(d[kThrust] - want) <= thrust_tol);
    }
  }
  // Clamped thrust decodes to the clamp: manual full scale 0.48 N, RPYT 60000 units = 0.43946 N.
  Control d;
  CrtpPacket p;
  REQUIRE(encode_rate_setpoint(ctl(0, 0, 0, 2.0), RateSetpointFormat::kManual, s, p) ==
          Status::kOk);
  REQUIRE(decode_rate_setpoint(p, RateSetpointFormat::kManual, s, d) == Status::kOk);
  CHECK(d[kThrust] == doctest::Approx(0.48).epsilon(kF32));
  REQUIRE(encode_rate_setpoint(ctl(0, 0, 0, 2.0), RateSetpointFormat::kRpyt, s, p) == Status::kOk);
  REQUIRE(decode_rate_setpoint(p, RateSetpointFormat::kRpyt, s, d) == Status::kOk);
  CHECK(d[kThrust] == doctest::Approx(60000 * kLsb).epsilon(kF32));
  REQUIRE(encode_rate_setpoint(ctl(0, 0, 0, -0.2), RateSetpointFormat::kManual, s, p) ==
          Status::kOk);
  REQUIRE(decode_rate_setpoint(p, RateSetpointFormat::kManual, s, d) == Status::kOk);
  CHECK(d[kThrust] == 0.0f);
}

TEST_CASE("decoders refuse what is not theirs") {
  const ThrustScale s;
  Control d = ctl(9, 9, 9, 9);
  CrtpPacket manual = pack_manual({1, 2, 3, 400, 1});
  CrtpPacket rpyt = pack_rpyt({1, 2, 3, 400});
  CHECK(decode_rate_setpoint(manual, RateSetpointFormat::kRpyt, s, d) == Status::kInvalidArgument);
  CHECK(decode_rate_setpoint(rpyt, RateSetpointFormat::kManual, s, d) == Status::kInvalidArgument);
  CHECK(decode_rate_setpoint(pack_manual({1, 2, 3, 400, 0}), RateSetpointFormat::kManual, s, d) ==
        Status::kInvalidArgument);  // angle mode
  CHECK(decode_rate_setpoint(pack_manual({1, 2, 3, 400, 2}), RateSetpointFormat::kManual, s, d) ==
        Status::kInvalidArgument);  // firmware compares == 1 (§5.2)
  CrtpPacket short_rpyt = rpyt;
  short_rpyt.size = kRpytPayload - 1;
  CHECK(decode_rate_setpoint(short_rpyt, RateSetpointFormat::kRpyt, s, d) ==
        Status::kInvalidArgument);
  CrtpPacket other_type = manual;
  other_type.data[0] = 10;
  CHECK(decode_rate_setpoint(other_type, RateSetpointFormat::kManual, s, d) ==
        Status::kInvalidArgument);
  CrtpPacket other_channel = rpyt;
  other_channel.header = make_header(Port::kSetpoint, 1);
  CHECK(decode_rate_setpoint(other_channel, RateSetpointFormat::kRpyt, s, d) ==
        Status::kInvalidArgument);
  CHECK(d[0] == 9.0f);  // untouched
  // Link bits do not matter (a safelink radio rewrites them).
  CrtpPacket relinked = rpyt;
  relinked.header = make_header(Port::kSetpoint, 0, 0b10);
  CHECK(decode_rate_setpoint(relinked, RateSetpointFormat::kRpyt, s, d) == Status::kOk);
  double pos[3] = {7, 7, 7}, q[4];
  CHECK_FALSE(decode_ext_position(rpyt, pos));
  CHECK_FALSE(decode_ext_pose(emergency_stop(SupervisorPath::kLegacy), pos, q));
  CHECK(pos[0] == 7.0);
}

TEST_CASE("ext position and pose: round trips and the quaternion of Z-Y-X Euler angles") {
  CrtpPacket p;
  const double pos[3] = {1.25, -3.5, 0.8};
  double out[3];
  REQUIRE(encode_ext_position(pos, p) == Status::kOk);
  REQUIRE(decode_ext_position(p, out));
  for (int i = 0; i < 3; ++i) CHECK(out[i] == doctest::Approx(pos[i]).epsilon(kF32));
  const double nan_pos[3] = {0.0, std::numeric_limits<double>::quiet_NaN(), 0.0};
  CHECK(encode_ext_position(nan_pos, p) == Status::kNonFinite);

  // Single-axis cases: q = (sin(a/2) e_axis, cos(a/2)).
  double q[4];
  const double roll[3] = {kPi / 2, 0, 0};
  quaternion_from_euler(roll, q);
  CHECK(q[0] == doctest::Approx(std::sqrt(0.5)));
  CHECK(q[3] == doctest::Approx(std::sqrt(0.5)));
  CHECK(q[1] == doctest::Approx(0.0));
  const double pitch[3] = {0, 0.3, 0};
  quaternion_from_euler(pitch, q);
  CHECK(q[1] == doctest::Approx(std::sin(0.15)));
  CHECK(q[3] == doctest::Approx(std::cos(0.15)));
  // Combined: the rotated body x axis must be R e_x = (c_psi c_th, s_psi c_th, -s_th) and the body
  // y axis R e_y's z component c_th s_phi (R = Rz Ry Rx), computed here from q by a second route.
  const double att[3] = {0.4, -0.7, 2.1};
  quaternion_from_euler(att, q);
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  CHECK(x * x + y * y + z * z + w * w == doctest::Approx(1.0).epsilon(1e-14));
  CHECK(1 - 2 * (y * y + z * z) == doctest::Approx(std::cos(2.1) * std::cos(-0.7)));
  CHECK(2 * (x * y + w * z) == doctest::Approx(std::sin(2.1) * std::cos(-0.7)));
  CHECK(2 * (x * z - w * y) == doctest::Approx(-std::sin(-0.7)));
  CHECK(2 * (y * z + w * x) == doctest::Approx(std::cos(-0.7) * std::sin(0.4)));

  double pq[3], qq[4];
  REQUIRE(encode_ext_pose(pos, att, p) == Status::kOk);
  CHECK(p.header == 0x6D);
  CHECK(p.size == kExtPosePayload);
  REQUIRE(decode_ext_pose(p, pq, qq));
  for (int i = 0; i < 3; ++i) CHECK(pq[i] == doctest::Approx(pos[i]).epsilon(kF32));
  for (int i = 0; i < 4; ++i) CHECK(qq[i] == doctest::Approx(q[i]).epsilon(kF32));
  const double nan_att[3] = {0.0, 0.0, std::numeric_limits<double>::infinity()};
  CHECK(encode_ext_pose(pos, nan_att, p) == Status::kNonFinite);
}

TEST_CASE("quaternion compression round trip within its 9-bit quantization (§6.3)") {
  // Small components: half a step of sqrt(1/2)/511 = 6.92e-4. The largest is rebuilt from
  // 1 - sum of squares: its error is at most d(sum)/(2 q_max) with q_max >= 1/2 and
  // d(sum) <= 3 (2 x 0.7071 x 6.92e-4 + 6.92e-4^2), i.e. 2.94e-3.
  const double small_tol = 0.5 * std::sqrt(0.5) / 511.0 + 1e-12;
  const double big_tol = 3.0 * (2.0 * std::sqrt(0.5) * small_tol + small_tol * small_tol);
  const double atts[][3] = {{0.1, 0.2, 0.3}, {-2.0, 0.5, 3.0}, {3.1, -1.2, -0.4}, {0, 0, kPi}};
  for (const auto& a : atts) {
    double q[4], d[4];
    quaternion_from_euler(a, q);
    decompress_quaternion(compress_quaternion(q), d);
    int largest = 0;
    for (int i = 1; i < 4; ++i)
      if (std::fabs(q[i]) > std::fabs(q[largest])) largest = i;
    const double sign = q[largest] < 0 ? -1.0 : 1.0;  // the largest comes back positive
    for (int i = 0; i < 4; ++i)
      CHECK(std::fabs(d[i] - sign * q[i]) <= (i == largest ? big_tol : small_tol));
  }
  // A negative largest component is made positive (same rotation): -identity -> identity.
  const double neg[4] = {0.0, 0.0, 0.0, -1.0};
  CHECK(compress_quaternion(neg) == 0xC0000000u);
  // Sign bits: (x, y, z, w) = (-0.5, 0.5, -0.5, 0.5): largest |.| ties, index 0 wins; q0 < 0 so
  // all flip: y -> -0.5 (sign 1), z -> 0.5, w -> -0.5 (sign 1); mag = round(511 x 0.5/0.7071) =
  // 361.
  const double mixed[4] = {-0.5, 0.5, -0.5, 0.5};
  const std::uint32_t m = 361;
  CHECK(compress_quaternion(mixed) == ((((0u << 10 | 512u | m) << 10) | m) << 10 | 512u | m));
}

TEST_CASE("param_set_u8 refuses names it cannot frame") {
  CrtpPacket p = stop_setpoint();
  CHECK(param_set_u8("", "x", 0, p) == Status::kInvalidArgument);
  CHECK(param_set_u8("g", "", 0, p) == Status::kInvalidArgument);
  CHECK(param_set_u8(std::string_view("a\0b", 3), "x", 0, p) == Status::kInvalidArgument);
  // 1 + (12+1) + (12+1) + 2 = 29 fits; one byte more (30 + 1) does not.
  CHECK(param_set_u8("abcdefghijkl", "abcdefghijkl", 7, p) == Status::kOk);
  CHECK(p.size == 29);
  CHECK(param_set_u8("abcdefghijkl", "abcdefghijklm", 7, p) == Status::kOk);
  CHECK(p.size == 30);
  CHECK(param_set_u8("abcdefghijkl", "abcdefghijklmn", 7, p) == Status::kInvalidArgument);
  CHECK(p.size == 30);  // untouched
}

}  // namespace
}  // namespace pi2rh::crtp
