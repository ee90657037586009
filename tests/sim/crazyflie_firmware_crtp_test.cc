// The key test: the CRTP setpoints the station sends (drivers/crtp.h) decode, byte for
// byte, in the firmware model (sim/crazyflie_firmware.h, an independent decoder) to the commands
// the station meant, within the wire's quantization.
//
// Quantization, derived by hand:
//   rates: the station computes d = u * 180/pi in double (relative error <= 2^-53) and sends
//     f = float(d) (|f - d| <= 2^-24 |d|, round to nearest); the firmware model computes
//     f * pi/180 in double (<= 2^-53), and the two double constants are inverse to within 2^-52.
//     So |decoded - u| <= (2^-24 + 2^-50) |u|.
//   thrust: units = round(F / LSB), LSB = 4 x 0.12 / 65535 N = 7.324 uN, decoded units x LSB:
//     |decoded - F_clamped| <= LSB / 2 (+ double rounding, ~1e-16 N), where F_clamped is F
//     clamped to [0, 65535 LSB] (manual) or, for RPYT, 0 below 999.5 LSB (units < 1000) and
//     60000 LSB above 60000 LSB.
//   A clamped thrust of 0 means motors off (thrust 0 resets the controller, §5.4).
#include <cmath>
#include <initializer_list>

#include <doctest/doctest.h>

#include "drivers/crtp.h"
#include "sim/crazyflie_firmware.h"

namespace pi2rh {
namespace {

constexpr double kLsb = 0.48 / 65535.0;
const double kRateRel = std::ldexp(1.0, -24) + std::ldexp(1.0, -50);

Control ctl(double p, double q, double r, double f) {
  Control u;
  u[kCmdP] = static_cast<float>(p);
  u[kCmdQ] = static_cast<float>(q);
  u[kCmdR] = static_cast<float>(r);
  u[kThrust] = static_cast<float>(f);
  return u;
}

// Negative rates, tiny and large rates, hover, full scale, past full scale, negative thrust, and
// thrust below RPYT's MIN_THRUST (0.005 N = 683 units) or past its MAX_THRUST (0.45 N).
const Control kCases[] = {
    ctl(0.5, -0.3, 1.2, 0.029 * 9.81), ctl(-6.0, 6.0, -3.0, 0.1),     ctl(20.0, -20.0, 10.0, 0.45),
    ctl(1e-6, -1e-6, 1e-6, 0.3),       ctl(-0.01, 0.02, -0.03, 0.48), ctl(3.0, 3.0, 3.0, 0.6),
    ctl(-2.0, 1.0, 0.5, -0.1),         ctl(0.7, -0.7, 0.7, 0.005),    ctl(0.0, 0.0, 0.0, 0.25),
    ctl(-1.25, -2.5, -0.125, 0.0102),
};

double manual_thrust(double f) { return f < 0.0 ? 0.0 : (f > 0.48 ? 0.48 : f); }
double rpyt_thrust(double f) {
  if (f < 999.5 * kLsb) return 0.0;
  return f > 60000 * kLsb ? 60000 * kLsb : f;
}

void check_meant(const FirmwareCommand& c, const Control& u, double want_thrust_n) {
  INFO("u = (" << u[0] << ", " << u[1] << ", " << u[2] << ", " << u[3] << ")");
  if (want_thrust_n == 0.0) {
    CHECK(c.output == FwOutput::kMotorsOff);
    return;
  }
  REQUIRE(c.is_rate_command());
  for (int i = 0; i < 3; ++i) CHECK(std::fabs(c.value[i] - u[i]) <= kRateRel * std::fabs(u[i]));
  CHECK(std::fabs(c.thrust_n - want_thrust_n) <= 0.5 * kLsb * (1.0 + 1e-9));
}

TEST_CASE("manual setpoints (firmware 2026.08) decode to the Controls the station meant") {
  CrazyflieFirmware fw;
  REQUIRE(fw.configure(CrazyflieFirmwareConfig{}) == Status::kOk);
  fw.reset(0);
  const crtp::ThrustScale scale;
  TimeNs t = 0;
  for (std::uint8_t link_bits : {0b11, 0b00, 0b10}) {  // a safelink radio rewrites them (§2.4)
    for (const Control& u : kCases) {
      CrtpPacket p;
      REQUIRE(crtp::encode_rate_setpoint(u, crtp::RateSetpointFormat::kManual, scale, p) ==
              Status::kOk);
      p.header = static_cast<std::uint8_t>((p.header & 0xF3) | (link_bits << 2));
      t += 10 * kNsPerMs;
      REQUIRE(fw.receive(t, p).kind == FwPacketKind::kManual);
      check_meant(fw.command(), u, manual_thrust(u[kThrust]));
    }
  }
  CHECK(fw.supervisor_state() == FwSupervisorState::kFlying);
}

TEST_CASE("RPYT setpoints (firmware 2025.06, rate mode) decode to the Controls the station meant") {
  CrazyflieFirmwareConfig cfg;
  cfg.version_yyyymm = 202506;  // before the manual setpoint: the legacy path
  CrazyflieFirmware fw;
  REQUIRE(fw.configure(cfg) == Status::kOk);
  fw.reset(0);
  const crtp::ThrustScale scale;
  // Set-up as the station does it: rate mode for roll and pitch, then one all-zero packet.
  TimeNs t = 0;
  for (const char* name : {"stabModeRoll", "stabModePitch"}) {
    CrtpPacket p;
    REQUIRE(crtp::param_set_u8("flightmode", name, 0, p) == Status::kOk);
    const FirmwareRx rx = fw.receive(t, p);
    REQUIRE(rx.has_reply);
    CHECK(rx.reply.data[rx.reply.size - 1] == 0);
  }
  CrtpPacket p;
  REQUIRE(crtp::encode_rate_setpoint(Control{}, crtp::RateSetpointFormat::kRpyt, scale, p) ==
          Status::kOk);
  fw.receive(t, p);
  REQUIRE_FALSE(fw.thrust_locked());
  for (const Control& u : kCases) {
    REQUIRE(crtp::encode_rate_setpoint(u, crtp::RateSetpointFormat::kRpyt, scale, p) ==
            Status::kOk);
    t += 10 * kNsPerMs;
    REQUIRE(fw.receive(t, p).kind == FwPacketKind::kRpyt);
    check_meant(fw.command(), u, rpyt_thrust(u[kThrust]));
  }
}

TEST_CASE("without the set-up the same RPYT bytes mean something else") {
  // A check that the round trip above depends on what it claims: default angle modes, and the
  // thrust lock at boot without the zero packet.
  CrazyflieFirmwareConfig cfg;
  cfg.version_yyyymm = 202506;
  CrazyflieFirmware fw;
  REQUIRE(fw.configure(cfg) == Status::kOk);
  fw.reset(0);
  CrtpPacket p;
  const Control u = ctl(0.5, -0.3, 1.2, 0.3);
  REQUIRE(crtp::encode_rate_setpoint(u, crtp::RateSetpointFormat::kRpyt, crtp::ThrustScale{}, p) ==
          Status::kOk);
  fw.receive(0, p);
  CHECK(fw.command().output == FwOutput::kMotorsOff);  // locked
  CrtpPacket zero;
  REQUIRE(crtp::encode_rate_setpoint(Control{}, crtp::RateSetpointFormat::kRpyt,
                                     crtp::ThrustScale{}, zero) == Status::kOk);
  fw.receive(kNsPerMs, zero);
  fw.receive(2 * kNsPerMs, p);
  const FirmwareCommand c = fw.command();
  CHECK(c.output == FwOutput::kSetpoint);
  CHECK(c.mode[0] == FwAxisMode::kAngle);  // 0.5 rad/s read as 28.6 degrees of roll
  CHECK(c.value[0] == doctest::Approx(0.5).epsilon(1e-6));
}

}  // namespace
}  // namespace pi2rh
