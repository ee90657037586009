// The safety file (--safety), the sim file's faults and firmware sections, and the fault flags:
// every key reaches its field, the committed default file is the defaults, and a bad value is a
// ConfigError naming the key (exit 2, apps/cli.h).
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "apps/experiment.h"
#include "tests/apps/temp_file.h"

namespace pi2rh {
namespace {

std::string write_tmp(const std::string& name, const std::string& text) {
  return test::write_temp_file("pi2rh_sf_", name, text);
}

std::string safety_error(const std::string& text) {
  CommanderConfig c;
  try {
    load_safety_config(write_tmp("s.yaml", text), &c);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

struct Sim {
  TruthSimConfig truth;
  MocapSimConfig mocap;
  MocapEstimatorConfig estimator;
  SimFirmwareConfig firmware;
  LockstepFaults faults;
  SimConfigRefs refs() { return {&truth, &mocap, &estimator, &firmware, &faults}; }
};

std::string sim_error(const std::string& text) {
  Sim s;
  try {
    load_sim_config(write_tmp("f.yaml", text), s.refs());
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

TEST_CASE("configs/safety/default.yaml holds exactly the defaults") {
  CommanderConfig c;
  // Start from values unlike every default, so a key the file lacks shows up.
  c.plan_deadline_ms = 1;
  c.handback_plans = 9;
  c.fence.margin_m = 1.0;
  c.fence.check_horizon_s = 2.0;
  c.trap_time_s = 1.0;
  c.trap_progress_m = 1.0;
  c.hover.pos_kp_per_s2 = 1.0;
  c.reference.max_jerk_m_s3 = 2.0;
  load_safety_config("configs/safety/default.yaml", &c);
  const CommanderConfig d;
  CHECK(c.plan_deadline_ms == d.plan_deadline_ms);
  CHECK(c.handback_plans == d.handback_plans);
  CHECK(c.mocap_stale_hold_s == d.mocap_stale_hold_s);
  CHECK(c.hold_timeout_s == d.hold_timeout_s);
  CHECK(c.armed_timeout_s == d.armed_timeout_s);
  CHECK(c.link_timeout_ms == d.link_timeout_ms);
  CHECK(c.takeoff_height_m == d.takeoff_height_m);
  CHECK(c.touchdown_tolerance_m == d.touchdown_tolerance_m);
  CHECK(c.touchdown_confirm_s == d.touchdown_confirm_s);
  CHECK(c.blind_touchdown_wait_s == d.blind_touchdown_wait_s);
  CHECK(c.trap_time_s == d.trap_time_s);
  CHECK(c.trap_progress_m == d.trap_progress_m);
  CHECK(c.fallback_backend == d.fallback_backend);
  CHECK(c.thrust_gain_time_constant_s == d.thrust_gain_time_constant_s);
  CHECK(c.motor_tau_up_s == d.motor_tau_up_s);
  CHECK(c.motor_tau_down_s == d.motor_tau_down_s);
  CHECK(c.onboard_attitude_gain_per_s == d.onboard_attitude_gain_per_s);
  CHECK(c.blind_max_tilt_rad == d.blind_max_tilt_rad);
  CHECK(c.fence.margin_m == d.fence.margin_m);
  CHECK(c.fence.floor_margin_m == d.fence.floor_margin_m);
  CHECK(c.fence.far_outside_m == d.fence.far_outside_m);
  CHECK(c.fence.hold_inset_m == d.fence.hold_inset_m);
  CHECK(c.fence.stop_check == d.fence.stop_check);
  CHECK(c.fence.stop_check_after_s == d.fence.stop_check_after_s);
  CHECK(c.fence.check_horizon_s == d.fence.check_horizon_s);
  CHECK(c.hover.pos_kp_per_s2 == d.hover.pos_kp_per_s2);
  CHECK(c.hover.vel_kd_per_s == d.hover.vel_kd_per_s);
  CHECK(c.hover.max_accel_xy_m_s2 == d.hover.max_accel_xy_m_s2);
  CHECK(c.hover.max_accel_up_m_s2 == d.hover.max_accel_up_m_s2);
  CHECK(c.hover.max_accel_down_m_s2 == d.hover.max_accel_down_m_s2);
  CHECK(c.hover.max_tilt_rad == d.hover.max_tilt_rad);
  CHECK(c.hover.attitude_gain_per_s == d.hover.attitude_gain_per_s);
  CHECK(c.hover.yaw_gain_per_s == d.hover.yaw_gain_per_s);
  CHECK(c.hover.drag_linear_per_s == d.hover.drag_linear_per_s);
  CHECK(c.hover.drag_quadratic_per_m == d.hover.drag_quadratic_per_m);
  CHECK(c.reference.brake_accel_m_s2 == d.reference.brake_accel_m_s2);
  CHECK(c.reference.max_accel_m_s2 == d.reference.max_accel_m_s2);
  CHECK(c.reference.lag_s == d.reference.lag_s);
  CHECK(c.reference.max_jerk_m_s3 == d.reference.max_jerk_m_s3);
  CHECK(c.reference.approach_omega_per_s == d.reference.approach_omega_per_s);
  CHECK(c.reference.approach_speed_m_s == d.reference.approach_speed_m_s);
  CHECK(c.reference.land_speed_m_s == d.reference.land_speed_m_s);
  CHECK(c.reference.land_final_speed_m_s == d.reference.land_final_speed_m_s);
  CHECK(c.reference.land_slow_height_m == d.reference.land_slow_height_m);
  CHECK(c.reference.climb_speed_m_s == d.reference.climb_speed_m_s);
}

TEST_CASE("safety keys reach their fields") {
  CommanderConfig c;
  load_safety_config(write_tmp("all.yaml", R"(
plan_deadline_ms: 12
handback_plans: 5
mocap_stale_hold_s: 0.7
fallback_backend: false
trap_time_s: 20
trap_progress_m: 0.3
fence: {margin_m: 0.4, stop_check: true, hold_inset_m: 0.1, check_horizon_s: 0.9}
hover: {pos_kp_per_s2: 10, max_tilt_rad: 0.6}
reference: {brake_accel_m_s2: 5, max_jerk_m_s3: 40}
)"),
                     &c);
  CHECK(c.plan_deadline_ms == 12.0);
  CHECK(c.handback_plans == 5);
  CHECK(c.mocap_stale_hold_s == 0.7);
  CHECK(!c.fallback_backend);
  CHECK(c.fence.margin_m == 0.4);
  CHECK(c.fence.stop_check);
  CHECK(c.fence.hold_inset_m == 0.1);
  CHECK(c.fence.check_horizon_s == 0.9);
  CHECK(c.trap_time_s == 20.0);
  CHECK(c.trap_progress_m == 0.3);
  CHECK(c.hover.pos_kp_per_s2 == 10.0);
  CHECK(c.hover.max_tilt_rad == 0.6);
  CHECK(c.reference.brake_accel_m_s2 == 5.0);
  CHECK(c.reference.max_jerk_m_s3 == 40.0);
  CHECK(c.hold_timeout_s == CommanderConfig{}.hold_timeout_s);  // untouched
}

TEST_CASE("bad safety values name the key") {
  CHECK(safety_error("handback_plans: 0\n").find("handback_plans") != std::string::npos);
  CHECK(safety_error("plan_deadline_ms: 0.5\n").find("plan_deadline_ms") != std::string::npos);
  CHECK(safety_error("link_timeout_ms: 700\n").find("link_timeout_ms") != std::string::npos);
  CHECK(safety_error("fence: {margin_m: 3}\n").find("fence_margin_m") != std::string::npos);
  CHECK(safety_error("hover: {max_tilt_rad: 2}\n").find("max_tilt_rad") != std::string::npos);
  CHECK(safety_error("reference: {max_accel_m_s2: 2}\n").find("max_accel_m_s2") !=
        std::string::npos);
  CHECK(safety_error("hold_timout_s: 3\n").find("unknown key 'hold_timout_s'") !=
        std::string::npos);
  CHECK(safety_error("fence: {margin: 1}\n").find("unknown key 'margin'") != std::string::npos);
  CHECK(safety_error("fence: {check_horizon_s: 0}\n").find("check_horizon_s") != std::string::npos);
  CHECK(safety_error("trap_time_s: -1\n").find("trap_time_s") != std::string::npos);
  // The pre-merge name of the trapped timer is gone: trap_time_s is the one setting.
  CHECK(safety_error("trapped_timeout_s: 3\n").find("unknown key 'trapped_timeout_s'") !=
        std::string::npos);
  CHECK(safety_error("handback_plans: many\n").find("wrong type") != std::string::npos);
}

TEST_CASE("fault and firmware keys reach their fields") {
  Sim s;
  load_sim_config(write_tmp("faults.yaml", R"(
faults:
  stall: {start_s: 1.5, duration_ms: 80, period_s: 3}
  optimizer_error: {start_s: 4, duration_s: 2}
  link_loss: {start_s: 5, duration_s: 0.5}
  land_request_s: [7, 8]
  mocap_dropout: {start_s: 2, duration_s: 0.4}
  mocap_freeze: {start_s: 3, duration_s: 0.3}
  mocap_delay: {start_s: 6, duration_s: 1, delay_ms: 40}
  mocap_noise: {start_s: 9, duration_s: 0.2, std_m: 0.02}
  gust: {start_s: 10, duration_s: 0.25, force_n: [0.1, -0.2, 0.05]}
firmware: {level_out_timeout_ms: 400, shutdown_timeout_ms: 1500, attitude_gain_per_s: 5,
           attitude_bias_sigma_rad: 0.02}
)"),
                  s.refs());
  CHECK(s.faults.stall.start_s == 1.5);
  CHECK(s.faults.stall.duration_ms == 80.0);
  CHECK(s.faults.stall.period_s == 3.0);
  CHECK(s.faults.optimizer_error.start_s == 4.0);
  CHECK(s.faults.optimizer_error.duration_s == 2.0);
  CHECK(s.faults.link_loss.duration_s == 0.5);
  CHECK(s.faults.land_request_s[0] == 7.0);
  CHECK(s.faults.land_request_s[1] == 8.0);
  CHECK(s.mocap.faults.dropout.start_s == 2.0);
  CHECK(s.mocap.faults.freeze.duration_s == 0.3);
  CHECK(s.mocap.faults.delay.start_s == 6.0);
  CHECK(s.mocap.faults.delay_ms == 40.0);
  CHECK(s.mocap.faults.noise_position_m == 0.02);
  CHECK(s.truth.gust.start_s == 10.0);
  CHECK(s.truth.gust.force_n[1] == -0.2);
  CHECK(s.firmware.level_out_timeout_ms == 400.0);
  CHECK(s.firmware.shutdown_timeout_ms == 1500.0);
  CHECK(s.firmware.attitude_gain_per_s == 5.0);
  CHECK(s.firmware.attitude_bias_sigma_rad == 0.02);
  // The committed example loads.
  Sim e;
  load_sim_config("configs/sim/faults_example.yaml", e.refs());
  CHECK(e.faults.stall.period_s == 2.0);
}

TEST_CASE("bad fault values name the key; a section the command cannot use is an error") {
  CHECK(sim_error("faults: {stall: {start_s: 1, duration_ms: -5}}\n").find("stall.duration_ms") !=
        std::string::npos);
  // A period shorter than the stall plus one cycle.
  CHECK(sim_error("faults: {stall: {start_s: 1, duration_ms: 100, period_s: 0.1}}\n")
            .find("stall.period_s") != std::string::npos);
  CHECK(sim_error("faults: {mocap_dropout: {start_s: 1, duration_s: 500}}\n")
            .find("faults.dropout") != std::string::npos);
  CHECK(sim_error("faults: {gust: {start_s: 1, duration_s: 0.2, force_n: [0, 2, 0]}}\n")
            .find("gust.force_n") != std::string::npos);
  CHECK(sim_error("faults: {gust: {force_n: [0, 1]}}\n").find("[fx, fy, fz]") != std::string::npos);
  CHECK(sim_error("faults: {land_request_s: [5, 3]}\n").find("land_request_s") !=
        std::string::npos);
  CHECK(sim_error("faults: {link_los: {start_s: 1}}\n").find("unknown key 'link_los'") !=
        std::string::npos);
  CHECK(sim_error("firmware: {shutdown_timeout_ms: 100}\n").find("shutdown_timeout_ms") !=
        std::string::npos);
  // The old three-section reader (train's, tests'): faults are not for it.
  TruthSimConfig t;
  MocapSimConfig m;
  MocapEstimatorConfig est;
  CHECK_THROWS_WITH_AS(
      load_sim_config(write_tmp("old.yaml", "faults: {stall: {start_s: 1}}\n"), &t, &m, &est),
      doctest::Contains("not used by this command"), ConfigError);
}

ExperimentOptions resolve(std::vector<std::string> args) {
  CLI::App app;
  const ExperimentCommand cmd(app);
  args.insert(args.begin(), {"pi2rh", "experiment"});
  std::vector<const char*> argv;
  for (const auto& a : args) argv.push_back(a.c_str());
  app.parse(static_cast<int>(argv.size()), argv.data());
  return cmd.resolve();
}

TEST_CASE("fault flags reach their fields and win over the sim file") {
  const std::string sim =
      write_tmp("flags.yaml", "faults: {stall: {start_s: 9, duration_ms: 50}}\n");
  const ExperimentOptions ex = resolve({"--sim",
                                        sim,
                                        "--stall",
                                        "1,100,2",
                                        "--mocap-dropout",
                                        "5,3",
                                        "--mocap-delay",
                                        "2,1,300",
                                        "--link-loss",
                                        "6,0.5",
                                        "--gust",
                                        "3,0.3,0,0.25,0",
                                        "--optimizer-error",
                                        "4,1",
                                        "--land-at",
                                        "7,8",
                                        "--mocap-freeze",
                                        "8,0.2",
                                        "--mocap-noise",
                                        "9,0.1,0.02",
                                        "--fallback",
                                        "none"});
  const LockstepConfig& c = ex.lockstep;
  CHECK(c.faults.stall.start_s == 1.0);
  CHECK(c.faults.stall.duration_ms == 100.0);
  CHECK(c.faults.stall.period_s == 2.0);
  CHECK(c.mocap.faults.dropout.start_s == 5.0);
  CHECK(c.mocap.faults.dropout.duration_s == 3.0);
  CHECK(c.mocap.faults.delay_ms == 300.0);
  // 100 Hz x (6 + 300) ms + 2 frames in flight: the queue grew to hold them.
  CHECK(c.mocap.queue_capacity >= 33);
  CHECK(c.faults.link_loss.duration_s == 0.5);
  CHECK(c.truth.gust.force_n[1] == 0.25);
  CHECK(c.faults.optimizer_error.start_s == 4.0);
  CHECK(c.faults.land_request_s[1] == 8.0);
  CHECK(c.mocap.faults.freeze.start_s == 8.0);
  CHECK(c.mocap.faults.noise_position_m == 0.02);
  CHECK(!c.safety.fallback_backend);
  // Bad flag values are config errors (exit 2).
  CHECK_THROWS_AS(resolve({"--stall", "1,-100"}), ConfigError);
  CHECK_THROWS_AS(resolve({"--gust", "1,0.3,0,3,0"}), ConfigError);
  CHECK_THROWS_AS(resolve({"--link-loss", "-1,2"}), ConfigError);
  CHECK_THROWS_AS(resolve({"--safety", write_tmp("bad.yaml", "handback_plans: 0\n")}), ConfigError);
}

}  // namespace
}  // namespace pi2rh
