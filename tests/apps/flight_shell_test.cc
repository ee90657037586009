// The pure parts of the flight shell: the interim command policy (every rule of
// apps/command_policy.h on hand-built plans and times), the station config reader and the
// flight-space check, and the flight recorder's scoring (a trial row from hand-made telemetry and
// plan records, expected values worked out by hand below).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <doctest/doctest.h>

#include "apps/command_policy.h"
#include "apps/config_io.h"
#include "apps/flight_recorder.h"
#include "apps/sim_telemetry.h"
#include "apps/station_config.h"
#include "tests/apps/temp_file.h"

using namespace pi2rh;
using namespace pi2rh::flight;

namespace {

constexpr TimeNs kMs = kNsPerMs;

Stamped<Plan> ramp_plan(TimeNs t0, float base) {
  Stamped<Plan> p;
  p.value.t0_ns = t0;
  p.value.dt_ns = 20 * kMs;
  p.value.steps = 50;
  for (int i = 0; i < 50; ++i) {
    p.value.u[i][kCmdP] = base + static_cast<float>(i);
    p.value.u[i][kThrust] = 0.3f;
  }
  return p;
}

flight::PolicyInput flying(TimeNs now, const Stamped<Plan>* plan, const Stamped<Plan>* prev,
                           rt::PlanTimeliness t = rt::PlanTimeliness::kOnTime) {
  flight::PolicyInput in;
  in.now_ns = now;
  in.effect_ns = now + 2 * kMs;
  in.phase = Phase::kFlying;
  in.plan = plan;
  in.previous = prev;
  in.timeliness = t;
  return in;
}

std::string write_file(const std::string& name, const std::string& text) {
  return test::write_temp_file("", name, text);
}

}  // namespace

TEST_CASE("policy: arming sends zero thrust; a plan on time gives its command at effect time") {
  InterimCommandPolicy pol{InterimPolicyConfig{}};
  flight::PolicyInput arm;
  arm.phase = Phase::kArming;
  const Stamped<Plan> p = ramp_plan(1000 * kMs, 0.0f);
  arm.plan = &p;  // a plan during arming is not flown
  CommandDecision d = pol.step(arm);
  CHECK(d.kind == CommandKind::kSetpoint);
  CHECK(d.source == CommandSource::kZeroThrust);
  CHECK(d.u[kThrust] == 0.0f);
  // effect = now + 2 ms = 1000 + 45 ms -> step 2 of the plan (u_p = 2).
  d = pol.step(flying(1043 * kMs, &p, nullptr));
  CHECK(d.source == CommandSource::kPlan);
  CHECK(d.used == PlanUsed::kNewest);
  CHECK(d.u[kCmdP] == 2.0f);
  CHECK(d.u[kThrust] == 0.3f);
}

TEST_CASE("policy: before the newest plan's t0 the previous plan flies where it covers") {
  InterimCommandPolicy pol{InterimPolicyConfig{}};
  const Stamped<Plan> prev = ramp_plan(1000 * kMs, 100.0f);
  const Stamped<Plan> next = ramp_plan(1020 * kMs, 200.0f);
  // effect 1012 ms < next.t0: the previous plan's step 0 (1000..1020).
  CommandDecision d = pol.step(flying(1010 * kMs, &next, &prev));
  CHECK(d.used == PlanUsed::kPrevious);
  CHECK(d.u[kCmdP] == 100.0f);
  // effect 1022 ms >= next.t0: the newest plan's step 0.
  d = pol.step(flying(1020 * kMs, &next, &prev));
  CHECK(d.used == PlanUsed::kNewest);
  CHECK(d.u[kCmdP] == 200.0f);
  // No previous plan covering the instant: the newest one's first step anyway.
  d = pol.step(flying(1010 * kMs, &next, nullptr));
  CHECK(d.used == PlanUsed::kNewest);
  CHECK(d.u[kCmdP] == 200.0f);
}

TEST_CASE("policy: no plan on time -> the last plan command for hold_ms, then zero thrust") {
  InterimPolicyConfig cfg;
  cfg.hold_ms = 50.0;
  InterimCommandPolicy pol(cfg);
  const Stamped<Plan> p = ramp_plan(1000 * kMs, 7.0f);
  CommandDecision d = pol.step(flying(1000 * kMs, &p, nullptr));
  REQUIRE(d.source == CommandSource::kPlan);
  const Control last = d.u;
  // From 1100 ms the plan is stale: held at 1100, 1120, 1149.9 (< 50 ms after 1100), zero at 1150.
  for (TimeNs t : {1100 * kMs, 1120 * kMs, 1150 * kMs - 1}) {
    d = pol.step(flying(t, &p, nullptr, rt::PlanTimeliness::kStale));
    CHECK(d.source == CommandSource::kHold);
    CHECK(d.u[kCmdP] == last[kCmdP]);
    CHECK(d.u[kThrust] == last[kThrust]);
  }
  d = pol.step(flying(1150 * kMs, &p, nullptr, rt::PlanTimeliness::kStale));
  CHECK(d.source == CommandSource::kZeroThrust);
  CHECK(d.u[kThrust] == 0.0f);
  CHECK(d.u[kCmdP] == 0.0f);
  // Back on time: the plan again; and a new lapse starts a new hold window.
  d = pol.step(flying(1200 * kMs, &p, nullptr));
  CHECK(d.source == CommandSource::kPlan);
  d = pol.step(flying(1300 * kMs, &p, nullptr, rt::PlanTimeliness::kLate));
  CHECK(d.source == CommandSource::kHold);
  // Never a plan: nothing to hold.
  InterimCommandPolicy fresh(cfg);
  d = fresh.step(flying(1000 * kMs, nullptr, nullptr, rt::PlanTimeliness::kNoPlan));
  CHECK(d.source == CommandSource::kZeroThrust);
}

TEST_CASE("policy: stopping is zero thrust for stop_after_ms, then notify-stop") {
  InterimPolicyConfig cfg;
  cfg.stop_after_ms = 30.0;
  InterimCommandPolicy pol(cfg);
  const Stamped<Plan> p = ramp_plan(0, 1.0f);
  flight::PolicyInput in = flying(500 * kMs, &p, nullptr);
  in.phase = Phase::kStopping;
  CommandDecision d = pol.step(in);
  CHECK(d.kind == CommandKind::kSetpoint);
  CHECK(d.source == CommandSource::kZeroThrust);
  in.now_ns = 529 * kMs;
  CHECK(pol.step(in).kind == CommandKind::kSetpoint);
  in.now_ns = 530 * kMs;
  d = pol.step(in);
  CHECK(d.kind == CommandKind::kStop);
  CHECK(d.source == CommandSource::kStop);
  CHECK(InterimPolicyConfig{600.0, 100.0}.validate() != "");  // beyond the 500 ms level-out
}

TEST_CASE("station config: keys read, unknown keys and bad values refused with the file named") {
  StationConfig c;
  const std::string ok = write_file("pi2rh_station_ok.yaml",
                                    "mocap: {port: 52001, object: body7, rate_hz: 119.88}\n"
                                    "threads: {radio: {priority: 81, cpus: [0]}}\n"
                                    "timing: {commander_period_ms: 5}\n"
                                    "flight_space: {x_m: [-1.5, 1.5]}\n");
  load_station_config(ok, &c);
  CHECK(c.mocap_port == 52001);
  CHECK(c.object == "body7");
  CHECK(c.mocap_rate_hz == 119.88);
  CHECK(c.mocap_latency_ms == 6.0);  // untouched default
  CHECK(c.pipeline.radio_thread.fifo_priority == 81);
  CHECK(c.pipeline.radio_thread.cpus == std::vector<int>{0});
  CHECK(c.pipeline.commander_period_ms == 5.0);
  CHECK(c.flight_space.x_m[0] == -1.5f);
  CHECK(c.flight_space.y_m[1] == 3.0f);  // untouched default
  for (const char* bad : {"mocap: {prot: 1}\n", "link: {setpoint_format: rpm}\n",
                          "mocap: {port: 70000}\n", "mocap: {rate_hz: 5000}\n",
                          "sim_vehicle: {priority: 95}\n", "threads: {gpu: {priority: 1}}\n"}) {
    CAPTURE(bad);
    StationConfig d;
    const std::string path = write_file("pi2rh_station_bad.yaml", bad);
    CHECK_THROWS_WITH_AS(load_station_config(path, &d), doctest::Contains(path.c_str()),
                         ConfigError);
  }
  // The checked-in default loads.
  StationConfig def;
  CHECK_NOTHROW(load_station_config("configs/station/sim.yaml", &def));
}

TEST_CASE("flight space: the paper task fits the default room, not a smaller one") {
  const Task t = load_task("configs/tasks/paper.yaml");
  CHECK(check_task_in_flight_space(t, FlightSpace{}) == "");
  FlightSpace small;
  small.x_m[0] = -2.0f;  // the arena is x [-2.5, 2.5]
  const std::string e = check_task_in_flight_space(t, small);
  CHECK(e.find("arena x [-2.5, 2.5]") != std::string::npos);
  FlightSpace low;
  low.z_m[1] = 0.9f;  // waypoints at z = 1 (and the arena to 2.5)
  CHECK(check_task_in_flight_space(t, low).find("waypoint 0") != std::string::npos);
}

TEST_CASE("telemetry: encode and decode round trip; foreign datagrams refused") {
  SimTelemetry t;
  t.seq = 42;
  t.mono_ns = 123456789;
  t.state[kPz] = 1.25;
  t.applied[kThrust] = 0.3f;
  t.contact = 2;
  std::uint8_t buf[sizeof(SimTelemetry)];
  REQUIRE(encode_telemetry(t, buf) == sizeof buf);
  SimTelemetry u;
  REQUIRE(decode_telemetry(buf, sizeof buf, &u));
  CHECK(u.seq == 42);
  CHECK(u.mono_ns == 123456789);
  CHECK(u.state[kPz] == 1.25);
  CHECK(u.applied[kThrust] == 0.3f);
  CHECK(u.contact == 2);
  CHECK_FALSE(decode_telemetry(buf, sizeof buf - 1, &u));
  buf[0] ^= 0xff;  // the magic
  CHECK_FALSE(decode_telemetry(buf, sizeof buf, &u));
}

// A trial row from hand-made records. Task without obstacles, waypoints (0,0,1) and (1,0,1);
// cost weights w_xy 1, w_z 10, attitude 0.2, velocity 0.1. Telemetry every 5 ms from t = 0 with
// the vehicle at (0.5, 0.2, 1.1), v = (1, 0, 0), level; applied thrust 0.2 N up to 30 ms, 0.4 N
// after. Ticks at 0 and 20 ms (period 20 ms), waypoint 1 active.
//   cost = 1 (0.5^2 + 0.2^2) + 10 (0.1^2) + 0.1 (1^2) = 0.29 + 0.1 + 0.1 = 0.49 per row.
//   row 0 command: thrust over [0, 20) = 0.2; row 1 over [20, 40): 10 ms of 0.2 (samples 25, 30
//   cover (20, 30]) and 10 ms of 0.4 -> 0.3.
TEST_CASE("recorder: trial rows, cost and command means from telemetry and plan records") {
  namespace fs = std::filesystem;
  const std::string dir = (fs::temp_directory_path() / "pi2rh_recorder_test").string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  RecorderConfig rc;
  rc.dir = dir;
  rc.task.arena.x_min_m = -3;
  rc.task.arena.x_max_m = 3;
  rc.task.arena.y_min_m = -3;
  rc.task.arena.y_max_m = 3;
  rc.task.n_waypoints = 2;
  rc.task.waypoints_m[0][2] = 1.0f;
  rc.task.waypoints_m[1][0] = 1.0f;
  rc.task.waypoints_m[1][2] = 1.0f;
  rc.task.cost.w_xy = 1.0f;
  rc.task.cost.w_z = 10.0f;
  rc.task.cost.w_attitude = 0.2f;
  rc.task.cost.w_velocity = 0.1f;
  rc.task.cost.w_obstacle = 0.0f;
  rc.task.cost.w_crash = 0.0f;
  rc.control_period_ms = 20.0;
  rc.telemetry_port = static_cast<std::uint16_t>(30000 + getpid() % 5000);
  FlightRecorder rec(rc);

  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(rc.telemetry_port);
  inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
  const TimeNs t0 = 1'000'000'000;
  for (int i = 0; i <= 10; ++i) {
    SimTelemetry t;
    t.seq = static_cast<std::uint64_t>(i);
    t.mono_ns = t0 + i * 5 * kMs;
    t.state[kPx] = 0.5;
    t.state[kPy] = 0.2;
    t.state[kPz] = 1.1;
    t.state[kVx] = 1.0;
    t.applied[kThrust] = i * 5 <= 30 ? 0.2f : 0.4f;
    std::uint8_t buf[sizeof(SimTelemetry)];
    encode_telemetry(t, buf);
    REQUIRE(sendto(fd, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&to), sizeof to) ==
            static_cast<ssize_t>(sizeof buf));
  }
  ::close(fd);
  for (int k = 0; k < 2; ++k) {
    PlanRecord p;
    p.tick_ns = t0 + k * 20 * kMs;
    p.estimate_tick_ns = p.tick_ns;
    p.estimate_valid = true;
    p.at_tick[kPx] = 0.49;
    p.outcome = PlanOutcome::kPlanned;
    p.waypoint = 1;
    rec.on_plan(p);
  }
  for (int i = 0; i < 100 && rec.telemetry_count() < 11; ++i) {
    rec.on_idle(0);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  REQUIRE(rec.telemetry_count() == 11);
  const TrialResult r = rec.finish(t0, t0 + 20 * kMs, true, false);
  CHECK(rec.rows_written() == 2);
  CHECK(r.completed);
  CHECK(r.time_s == doctest::Approx(0.020));
  CHECK(r.total_cost == doctest::Approx(2 * 0.49).epsilon(1e-5));  // float cost
  CHECK(r.plans == 2);
  std::ifstream csv(dir + "/trial_00.csv");
  std::string header, row0, row1;
  std::getline(csv, header);
  std::getline(csv, row0);
  std::getline(csv, row1);
  auto field = [&](const std::string& row, const std::string& name) {
    std::stringstream hs(header), rs(row);
    std::string h, v;
    while (std::getline(hs, h, ',') && std::getline(rs, v, ',')) {
      if (h == name) return std::stod(v);
    }
    return std::nan("");
  };
  CHECK(field(row0, "t_s") == 0.0);
  CHECK(field(row1, "t_s") == doctest::Approx(0.020));
  CHECK(field(row0, "true_px") == 0.5);
  CHECK(field(row0, "est_px") == 0.49);
  CHECK(field(row0, "cmd_thrust_n") == doctest::Approx(0.2));
  CHECK(field(row1, "cmd_thrust_n") == doctest::Approx(0.3));
  CHECK(field(row1, "cost") == doctest::Approx(0.49).epsilon(1e-5));
  CHECK(field(row1, "waypoint") == 1.0);
}
