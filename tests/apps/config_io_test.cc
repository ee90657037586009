#include "apps/config_io.h"
#include "tests/apps/temp_file.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

std::string write_tmp(const std::string& name, const std::string& text) {
  return test::write_temp_file("pi2rh_cfg_", name, text);
}

std::string load_error(const std::string& text) {
  try {
    (void)load_task(write_tmp("t.yaml", text));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

const char* kGood = R"(
laps: 2
arena: {x_m: [-2, 2], y_m: [-2, 2], z_max_m: 2.5}
waypoints_m: [[0, 0, 1], [1, 0, 1]]
obstacles: [{x_m: 0.5, y_m: 0.8, radius_m: 0.1}]
cost: {w_z: 5}
)";

TEST_CASE("the paper task file loads with its layout and weights") {
  const Task t = load_task("configs/tasks/paper.yaml");
  CHECK(t.n_waypoints == 3);
  CHECK(t.arena.n_obstacles == 3);
  CHECK(t.laps == 4);
  CHECK(t.switch_radius_m == doctest::Approx(0.25f));
  CHECK(t.cost.w_z == doctest::Approx(10.0f));
  CHECK(t.cost.w_obstacle == doctest::Approx(100.0f));
  CHECK(t.cost.control_cost_scale == 0.0f);
  // The layout its comment states: leg 0 -> 1 crosses the segment between poles 0 and 1 (0.75 m
  // apart), leg 1 -> 2 the segment between poles 1 and 2 (proper crossings, by orientation signs);
  // no pole within 0.7 m of a waypoint; pole 2 within 0.3 m of the wall at x = 2.5.
  auto orient = [](const float* a, const float* b, const float* c) {
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
  };
  float pole[3][2];
  for (int i = 0; i < 3; ++i) {
    pole[i][0] = t.arena.obs_x_m[i];
    pole[i][1] = t.arena.obs_y_m[i];
  }
  auto crosses = [&](const float* a, const float* b, const float* c, const float* d) {
    return orient(a, b, c) * orient(a, b, d) < 0 && orient(c, d, a) * orient(c, d, b) < 0;
  };
  CHECK(crosses(t.waypoints_m[0], t.waypoints_m[1], pole[0], pole[1]));
  CHECK(crosses(t.waypoints_m[1], t.waypoints_m[2], pole[1], pole[2]));
  CHECK(std::hypot(pole[1][0] - pole[0][0], pole[1][1] - pole[0][1]) == doctest::Approx(0.75));
  for (int i = 0; i < 3; ++i)
    for (int w = 0; w < 3; ++w)
      CHECK(std::hypot(pole[i][0] - t.waypoints_m[w][0], pole[i][1] - t.waypoints_m[w][1]) >= 0.7);
  CHECK(t.arena.x_max_m - pole[2][0] <= 0.3f + 1e-6f);
}

TEST_CASE("a small task file loads; unspecified values keep their defaults") {
  const Task t = load_task(write_tmp("good.yaml", kGood));
  CHECK(t.laps == 2);
  CHECK(t.cost.w_z == doctest::Approx(5.0f));
  CHECK(t.cost.w_xy == doctest::Approx(1.0f));
  CHECK(t.arena.x_min_m == doctest::Approx(-2.0f));
}

TEST_CASE("bad task files give a message naming the problem") {
  CHECK(load_error("laps: [1").find("malformed YAML") != std::string::npos);
  CHECK(load_error("laps: 2\n").find("arena") != std::string::npos);
  std::string s = kGood;
  CHECK(load_error(s + "lapz: 3\n").find("unknown key 'lapz'") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("laps: 2"), 7, "laps: 0"))
            .find("laps") != std::string::npos);
  CHECK(load_error(
            std::string(kGood).replace(std::string(kGood).find("[1, 0, 1]"), 9, "[0.5, 0.8, 1]"))
            .find("obstacle") != std::string::npos);
  CHECK(
      load_error(std::string(kGood).replace(std::string(kGood).find("[-2, 2], y_m"), 7, "[2, -2]"))
          .find("min < max") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("w_z: 5"), 6, "w_z: abc"))
            .find("wrong type") != std::string::npos);
  try {
    (void)load_task("/nonexistent/task.yaml");
    FAIL("no error for a missing file");
  } catch (const ConfigError& e) {
    CHECK(std::string(e.what()).find("not found") != std::string::npos);
  }
}

TEST_CASE("controller and simulator files are validated") {
  OptimizerConfig oc;
  load_optimizer_config(write_tmp("c.yaml", "rollouts: 500\nnoise_std: [1, 1, 0.5, 0.1]\n"), &oc);
  CHECK(oc.rollouts == 500);
  CHECK(oc.noise_std[3] == doctest::Approx(0.1f));
  CHECK_THROWS_AS(load_optimizer_config(write_tmp("c2.yaml", "rollouts: -3\n"), &oc), ConfigError);
  CHECK_THROWS_AS(load_optimizer_config(write_tmp("c3.yaml", "noise_std: [1, 2]\n"), &oc),
                  ConfigError);
  TruthSimConfig t;
  MocapSimConfig m;
  MocapEstimatorConfig e;
  load_sim_config(write_tmp("s.yaml", "ideal: true\nmocap: {latency_ms: 12}\n"), &t, &m, &e);
  CHECK(t.drag.linear_n_s_m[0] == 0.0);
  CHECK(m.latency_ms == doctest::Approx(12.0));
  CHECK_THROWS_AS(load_sim_config(write_tmp("s2.yaml", "mocap: {rate_hz: -1}\n"), &t, &m, &e),
                  ConfigError);
}

std::string task_with(const std::string& extra) { return std::string(kGood) + extra; }

std::string sim_error(const std::string& text) {
  TruthSimConfig t;
  MocapSimConfig m;
  MocapEstimatorConfig e;
  try {
    load_sim_config(write_tmp("se.yaml", text), &t, &m, &e);
  } catch (const ConfigError& ex) {
    return ex.what();
  }
  return {};
}

std::string controller_error(const std::string& text) {
  OptimizerConfig oc;
  try {
    load_optimizer_config(write_tmp("ce.yaml", text), &oc);
  } catch (const ConfigError& ex) {
    return ex.what();
  }
  return {};
}

TEST_CASE("a number that is finite as a double but not as a float is rejected") {
  // 1e39 > FLT_MAX: as a float it is inf (walls vanish, every rollout costs 1e30).
  CHECK(load_error("laps: 2\narena: {x_m: [-1e39, 2], y_m: [-2, 2]}\n"
                   "waypoints_m: [[0, 0, 1], [1, 0, 1]]\n")
            .find("arena.x_m") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("w_z: 5"), 6, "w_z: 1e39"))
            .find("cost.w_z") != std::string::npos);
  CHECK(controller_error("lambda: 1e39\n").find("lambda") != std::string::npos);
  CHECK(controller_error("noise_std: [1, 1, 1e39, 0.05]\n").find("noise_std") != std::string::npos);
}

TEST_CASE("task values outside their physical range are rejected with the key named") {
  CHECK(load_error(task_with("switch_radius_m: 50\n")).find("switch_radius_m") !=
        std::string::npos);
  // Waypoints 1 m apart: a 1.2 m switching radius would complete every leg at once.
  CHECK(load_error(task_with("switch_radius_m: 1.2\n")).find("closer than switch_radius_m") !=
        std::string::npos);
  CHECK(load_error(task_with("start_yaw_rad: 7\n")).find("start_yaw_rad") != std::string::npos);
  CHECK(load_error(task_with("max_time_s: 1e5\n")).find("max_time_s") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("radius_m: 0.1"), 13,
                                              "radius_m: 20"))
            .find("radius_m") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("w_z: 5"), 6, "w_z: 1e7"))
            .find("cost.w_z") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("w_z: 5"), 6,
                                              "obstacle_sharpness: 1e5"))
            .find("obstacle_sharpness") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("z_max_m: 2.5"), 12,
                                              "z_max_m: 2.5, vehicle_radius_m: 3"))
            .find("vehicle_radius_m") != std::string::npos);
}

TEST_CASE("non-scalar values and non-mapping sections are config errors, not YAML exceptions") {
  CHECK(
      load_error(std::string(kGood).replace(std::string(kGood).find("laps: 2"), 7, "laps: [1, 2]"))
          .find("laps") != std::string::npos);
  CHECK(load_error(
            std::string(kGood).replace(std::string(kGood).find("cost: {w_z: 5}"), 14, "cost: 5"))
            .find("cost must be a mapping") != std::string::npos);
  CHECK(load_error(task_with("? [1, 2]\n: 3\n")).find("not a name") != std::string::npos);
  CHECK(controller_error("rollouts: {a: 1}\n").find("rollouts") != std::string::npos);
  CHECK(controller_error("- 1\n- 2\n").find("mapping") != std::string::npos);
  CHECK(sim_error("truth: [1, 2]\n").find("truth must be a mapping") != std::string::npos);
  CHECK(sim_error("mocap: {rate_hz: [100]}\n").find("rate_hz") != std::string::npos);
  CHECK(sim_error("estimator: 3\n").find("estimator must be a mapping") != std::string::npos);
}

TEST_CASE("every task key reaches its field") {
  const Task t = load_task(write_tmp("all_task.yaml", R"(
name: all
laps: 3
switch_radius_m: 0.3
max_time_s: 77
start_yaw_rad: 0.5
arena: {x_m: [-3.1, 3.2], y_m: [-2.3, 2.4], z_max_m: 2.7, floor_z_m: 0.05, vehicle_radius_m: 0.06}
waypoints_m: [[0.1, 0.2, 1.1], [1.3, -0.4, 1.2], [-1.5, 0.6, 0.9]]
obstacles: [{x_m: 0.7, y_m: 1.8, radius_m: 0.11}, {x_m: -0.9, y_m: -1.7, radius_m: 0.12}]
cost: {w_xy: 1.5, w_z: 11, w_attitude: 0.21, w_velocity: 0.12, w_obstacle: 101,
       obstacle_sharpness: 9, w_crash: 12, control_cost_scale: 0.5}
)"));
  CHECK(t.laps == 3);
  CHECK(t.switch_radius_m == 0.3f);
  CHECK(t.max_time_s == 77.f);
  CHECK(t.start_yaw_rad == 0.5f);
  CHECK(t.arena.x_min_m == -3.1f);
  CHECK(t.arena.x_max_m == 3.2f);
  CHECK(t.arena.y_min_m == -2.3f);
  CHECK(t.arena.y_max_m == 2.4f);
  CHECK(t.arena.z_max_m == 2.7f);
  CHECK(t.arena.floor_z_m == 0.05f);
  CHECK(t.arena.vehicle_radius_m == 0.06f);
  REQUIRE(t.n_waypoints == 3);
  CHECK(t.waypoints_m[1][0] == 1.3f);
  CHECK(t.waypoints_m[1][1] == -0.4f);
  CHECK(t.waypoints_m[2][2] == 0.9f);
  REQUIRE(t.arena.n_obstacles == 2);
  CHECK(t.arena.obs_x_m[1] == -0.9f);
  CHECK(t.arena.obs_y_m[1] == -1.7f);
  CHECK(t.arena.obs_radius_m[1] == 0.12f);
  CHECK(t.arena.obs_radius_m[0] == 0.11f);
  CHECK(t.cost.w_xy == 1.5f);
  CHECK(t.cost.w_z == 11.f);
  CHECK(t.cost.w_attitude == 0.21f);
  CHECK(t.cost.w_velocity == 0.12f);
  CHECK(t.cost.w_obstacle == 101.f);
  CHECK(t.cost.obstacle_sharpness == 9.f);
  CHECK(t.cost.w_crash == 12.f);
  CHECK(t.cost.control_cost_scale == 0.5f);
}

TEST_CASE("every controller key reaches its field") {
  OptimizerConfig oc;
  load_optimizer_config(write_tmp("all_ctrl.yaml", R"(
rollouts: 333
horizon: 44
dt_s: 0.01
iterations: 4
lambda: 0.7
noise_std: [0.6, 0.7, 0.3, 0.02]
noise_hold_steps: 3
threads: 1
seed: 12345678901
backend: cpu
weighting: per_step
terminal_weight: 12.5
terminal_grid_m: 0.04
terminal_clearance_m: 0.07
stall_time_s: 2.5
stall_progress_m: 0.2
stall_noise_scale: 3.5
stall_terminal_scale: 7
)"),
                        &oc);
  CHECK(oc.rollouts == 333);
  CHECK(oc.horizon == 44);
  CHECK(oc.dt_s == 0.01f);
  CHECK(oc.iterations == 4);
  CHECK(oc.lambda == 0.7f);
  CHECK(oc.noise_std[0] == 0.6f);
  CHECK(oc.noise_std[1] == 0.7f);
  CHECK(oc.noise_std[2] == 0.3f);
  CHECK(oc.noise_std[3] == 0.02f);
  CHECK(oc.noise_hold_steps == 3);
  CHECK(oc.threads == 1);
  CHECK(oc.seed == 12345678901ULL);
  CHECK(oc.backend == Backend::kCpu);
  CHECK(oc.weighting == Weighting::kPerStep);  // the default is kTotal
  CHECK(oc.terminal_weight == 12.5f);
  CHECK(oc.terminal_grid_m == 0.04f);
  CHECK(oc.terminal_clearance_m == 0.07f);
  CHECK(oc.stall_time_s == 2.5f);
  CHECK(oc.stall_progress_m == 0.2f);
  CHECK(oc.stall_noise_scale == 3.5f);
  CHECK(oc.stall_terminal_scale == 7.f);
  // backend: cuda and the sub-rollout keys reach their fields too (the CPU-only, unsampled
  // options above are off then).
  OptimizerConfig cu;
  load_optimizer_config(write_tmp("cuda_ctrl.yaml", "backend: cuda\nsubrollouts: 8\n"
                                                    "variance: confidence\ncuda_kernel: plain\n"),
                        &cu);
  CHECK(cu.backend == Backend::kCuda);  // the default is kCpu
  CHECK(cu.subrollouts == 8);            // the default is 1
  CHECK(cu.variance == SubrolloutVariance::kConfidence);  // the default is kAuto
  CHECK(cu.cuda_kernel == CudaKernel::kPlain);            // the default is kAuto
}

TEST_CASE("weighting is per_step or total; per_step, terminal and stall load for either backend") {
  OptimizerConfig oc;
  load_optimizer_config(write_tmp("w_total.yaml", "weighting: total\n"), &oc);
  CHECK(oc.weighting == Weighting::kTotal);
  CHECK_THROWS_WITH_AS(load_optimizer_config(write_tmp("w_bad.yaml", "weighting: step\n"), &oc),
                       doctest::Contains("weighting"), ConfigError);
  CHECK_THROWS_AS(load_optimizer_config(write_tmp("w_seq.yaml", "weighting: [total]\n"), &oc),
                  ConfigError);
  // The CUDA backend takes them as the CPU one does (loading needs no device).
  OptimizerConfig cu;
  CHECK_NOTHROW(load_optimizer_config(
      write_tmp("w_cuda.yaml",
                "backend: cuda\nweighting: per_step\nterminal_weight: 1\nstall_time_s: 2\n"),
      &cu));
  CHECK(cu.backend == Backend::kCuda);
  CHECK(cu.weighting == Weighting::kPerStep);  // the default is kTotal
  CHECK(cu.terminal_weight == 1.f);            // the default is 0
  CHECK(cu.stall_time_s == 2.f);               // the default is 0
  CHECK_THROWS_WITH_AS(load_optimizer_config(write_tmp("t_neg.yaml", "terminal_weight: -1\n"), &oc),
                       doctest::Contains("terminal_weight"), ConfigError);
  CHECK_THROWS_WITH_AS(load_optimizer_config(write_tmp("s_bad.yaml", "stall_noise_scale: 0.5\n"), &oc),
                       doctest::Contains("stall_noise_scale"), ConfigError);
}

TEST_CASE("the controller's sub-rollout keys are range-checked and name the key") {
  OptimizerConfig oc;
  CHECK_THROWS_WITH_AS(load_optimizer_config(write_tmp("m_big.yaml", "subrollouts: 33\n"), &oc),
                       doctest::Contains("subrollouts must be in [1, 32]"), ConfigError);
  CHECK_THROWS_WITH_AS(load_optimizer_config(write_tmp("v_bad.yaml", "variance: eq1\n"), &oc),
                       doctest::Contains("key 'variance' must be"), ConfigError);
  CHECK_THROWS_WITH_AS(
      load_optimizer_config(write_tmp("v_mean.yaml", "subrollouts: 4\nvariance: mean\n"), &oc),
      doctest::Contains("identical copies"), ConfigError);
  CHECK_THROWS_WITH_AS(load_optimizer_config(write_tmp("k_bad.yaml", "cuda_kernel: fastest\n"), &oc),
                       doctest::Contains("key 'cuda_kernel' must be"), ConfigError);
}

TEST_CASE("per_step, the terminal cost and stall settings load with sampled sub-rollouts") {
  for (const char* sampled : {"subrollouts: 4\n", "variance: mixture\n", "variance: confidence\n",
                              "subrollouts: 1\nvariance: mean\n"}) {
    CAPTURE(sampled);
    OptimizerConfig oc;
    CHECK_NOTHROW(load_optimizer_config(
        write_tmp("sampled.yaml", std::string("weighting: per_step\nterminal_weight: 1\n"
                                              "stall_time_s: 2\n") +
                                      sampled),
        &oc));
    CHECK(oc.weighting == Weighting::kPerStep);
    CHECK(oc.terminal_weight == 1.f);
    CHECK(oc.stall_time_s == 2.f);
  }
}

TEST_CASE("the controller's backend key takes cpu or cuda only") {
  OptimizerConfig oc;
  oc.backend = Backend::kCuda;
  load_optimizer_config(write_tmp("be_cpu.yaml", "backend: cpu\n"), &oc);
  CHECK(oc.backend == Backend::kCpu);
  CHECK_THROWS_AS(load_optimizer_config(write_tmp("be_bad.yaml", "backend: gpu\n"), &oc),
                  ConfigError);
  CHECK_THROWS_AS(load_optimizer_config(write_tmp("be_seq.yaml", "backend: [cuda]\n"), &oc),
                  ConfigError);
}

TEST_CASE("every simulator key reaches its field") {
  TruthSimConfig t;
  MocapSimConfig m;
  MocapEstimatorConfig e;
  load_sim_config(write_tmp("all_sim.yaml", R"(
truth:
  thrust_gain_sigma: 0.03
  battery_sag_per_s: 0.001
  motor_lag: false
  drag: false
  rate_bandwidth_per_s: 12
  gyro_noise_rad_s: 0.04
  wind: true
  wind_gust_sigma_n: 0.007
  rate_disturbance_rad_s: 0.2
  rate_disturbance_time_constant_s: 0.4
  max_rate_rp_rad_s: 4.5
  max_rate_yaw_rad_s: 2.2
  true_mass_kg: 0.031
mocap: {rate_hz: 120, position_noise_m: 0.0015, attitude_noise_rad: 0.004, latency_ms: 7,
        jitter_ms: 1.5, dropout_probability: 0.003}
estimator: {compensate_latency: false, stale_timeout_ms: 70}
)"),
                  &t, &m, &e);
  CHECK(t.thrust_gain.sigma == 0.03);
  CHECK(t.battery_sag.rate_per_s == 0.001);
  CHECK(t.motor_lag.tau_up_s == 0.0);
  CHECK(t.motor_lag.tau_down_s == 0.0);
  CHECK(t.drag.linear_n_s_m[2] == 0.0);
  CHECK(t.drag.quadratic_n_s2_m2[0] == 0.0);
  CHECK(t.rate_loop.bandwidth_per_s == 12.0);
  CHECK(t.rate_loop.gyro_noise_rad_s == 0.04);
  CHECK(t.wind.gust_sigma_n == 0.007);
  CHECK(t.rate_loop.disturbance_rad_s == 0.2);
  CHECK(t.rate_loop.disturbance_time_constant_s == 0.4);
  CHECK(t.rate_loop.max_rate_rp_rad_s == 4.5);
  CHECK(t.rate_loop.max_rate_yaw_rad_s == 2.2);
  CHECK(t.mass.mass_kg == 0.031);
  CHECK(m.rate_hz == 120.0);
  CHECK(m.position_noise_m == 0.0015);
  CHECK(m.attitude_noise_rad == 0.004);
  CHECK(m.latency_ms == 7.0);
  CHECK(m.jitter_ms == 1.5);
  CHECK(m.dropout_probability == 0.003);
  CHECK_FALSE(e.compensate_latency);
  CHECK(e.stale_timeout_ms == 70.0);
}

TEST_CASE("under ideal: true, a key that sets an effect's value makes the effect act") {
  auto ideal_with = [](const std::string& key_value) {
    TruthSimConfig t;
    MocapSimConfig m;
    MocapEstimatorConfig e;
    load_sim_config(write_tmp("ideal_key.yaml", "ideal: true\ntruth: {" + key_value + "}\n"), &t,
                    &m, &e);
    return t;
  };
  const TruthSimConfig ideal = TruthSimConfig::ideal();
  CHECK(ideal.thrust_gain.sigma == 0.0);
  CHECK(ideal_with("thrust_gain_sigma: 0.05").thrust_gain.sigma == 0.05);
  CHECK(ideal_with("battery_sag_per_s: 0.002").battery_sag.rate_per_s == 0.002);
  CHECK(ideal_with("rate_bandwidth_per_s: 15").rate_loop.bandwidth_per_s == 15.0);
  CHECK(ideal_with("gyro_noise_rad_s: 0.05").rate_loop.gyro_noise_rad_s == 0.05);
  CHECK(ideal_with("max_rate_rp_rad_s: 4").rate_loop.max_rate_rp_rad_s == 4.0);
  CHECK(ideal_with("max_rate_yaw_rad_s: 2").rate_loop.max_rate_yaw_rad_s == 2.0);
  CHECK(ideal_with("wind_gust_sigma_n: 0.01").wind.gust_sigma_n == 0.01);
  CHECK(ideal_with("wind: true").wind.gust_sigma_n == 0.005);
  CHECK(ideal_with("true_mass_kg: 0.03").mass.mass_kg == 0.03);
  CHECK(ideal_with("motor_lag: true").motor_lag.tau_up_s == TruthMotorLag{}.tau_up_s);
  CHECK(ideal_with("drag: true").drag.linear_n_s_m[0] == TruthDrag{}.linear_n_s_m[0]);
  // The rest of the ideal vehicle stays neutral.
  const TruthSimConfig t = ideal_with("thrust_gain_sigma: 0.05");
  CHECK(t.battery_sag.rate_per_s == 0.0);
  CHECK(t.drag.linear_n_s_m[0] == 0.0);
  CHECK(t.rate_loop.gyro_noise_rad_s == 0.0);
  // Keys that would still have no effect are rejected.
  CHECK(sim_error("truth: {wind: false, wind_gust_sigma_n: 0.01}\n").find("wind is false") !=
        std::string::npos);
  CHECK(sim_error("ideal: true\ntruth: {rate_disturbance_time_constant_s: 0.3}\n")
            .find("rate_disturbance_rad_s is 0") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
