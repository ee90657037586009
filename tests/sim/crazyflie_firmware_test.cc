// The firmware model's transitions, each against values worked out by hand from
// crazyflie-protocol.md. Packets are built with drivers/crtp.h's field packers (whose bytes are
// checked against the note in tests/drivers/crtp_test.cc) or written out as bytes.
#include "sim/crazyflie_firmware.h"

#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <numbers>
#include <string>

#include <doctest/doctest.h>

#include "drivers/crtp.h"

namespace pi2rh {
namespace {

constexpr TimeNs ms(std::int64_t v) { return v * kNsPerMs; }
double deg(double d) { return d * std::numbers::pi / 180.0; }
// N per thrust unit at 0.12 N per motor: 4 x 0.12 / 65535 (§5.4).
constexpr double kLsb = 0.48 / 65535.0;
constexpr double kTight = 1e-12;  // double arithmetic on float-exact inputs

CrtpPacket rpyt(float roll, float pitch, float yaw, std::uint16_t thrust) {
  return crtp::pack_rpyt({roll, pitch, yaw, thrust});
}
CrtpPacket manual(float roll, float pitch, float yaw_rate, std::uint16_t thrust,
                  std::uint8_t rate = 1) {
  return crtp::pack_manual({roll, pitch, yaw_rate, thrust, rate});
}
CrtpPacket bytes(std::uint8_t header, std::initializer_list<std::uint8_t> data) {
  CrtpPacket p;
  p.header = header;
  for (std::uint8_t b : data) p.data[p.size++] = b;
  return p;
}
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

CrazyflieFirmware boot(CrazyflieFirmwareConfig c = {}) {
  CrazyflieFirmware fw;
  REQUIRE(fw.configure(c) == Status::kOk);
  fw.reset(0);
  return fw;
}
CrazyflieFirmwareConfig version(int yyyymm) {
  CrazyflieFirmwareConfig c;
  c.version_yyyymm = yyyymm;
  return c;
}

void go(CrazyflieFirmware& fw, TimeNs t) { REQUIRE(fw.advance_to(t) == Status::kOk); }

void check_off(const FirmwareCommand& c) {
  CHECK(c.output == FwOutput::kMotorsOff);
  CHECK(c.thrust_n == 0.0);
}
void check_level(const FirmwareCommand& c, double thrust_n) {
  CHECK(c.output == FwOutput::kLevelOut);
  CHECK(c.mode[0] == FwAxisMode::kAngle);
  CHECK(c.mode[1] == FwAxisMode::kAngle);
  CHECK(c.mode[2] == FwAxisMode::kRate);
  for (double v : c.value) CHECK(v == 0.0);
  CHECK(c.thrust_n == doctest::Approx(thrust_n).epsilon(kTight));
}
void check_rates(const FirmwareCommand& c, double p, double q, double r, double thrust_n) {
  REQUIRE(c.is_rate_command());
  CHECK(c.value[0] == doctest::Approx(p).epsilon(kTight));
  CHECK(c.value[1] == doctest::Approx(q).epsilon(kTight));
  CHECK(c.value[2] == doctest::Approx(r).epsilon(kTight));
  CHECK(c.thrust_n == doctest::Approx(thrust_n).epsilon(kTight));
}
void set_param(CrazyflieFirmware& fw, TimeNs t, const char* group, const char* name,
               std::uint8_t v) {
  CrtpPacket p;
  REQUIRE(crtp::param_set_u8(group, name, v, p) == Status::kOk);
  const FirmwareRx rx = fw.receive(t, p);
  REQUIRE(rx.kind == FwPacketKind::kParamSet);
  REQUIRE(rx.has_reply);
  CHECK(rx.reply.data[rx.reply.size - 1] == 0);
}
// Streams manual setpoints (p = 1 deg/s, thrust 30000) every 100 ms over [from, to].
void stream_manual(CrazyflieFirmware& fw, TimeNs from, TimeNs to, std::uint16_t thrust = 30000) {
  for (TimeNs t = from; t <= to; t += ms(100)) fw.receive(t, manual(1, 0, 0, thrust));
}

const double kT30000 = 30000 * kLsb;  // 0.21973 N

TEST_CASE("boot: nothing commanded, priority DISABLE, thrust locked, default modes") {
  CrazyflieFirmware fw = boot();
  check_off(fw.command());
  CHECK(fw.priority() == 0);
  CHECK(fw.thrust_locked());
  CHECK(fw.armed());  // auto-arming on CF2 (§5.6)
  CHECK(fw.stab_mode(0) == FwAxisMode::kAngle);
  CHECK(fw.stab_mode(1) == FwAxisMode::kAngle);
  CHECK(fw.stab_mode(2) == FwAxisMode::kRate);
  CHECK(fw.advance_to(ms(10000)) == Status::kOk);
  CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);  // a landed vehicle never locks
  check_off(fw.command());
}

TEST_CASE("RPYT thrust lock: released only by a zero-thrust packet (§5.1)") {
  CrazyflieFirmware fw = boot();
  CHECK(fw.receive(0, rpyt(0, 0, 0, 30000)).kind == FwPacketKind::kRpyt);
  CHECK(fw.priority() == CrazyflieFirmware::kPriorityCrtp);
  CHECK(fw.thrust_locked());
  check_off(fw.command());
  fw.receive(ms(10), rpyt(0, 0, 0, 30000));  // priority is CRTP now, but the lock holds
  check_off(fw.command());
  fw.receive(ms(15), rpyt(0, 0, 0, 1));  // only exactly 0 releases it, not "below MIN_THRUST"
  CHECK(fw.thrust_locked());
  fw.receive(ms(20), rpyt(0, 0, 0, 0));
  CHECK_FALSE(fw.thrust_locked());
  check_off(fw.command());  // thrust 0
  fw.receive(ms(30), rpyt(0, 0, 0, 30000));
  CHECK(fw.command().output == FwOutput::kSetpoint);
  CHECK(fw.command().thrust_n == doctest::Approx(kT30000).epsilon(kTight));

  SUBCASE("clamps: below 1000 is 0, above 60000 is 60000") {
    fw.receive(ms(40), rpyt(0, 0, 0, 999));
    check_off(fw.command());
    fw.receive(ms(50), rpyt(0, 0, 0, 1000));
    CHECK(fw.command().thrust_n == doctest::Approx(1000 * kLsb).epsilon(kTight));
    fw.receive(ms(60), rpyt(0, 0, 0, 60000));
    CHECK(fw.command().thrust_n == doctest::Approx(60000 * kLsb).epsilon(kTight));
    fw.receive(ms(70), rpyt(0, 0, 0, 65535));
    CHECK(fw.command().thrust_n == doctest::Approx(60000 * kLsb).epsilon(kTight));
  }
}

TEST_CASE("RPYT modes and signs follow flightmode.stabMode* (§5.1, §7)") {
  CrazyflieFirmware fw = boot();
  fw.receive(0, rpyt(0, 0, 0, 0));
  // Defaults: roll/pitch angles (phi = field, theta = -field), yaw rate inverted (r = -field).
  fw.receive(ms(10), rpyt(10, -5, 20, 30000));
  FirmwareCommand c = fw.command();
  REQUIRE(c.output == FwOutput::kSetpoint);
  CHECK(c.mode[0] == FwAxisMode::kAngle);
  CHECK(c.mode[1] == FwAxisMode::kAngle);
  CHECK(c.mode[2] == FwAxisMode::kRate);
  CHECK(c.value[0] == doctest::Approx(deg(10)).epsilon(kTight));
  CHECK(c.value[1] == doctest::Approx(deg(5)).epsilon(kTight));
  CHECK(c.value[2] == doctest::Approx(deg(-20)).epsilon(kTight));

  // The param's reply: the request up to name\0, then result 0 (§7).
  CrtpPacket req;
  REQUIRE(crtp::param_set_u8("flightmode", "stabModeRoll", 0, req) == Status::kOk);
  const FirmwareRx rx = fw.receive(ms(20), req);
  REQUIRE(rx.has_reply);
  CHECK(hex(rx.reply) ==
        "23 00 66 6C 69 67 68 74 6D 6F 64 65 00 73 74 61 62 4D 6F 64 65 52 6F 6C 6C 00 00");
  set_param(fw, ms(30), "flightmode", "stabModePitch", 0);
  CHECK(fw.stab_mode(0) == FwAxisMode::kRate);
  CHECK(fw.stab_mode(1) == FwAxisMode::kRate);
  // The held setpoint was decoded under the old modes and stays so until the next packet.
  CHECK(fw.command().mode[0] == FwAxisMode::kAngle);
  fw.receive(ms(40), rpyt(10, -5, 20, 30000));
  check_rates(fw.command(), deg(10), deg(5), deg(-20), kT30000);

  set_param(fw, ms(50), "flightmode", "stabModeYaw", 1);  // yaw angle: not inverted
  fw.receive(ms(60), rpyt(10, -5, 20, 30000));
  c = fw.command();
  CHECK(c.mode[2] == FwAxisMode::kAngle);
  CHECK(c.value[2] == doctest::Approx(deg(20)).epsilon(kTight));
}

TEST_CASE("param service: stored values, ENOENT, EINVAL, malformed") {
  CrazyflieFirmware fw = boot();
  set_param(fw, 0, "stabilizer", "controller", 1);
  set_param(fw, 0, "stabilizer", "estimator", 2);
  CHECK(fw.param_controller() == 1);
  CHECK(fw.param_estimator() == 2);
  CrtpPacket p;
  REQUIRE(crtp::param_set_u8("flightmode", "nosuch", 0, p) == Status::kOk);
  FirmwareRx rx = fw.receive(0, p);
  REQUIRE(rx.has_reply);
  CHECK(rx.reply.data[rx.reply.size - 1] == 2);  // ENOENT
  REQUIRE(crtp::param_set_u8("flightmode", "stabModeRoll", 0, p) == Status::kOk);
  p.data[p.size - 2] = 0x09;  // uint16 type for a uint8 param
  rx = fw.receive(0, p);
  REQUIRE(rx.has_reply);
  CHECK(rx.reply.data[rx.reply.size - 1] == 22);      // EINVAL
  CHECK(fw.stab_mode(0) == FwAxisMode::kAngle);       // unchanged
  rx = fw.receive(0, bytes(0x2F, {0x00, 'a', 'b'}));  // no NUL after the group
  CHECK(rx.kind == FwPacketKind::kMalformed);
  CHECK_FALSE(rx.has_reply);
  REQUIRE(crtp::param_set_u8("flightmode", "stabModeRoll", 0, p) == Status::kOk);
  p.size -= 1;  // no value byte
  CHECK(fw.receive(0, p).kind == FwPacketKind::kMalformed);
  CHECK(fw.stab_mode(0) == FwAxisMode::kAngle);
}

TEST_CASE("manual setpoint (type 11): rates, standard yaw sign, thrust as-is (§5.2)") {
  CrazyflieFirmware fw = boot();  // priority DISABLE: no zero packet needed for type 11
  CHECK(fw.receive(0, manual(10, -5, 20, 30000)).kind == FwPacketKind::kManual);
  check_rates(fw.command(), deg(10), deg(5), deg(20), kT30000);
  fw.receive(ms(10), manual(0, 0, 0, 500));  // no 1000 floor
  CHECK(fw.command().thrust_n == doctest::Approx(500 * kLsb).epsilon(kTight));
  fw.receive(ms(20), manual(0, 0, 0, 65535));  // no 60000 cap
  CHECK(fw.command().thrust_n == doctest::Approx(0.48).epsilon(kTight));
  for (std::uint8_t flag : {0, 2}) {  // anything but 1: roll/pitch angles
    fw.receive(ms(30), manual(10, -5, 20, 30000, flag));
    const FirmwareCommand c = fw.command();
    CHECK(c.mode[0] == FwAxisMode::kAngle);
    CHECK(c.mode[1] == FwAxisMode::kAngle);
    CHECK(c.mode[2] == FwAxisMode::kRate);
    CHECK(c.value[1] == doctest::Approx(deg(5)).epsilon(kTight));
    CHECK(c.value[2] == doctest::Approx(deg(20)).epsilon(kTight));
  }
  // The RPYT lock is the RPYT decoder's: still engaged from boot, so RPYT thrust stays 0.
  CHECK(fw.thrust_locked());
  fw.receive(ms(40), rpyt(0, 0, 0, 30000));
  check_off(fw.command());

  CrazyflieFirmware old = boot(version(202506));  // before 2025.09: unknown type
  CHECK(old.receive(0, manual(10, -5, 20, 30000)).kind == FwPacketKind::kUnsupported);
  CHECK(old.count(FwPacketKind::kUnsupported) == 1);
  check_off(old.command());
}

TEST_CASE("stop setpoint: motors off, watchdog fed, not latching (§5.2)") {
  CrazyflieFirmware fw = boot();
  fw.receive(0, manual(1, 0, 0, 30000));
  CHECK(fw.receive(ms(100), crtp::stop_setpoint()).kind == FwPacketKind::kStop);
  check_off(fw.command());
  fw.receive(ms(200), manual(1, 0, 0, 30000));
  CHECK(fw.command().output == FwOutput::kSetpoint);
  for (TimeNs t = ms(300); t <= ms(5000); t += ms(100)) fw.receive(t, crtp::stop_setpoint());
  CHECK(fw.advance_to(ms(9000)) == Status::kOk);
  // Last thrust at the tick at 280 ms: flying ended at the 2280 ms tick; fed until 5000 ms.
  CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);
}

TEST_CASE(
    "supervisor (>= 2023.06): level-out after 500 ms, back on a fresh setpoint, lock at 2 s") {
  // Ticks every 40 ms from boot at 0; a packet at a tick's instant comes after that tick.
  CrazyflieFirmware fw = boot();
  fw.receive(0, manual(10, -5, 20, 30000));
  CHECK(fw.command_at(ms(39)).output == FwOutput::kSetpoint);
  CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);
  go(fw, ms(40));  // motors running at a tick: flying
  CHECK(fw.supervisor_state() == FwSupervisorState::kFlying);
  CHECK(fw.command_at(ms(519)).output == FwOutput::kSetpoint);  // 480 ms tick: age 480
  check_level(fw.command_at(ms(520)), kT30000);                 // 520 ms tick: age 520 > 500
  CHECK(fw.supervisor_state() == FwSupervisorState::kWarningLevelOut);
  fw.receive(ms(600), manual(10, -5, 20, 30000));
  check_level(fw.command_at(ms(639)), kT30000);  // still levelling until the next tick
  check_rates(fw.command_at(ms(640)), deg(10), deg(5), deg(20), kT30000);
  CHECK(fw.supervisor_state() == FwSupervisorState::kFlying);
  CHECK(fw.command_at(ms(1119)).output == FwOutput::kSetpoint);
  check_level(fw.command_at(ms(1120)), kT30000);  // age 520
  check_level(fw.command_at(ms(2639)), kT30000);  // 2600 ms tick: age 2000, not > 2000
  check_off(fw.command_at(ms(2640)));             // age 2040: locked
  CHECK(fw.supervisor_state() == FwSupervisorState::kLocked);
  CHECK(fw.lock_reason() == FwLockReason::kSetpointTimeout);
  CHECK(fw.receive(ms(3000), manual(10, -5, 20, 30000)).kind == FwPacketKind::kManual);
  check_off(fw.command_at(ms(10000)));  // reboot required
  fw.reset(ms(20000));
  fw.receive(ms(20000), manual(10, -5, 20, 30000));
  CHECK(fw.command().output == FwOutput::kSetpoint);
  CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);
}

TEST_CASE("supervisor: the level-out limit is strict (age > 500 ms)") {
  CrazyflieFirmware fw = boot();
  fw.receive(ms(20), manual(1, 0, 0, 30000));
  CHECK(fw.command_at(ms(559)).output == FwOutput::kSetpoint);  // 520 ms tick: age exactly 500
  check_level(fw.command_at(ms(560)), kT30000);
  check_level(fw.command_at(ms(2039)), kT30000);  // 2000 ms tick: age 1980
  check_off(fw.command_at(ms(2040)));             // age 2020; for age exactly 2000 see above
}

TEST_CASE("landing: silence right after zero thrust locks; 2 s of zero thrust first does not") {
  SUBCASE("silence after the first zero-thrust packet") {
    CrazyflieFirmware fw = boot();
    stream_manual(fw, 0, ms(900));
    fw.receive(ms(1000), manual(0, 0, 0, 0));  // after the 1000 ms tick, which saw thrust
    check_off(fw.command());
    go(fw, ms(1519));
    CHECK(fw.supervisor_state() == FwSupervisorState::kFlying);
    go(fw, ms(1520));  // age 520, still "flying" (last thrust tick 1000, < 2 s ago)
    CHECK(fw.supervisor_state() == FwSupervisorState::kWarningLevelOut);
    check_off(fw.command());  // levelling with the kept thrust, 0
    go(fw, ms(3039));
    CHECK(fw.supervisor_state() == FwSupervisorState::kWarningLevelOut);
    go(fw, ms(3040));  // age 2040
    CHECK(fw.supervisor_state() == FwSupervisorState::kLocked);
  }
  SUBCASE("zero thrust streamed until flying ends") {
    CrazyflieFirmware fw = boot();
    stream_manual(fw, 0, ms(900));
    stream_manual(fw, ms(1000), ms(2900), 0);
    go(fw, ms(2999));
    CHECK(fw.supervisor_state() == FwSupervisorState::kFlying);
    go(fw, ms(3000));  // 2000 ms since the last thrust tick (1000): not flying
    CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);
    go(fw, ms(20000));
    CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);
  }
}

TEST_CASE("notify-stop: priority relaxed, the idle high-level commander holds the motors off") {
  CrazyflieFirmware fw = boot();
  stream_manual(fw, 0, ms(500));
  CHECK(fw.receive(ms(550), crtp::notify_setpoint_stop()).kind == FwPacketKind::kNotifyStop);
  CHECK(fw.priority() == CrazyflieFirmware::kPriorityLowest);
  check_off(fw.command());
  go(fw, ms(2519));  // last thrust tick 520
  CHECK(fw.supervisor_state() == FwSupervisorState::kFlying);
  go(fw, ms(2520));
  CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);
  go(fw, ms(10000));
  CHECK(fw.supervisor_state() == FwSupervisorState::kLanded);  // fed: no lock
  fw.receive(ms(10000), manual(10, -5, 20, 30000));            // CRTP takes over again
  check_rates(fw.command(), deg(10), deg(5), deg(20), kT30000);
  CHECK(fw.priority() == CrazyflieFirmware::kPriorityCrtp);

  // RPYT after a notify-stop: priority 1 is not DISABLE, so the thrust does not re-lock.
  CrazyflieFirmware r = boot();
  r.receive(0, rpyt(0, 0, 0, 0));
  r.receive(ms(10), rpyt(0, 0, 0, 30000));
  r.receive(ms(20), crtp::notify_setpoint_stop());
  r.receive(ms(30), rpyt(0, 0, 0, 30000));
  CHECK_FALSE(r.thrust_locked());
  CHECK(r.command().thrust_n == doctest::Approx(kT30000).epsilon(kTight));
}

TEST_CASE("firmware before 2023.06: level at 500 ms, off at 2 s, no lock; DISABLE re-locks RPYT") {
  CrazyflieFirmware fw = boot(version(202302));
  fw.receive(0, rpyt(0, 0, 0, 0));
  fw.receive(ms(10), rpyt(0, 0, 0, 30000));
  CHECK(fw.command_at(ms(510)).output == FwOutput::kSetpoint);  // age 500: not > 500
  check_level(fw.command_at(ms(511)), kT30000);
  check_level(fw.command_at(ms(2010)), kT30000);
  check_off(fw.command_at(ms(2011)));  // the null setpoint
  CHECK(fw.supervisor_state() != FwSupervisorState::kLocked);
  CHECK(fw.priority() == CrazyflieFirmware::kPriorityDisable);
  fw.receive(ms(2100), rpyt(0, 0, 0, 30000));  // re-locked by the watchdog's DISABLE
  CHECK(fw.thrust_locked());
  check_off(fw.command());
  fw.receive(ms(2200), rpyt(0, 0, 0, 0));
  fw.receive(ms(2300), rpyt(0, 0, 0, 30000));
  CHECK(fw.command().thrust_n == doctest::Approx(kT30000).epsilon(kTight));
  fw.receive(ms(2700), rpyt(0, 0, 0, 30000));  // 400 ms later: no watchdog, no lock
  CHECK(fw.command().output == FwOutput::kSetpoint);
  CHECK(fw.receive(ms(2800), manual(1, 1, 1, 30000)).kind == FwPacketKind::kUnsupported);
  CHECK(fw.receive(ms(2800), crtp::emergency_stop(crtp::SupervisorPath::kSupervisorPort)).kind ==
        FwPacketKind::kUnsupported);
  CHECK(fw.command().output == FwOutput::kSetpoint);
}

TEST_CASE("emergency stop: latching; port 9 at the next tick, port 6 on old firmware at once") {
  CrazyflieFirmware fw = boot();
  fw.receive(0, manual(1, 0, 0, 30000));
  CHECK(fw.receive(ms(50), crtp::emergency_stop(crtp::SupervisorPath::kSupervisorPort)).kind ==
        FwPacketKind::kEmergencyStop);
  CHECK(fw.command().output == FwOutput::kSetpoint);  // the supervisor acts at its 80 ms tick
  check_off(fw.command_at(ms(80)));
  CHECK(fw.lock_reason() == FwLockReason::kEmergencyStop);
  fw.receive(ms(100), manual(1, 0, 0, 30000));
  check_off(fw.command());

  CrazyflieFirmware legacy_path = boot();  // 6:1 is still handled by current firmware
  legacy_path.receive(0, manual(1, 0, 0, 30000));
  legacy_path.receive(ms(50), crtp::emergency_stop(crtp::SupervisorPath::kLegacy));
  check_off(legacy_path.command_at(ms(80)));
  CHECK(legacy_path.lock_reason() == FwLockReason::kEmergencyStop);

  CrazyflieFirmware no_port9 = boot(version(202512));  // manual setpoint yes, port 9 no
  no_port9.receive(0, manual(1, 0, 0, 30000));
  CHECK(
      no_port9.receive(ms(50), crtp::emergency_stop(crtp::SupervisorPath::kSupervisorPort)).kind ==
      FwPacketKind::kUnsupported);
  CHECK(no_port9.command_at(ms(200)).output == FwOutput::kSetpoint);

  CrazyflieFirmware old = boot(version(202302));
  old.receive(0, rpyt(0, 0, 0, 0));
  old.receive(ms(10), rpyt(0, 0, 0, 30000));
  old.receive(ms(50), crtp::emergency_stop(crtp::SupervisorPath::kLegacy));
  check_off(old.command());
  CHECK(old.supervisor_state() == FwSupervisorState::kLocked);
}

TEST_CASE("emergency-stop watchdog: off until its first packet, then a > 1 s gap locks") {
  CrazyflieFirmware fw = boot();
  stream_manual(fw, 0, ms(8000));  // keeps the setpoint watchdog fed throughout
  CrazyflieFirmware wd = boot();
  for (TimeNs t = 0; t <= ms(8000); t += ms(100)) {
    wd.receive(t, manual(1, 0, 0, 30000));
    if (t == ms(5000) || t == ms(5900))
      wd.receive(t, crtp::emergency_stop_watchdog(crtp::SupervisorPath::kSupervisorPort));
    if (t == ms(6900)) {
      go(wd, ms(6919));  // 6880 ms tick: 980 ms since the last keep-alive
      CHECK(wd.supervisor_state() == FwSupervisorState::kFlying);
    }
  }
  CHECK(fw.supervisor_state() == FwSupervisorState::kFlying);
  CHECK(wd.supervisor_state() == FwSupervisorState::kLocked);  // at the 6920 ms tick: 1020 ms
  CHECK(wd.lock_reason() == FwLockReason::kEmergencyStopWatchdog);
  check_off(wd.command());
}

TEST_CASE("arming: required arming, 9:1 and 13:0 with replies, disarmed is motors off (§5.6)") {
  CrazyflieFirmwareConfig c;
  c.motors_require_arming = true;
  CrazyflieFirmware fw = boot(c);
  CHECK_FALSE(fw.armed());
  fw.receive(0, manual(1, 0, 0, 30000));
  check_off(fw.command());
  FirmwareRx rx =
      fw.receive(ms(10), crtp::arm_request(true, crtp::SupervisorPath::kSupervisorPort));
  CHECK(rx.kind == FwPacketKind::kArm);
  CHECK(hex(rx.reply) == "91 81 01 01");  // the firmware's header: link bits 0
  CHECK(fw.command().output == FwOutput::kSetpoint);
  rx = fw.receive(ms(20), crtp::arm_request(false, crtp::SupervisorPath::kSupervisorPort));
  CHECK(hex(rx.reply) == "91 81 01 00");
  check_off(fw.command());
  rx = fw.receive(ms(30), crtp::arm_request(true, crtp::SupervisorPath::kLegacy));
  CHECK(hex(rx.reply) == "D0 01 01 01");
  CHECK(fw.command().output == FwOutput::kSetpoint);
  fw.receive(ms(40), crtp::emergency_stop(crtp::SupervisorPath::kSupervisorPort));
  go(fw, ms(80));
  rx = fw.receive(ms(90), crtp::arm_request(false, crtp::SupervisorPath::kSupervisorPort));
  CHECK(hex(rx.reply) == "91 81 00 01");  // refused while locked; still armed

  CrazyflieFirmware old = boot(version(202506));
  CHECK(old.receive(0, crtp::arm_request(false, crtp::SupervisorPath::kSupervisorPort)).kind ==
        FwPacketKind::kUnsupported);
  CHECK(old.armed());
}

TEST_CASE("null packets are dropped and feed no watchdog; echo is answered") {
  CrazyflieFirmware fw = boot();
  fw.receive(0, manual(1, 0, 0, 30000));
  for (TimeNs t = ms(100); t <= ms(600); t += ms(100)) {
    CHECK(fw.receive(t, crtp::null_packet()).kind == FwPacketKind::kNull);
    CHECK(fw.receive(t, bytes(0xF3, {1, 2})).kind == FwPacketKind::kNull);
  }
  CHECK(fw.count(FwPacketKind::kNull) == 12);
  check_level(fw.command(), kT30000);  // levelled at the 520 ms tick all the same
  const FirmwareRx rx = fw.receive(ms(600), bytes(0xFC, {1, 2, 3}));
  CHECK(rx.kind == FwPacketKind::kEcho);
  CHECK(hex(rx.reply) == "F0 01 02 03");
}

TEST_CASE("malformed, out-of-order and unconfigured input changes nothing") {
  CrazyflieFirmware fw = boot();
  CrtpPacket p = manual(1, 0, 0, 30000);
  p.size -= 1;
  CHECK(fw.receive(0, p).kind == FwPacketKind::kMalformed);
  p = rpyt(0, 0, 0, 0);
  p.size += 1;
  CHECK(fw.receive(0, p).kind == FwPacketKind::kMalformed);
  CHECK(fw.thrust_locked());  // that zero thrust was not taken
  p = crtp::notify_setpoint_stop();
  p.size = 4;
  CHECK(fw.receive(0, p).kind == FwPacketKind::kMalformed);
  CHECK(fw.priority() == 0);
  CHECK(fw.count(FwPacketKind::kMalformed) == 3);
  check_off(fw.command());

  fw.receive(ms(100), manual(1, 0, 0, 30000));
  const FirmwareRx late = fw.receive(ms(99), manual(5, 5, 5, 40000));
  CHECK(late.status == Status::kInvalidArgument);
  CHECK(fw.count(FwPacketKind::kManual) == 1);
  CHECK(fw.command().value[0] == doctest::Approx(deg(1)).epsilon(kTight));
  CHECK(fw.advance_to(ms(50)) == Status::kInvalidArgument);

  CrazyflieFirmware none;
  CHECK(none.receive(0, manual(1, 0, 0, 1)).status == Status::kNotConfigured);
  CHECK(none.advance_to(0) == Status::kNotConfigured);

  CrazyflieFirmwareConfig c;
  c.version_yyyymm = 202613;
  CHECK(c.validate() == "version_yyyymm");
  CHECK(none.configure(c) == Status::kInvalidArgument);
  c = {};
  c.max_thrust_per_motor_n = 0.0;
  CHECK(c.validate() == "max_thrust_per_motor_n");
  c = {};
  c.supervisor_period_ns = 0;
  CHECK(c.validate() == "supervisor_period_ns");
  CHECK(CrazyflieFirmwareConfig{}.validate().empty());
}

TEST_CASE("ext position and poses are decoded and stored (§6)") {
  CrazyflieFirmware fw = boot();
  double pos[3], q[4];
  CHECK_FALSE(fw.ext_position(pos));
  // The note's 6:0 frame: (1, -0.5, 0.25).
  CHECK(fw.receive(ms(5), bytes(0x6C, {0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0xBF, 0x00, 0x00,
                                       0x80, 0x3E}))
            .kind == FwPacketKind::kExtPosition);
  TimeNs at = 0;
  REQUIRE(fw.ext_position(pos, &at));
  CHECK(pos[0] == 1.0);
  CHECK(pos[1] == -0.5);
  CHECK(pos[2] == 0.25);
  CHECK(at == ms(5));
  CHECK_FALSE(fw.ext_quaternion(q));

  // Packed pose, id E7: (1000, -500, 250) mm and the identity.
  CHECK(fw.receive(ms(6), bytes(0x6D, {0x09, 0xE7, 0xE8, 0x03, 0x0C, 0xFE, 0xFA, 0x00, 0x00, 0x00,
                                       0x00, 0xC0}))
            .kind == FwPacketKind::kExtPosePacked);
  REQUIRE(fw.ext_quaternion(q));
  CHECK(q[3] == 1.0);
  CHECK(q[0] == 0.0);
  // Yaw 0.5 rad packed: z = 179/511 sqrt(1/2) (§6.3 sanity value 0xC00000B3), w rebuilt.
  CrtpPacket p;
  const double where[3] = {0.5, 0.25, 2.0}, yaw[3] = {0.0, 0.0, 0.5};
  REQUIRE(crtp::encode_ext_pose_packed(0xE7, where, yaw, p) == Status::kOk);
  fw.receive(ms(7), p);
  REQUIRE(fw.ext_position(pos));
  REQUIRE(fw.ext_quaternion(q));
  CHECK(pos[0] == 0.5);
  CHECK(pos[2] == 2.0);
  const double z = 179.0 / 511.0 * std::sqrt(0.5);
  CHECK(q[2] == doctest::Approx(z).epsilon(kTight));
  CHECK(q[3] == doctest::Approx(std::sqrt(1.0 - z * z)).epsilon(kTight));
  REQUIRE(crtp::encode_ext_pose_packed(0x01, yaw, yaw, p) == Status::kOk);  // another copter
  fw.receive(ms(8), p);
  REQUIRE(fw.ext_position(pos));
  CHECK(pos[0] == 0.5);
  // Full pose 6:1 type 8: floats as sent.
  REQUIRE(crtp::encode_ext_pose(where, yaw, p) == Status::kOk);
  CHECK(fw.receive(ms(9), p).kind == FwPacketKind::kExtPose);
  REQUIRE(fw.ext_quaternion(q));
  CHECK(q[2] == doctest::Approx(std::sin(0.25)).epsilon(1e-7));  // float32
  CHECK(q[3] == doctest::Approx(std::cos(0.25)).epsilon(1e-7));
}

TEST_CASE("rate_demand: rates pass, angles through kp (angle - attitude), yaw wrapped") {
  CrazyflieFirmware fw = boot();
  FirmwareCommand c;
  c.output = FwOutput::kSetpoint;
  c.mode[0] = FwAxisMode::kAngle;
  c.value[0] = 0.1;
  c.mode[1] = FwAxisMode::kRate;
  c.value[1] = -0.7;
  c.mode[2] = FwAxisMode::kAngle;
  c.value[2] = 3.1;
  c.thrust_n = 0.3;
  const double att[3] = {0.05, 0.4, -3.1};
  const Control u = fw.rate_demand(c, att);
  CHECK(u[kCmdP] == doctest::Approx(6.0 * 0.05).epsilon(1e-6));
  CHECK(u[kCmdQ] == doctest::Approx(-0.7).epsilon(1e-6));
  // 3.1 - (-3.1) = 6.2 wraps to 6.2 - 2 pi = -0.08319.
  CHECK(u[kCmdR] == doctest::Approx(6.0 * (6.2 - 2.0 * std::numbers::pi)).epsilon(1e-5));
  CHECK(u[kThrust] == doctest::Approx(0.3).epsilon(1e-6));
  c.output = FwOutput::kMotorsOff;
  const Control off = fw.rate_demand(c, att);
  for (int i = 0; i < kControlDim; ++i) CHECK(off[i] == 0.0f);
}

}  // namespace
}  // namespace pi2rh
