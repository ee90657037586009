#include "apps/config_io.h"

#include "apps/yaml_util.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include <yaml-cpp/yaml.h>

namespace pi2rh {
namespace {

using namespace yaml;

// `wind: true` without a gust std: 5 mN gusts, the truth simulator's former default.
constexpr double kDefaultGustSigmaN = 0.005;

Task read_task(const std::string& path, const YAML::Node& root) {
  check_keys(path, root,
             {"name", "laps", "switch_radius_m", "max_time_s", "start_yaw_rad", "arena",
              "waypoints_m", "obstacles", "cost"},
             "");
  Task t;
  if (root["laps"]) t.laps = get<int>(path, root["laps"], "laps");
  if (root["switch_radius_m"])
    t.switch_radius_m = any_float(path, root["switch_radius_m"], "switch_radius_m");
  if (root["max_time_s"]) t.max_time_s = any_float(path, root["max_time_s"], "max_time_s");
  if (root["start_yaw_rad"])
    t.start_yaw_rad = any_float(path, root["start_yaw_rad"], "start_yaw_rad");

  const YAML::Node arena = root["arena"];
  if (!arena || !arena.IsMap()) fail(path, "missing 'arena' section");
  check_keys(path, arena, {"x_m", "y_m", "z_max_m", "floor_z_m", "vehicle_radius_m"}, "arena");
  if (!arena["x_m"] || !arena["y_m"]) fail(path, "arena needs x_m and y_m as [min, max]");
  read_pair(path, arena["x_m"], "arena.x_m", &t.arena.x_min_m, &t.arena.x_max_m);
  read_pair(path, arena["y_m"], "arena.y_m", &t.arena.y_min_m, &t.arena.y_max_m);
  if (arena["z_max_m"]) t.arena.z_max_m = any_float(path, arena["z_max_m"], "arena.z_max_m");
  if (arena["floor_z_m"])
    t.arena.floor_z_m = any_float(path, arena["floor_z_m"], "arena.floor_z_m");
  if (arena["vehicle_radius_m"])
    t.arena.vehicle_radius_m = any_float(path, arena["vehicle_radius_m"], "arena.vehicle_radius_m");

  const YAML::Node wps = root["waypoints_m"];
  if (!wps || !wps.IsSequence() || wps.size() < 2)
    fail(path, "waypoints_m must list at least 2 points [x, y, z]");
  if (wps.size() > static_cast<size_t>(kMaxWaypoints))
    fail(path, "at most " + std::to_string(kMaxWaypoints) + " waypoints");
  t.n_waypoints = static_cast<int>(wps.size());
  for (int i = 0; i < t.n_waypoints; ++i) {
    const YAML::Node w = wps[static_cast<size_t>(i)];
    if (!w.IsSequence() || w.size() != 3)
      fail(path, "waypoint " + std::to_string(i) + " must be [x, y, z]");
    for (int j = 0; j < 3; ++j)
      t.waypoints_m[i][j] = any_float(path, w[static_cast<size_t>(j)], "waypoints_m");
  }

  if (const YAML::Node obs = root["obstacles"]) {
    if (!obs.IsSequence()) fail(path, "obstacles must be a list of {x_m, y_m, radius_m}");
    if (obs.size() > static_cast<size_t>(kMaxObstacles))
      fail(path, "at most " + std::to_string(kMaxObstacles) + " obstacles");
    t.arena.n_obstacles = static_cast<int>(obs.size());
    for (int i = 0; i < t.arena.n_obstacles; ++i) {
      const YAML::Node o = obs[static_cast<size_t>(i)];
      const std::string name = "obstacle " + std::to_string(i);
      if (!o.IsMap() || !o["x_m"] || !o["y_m"] || !o["radius_m"])
        fail(path, name + " needs x_m, y_m, radius_m");
      check_keys(path, o, {"x_m", "y_m", "radius_m"}, name);
      t.arena.obs_x_m[i] = any_float(path, o["x_m"], "x_m");
      t.arena.obs_y_m[i] = any_float(path, o["y_m"], "y_m");
      t.arena.obs_radius_m[i] = any_float(path, o["radius_m"], "radius_m");
    }
  }

  if (const YAML::Node cost = root["cost"]) {
    check_keys(path, cost,
               {"w_xy", "w_z", "w_attitude", "w_velocity", "w_obstacle", "obstacle_sharpness",
                "w_crash", "control_cost_scale"},
               "cost");
    auto set = [&](const char* k, float* v) {
      if (cost[k]) *v = any_float(path, cost[k], std::string("cost.") + k);
    };
    set("w_xy", &t.cost.w_xy);
    set("w_z", &t.cost.w_z);
    set("w_attitude", &t.cost.w_attitude);
    set("w_velocity", &t.cost.w_velocity);
    set("w_obstacle", &t.cost.w_obstacle);
    set("obstacle_sharpness", &t.cost.obstacle_sharpness);
    set("w_crash", &t.cost.w_crash);
    set("control_cost_scale", &t.cost.control_cost_scale);
  }
  if (std::string e = t.validate(); !e.empty()) fail(path, e);
  return t;
}

void read_optimizer_config(const std::string& path, const YAML::Node& root, OptimizerConfig* cfg) {
  check_keys(path, root,
             {"rollouts", "horizon", "dt_s", "iterations", "lambda", "noise_std",
              "noise_hold_steps", "threads", "seed", "backend", "subrollouts", "variance",
              "cuda_kernel", "weighting", "terminal_weight", "terminal_grid_m",
              "terminal_clearance_m", "stall_time_s", "stall_progress_m", "stall_noise_scale",
              "stall_terminal_scale"},
             "");
  if (root["weighting"]) {
    const std::string w = get<std::string>(path, root["weighting"], "weighting");
    if (!parse_weighting(w, &cfg->weighting))
      fail(path, "key 'weighting' must be per_step or total (got '" + w + "')");
  }
  auto set = [&](const char* k, float* v) {
    if (root[k]) *v = any_float(path, root[k], k);
  };
  set("terminal_weight", &cfg->terminal_weight);
  set("terminal_grid_m", &cfg->terminal_grid_m);
  set("terminal_clearance_m", &cfg->terminal_clearance_m);
  set("stall_time_s", &cfg->stall_time_s);
  set("stall_progress_m", &cfg->stall_progress_m);
  set("stall_noise_scale", &cfg->stall_noise_scale);
  set("stall_terminal_scale", &cfg->stall_terminal_scale);
  if (root["backend"]) {
    const std::string b = get<std::string>(path, root["backend"], "backend");
    if (!parse_backend(b, &cfg->backend))
      fail(path, "key 'backend' must be cpu or cuda (got '" + b + "')");
  }
  if (root["variance"]) {
    const std::string v = get<std::string>(path, root["variance"], "variance");
    if (!parse_variance(v, &cfg->variance))
      fail(path, "key 'variance' must be auto, mean, mixture or confidence (got '" + v + "')");
  }
  if (root["cuda_kernel"]) {
    const std::string k = get<std::string>(path, root["cuda_kernel"], "cuda_kernel");
    if (!parse_cuda_kernel(k, &cfg->cuda_kernel))
      fail(path, "key 'cuda_kernel' must be auto, plain or fast (got '" + k + "')");
  }
  if (root["subrollouts"]) cfg->subrollouts = get<int>(path, root["subrollouts"], "subrollouts");
  if (root["noise_hold_steps"])
    cfg->noise_hold_steps = get<int>(path, root["noise_hold_steps"], "noise_hold_steps");
  if (root["rollouts"]) cfg->rollouts = get<int>(path, root["rollouts"], "rollouts");
  if (root["horizon"]) cfg->horizon = get<int>(path, root["horizon"], "horizon");
  if (root["dt_s"]) cfg->dt_s = any_float(path, root["dt_s"], "dt_s");
  if (root["iterations"]) cfg->iterations = get<int>(path, root["iterations"], "iterations");
  if (root["lambda"]) cfg->lambda = any_float(path, root["lambda"], "lambda");
  if (root["threads"]) cfg->threads = get<int>(path, root["threads"], "threads");
  if (root["seed"]) cfg->seed = get<std::uint64_t>(path, root["seed"], "seed");
  if (const YAML::Node n = root["noise_std"]) {
    if (!n.IsSequence() || n.size() != kControlDim)
      fail(path, "noise_std must be [roll_rate, pitch_rate, yaw_rate, thrust_n]");
    for (int c = 0; c < kControlDim; ++c)
      cfg->noise_std[c] = any_float(path, n[static_cast<size_t>(c)], "noise_std");
  }
  if (std::string e = cfg->validate(); !e.empty()) fail(path, e);
}

// The truth section. TruthSimConfig has no enable switches: a value acts on its own (neutral values
// switch an effect off, which is what `ideal: true` sets), so a value given here always takes
// effect. A key that would still have no effect is rejected.
void read_truth(const std::string& path, const YAML::Node& t, TruthSimConfig* truth) {
  check_keys(path, t,
             {"thrust_gain_sigma", "battery_sag_per_s", "motor_lag", "drag",
              "rate_bandwidth_per_s", "gyro_noise_rad_s", "wind", "wind_gust_sigma_n",
              "rate_disturbance_rad_s", "rate_disturbance_time_constant_s", "max_rate_rp_rad_s",
              "max_rate_yaw_rad_s", "true_mass_kg"},
             "truth");
  auto num = [&](const char* k, double* v) {
    if (t[k]) *v = get<double>(path, t[k], k);
  };
  auto flag = [&](const char* k) { return get<bool>(path, t[k], k); };
  TruthRateLoop& rl = truth->rate_loop;
  num("thrust_gain_sigma", &truth->thrust_gain.sigma);
  num("battery_sag_per_s", &truth->battery_sag.rate_per_s);
  num("rate_bandwidth_per_s", &rl.bandwidth_per_s);
  num("gyro_noise_rad_s", &rl.gyro_noise_rad_s);
  num("rate_disturbance_rad_s", &rl.disturbance_rad_s);
  num("rate_disturbance_time_constant_s", &rl.disturbance_time_constant_s);
  num("max_rate_rp_rad_s", &rl.max_rate_rp_rad_s);
  num("max_rate_yaw_rad_s", &rl.max_rate_yaw_rad_s);
  num("true_mass_kg", &truth->mass.mass_kg);
  // Switch keys set an effect's values: on, those of the realistic vehicle (TruthSimConfig{});
  // off, the neutral ones.
  if (t["motor_lag"]) truth->motor_lag = flag("motor_lag") ? TruthMotorLag{} : TruthMotorLag{0, 0};
  if (t["drag"]) truth->drag = flag("drag") ? TruthDrag{} : TruthDrag{{0, 0, 0}, {0, 0, 0}};
  if (t["wind"]) {
    truth->wind = TruthWind{};  // no wind
    if (flag("wind")) truth->wind.gust_sigma_n = kDefaultGustSigmaN;
  }
  if (t["wind_gust_sigma_n"]) {
    if (t["wind"] && !flag("wind"))
      fail(path, "truth.wind_gust_sigma_n is set but truth.wind is false");
    num("wind_gust_sigma_n", &truth->wind.gust_sigma_n);
  }
  if (t["rate_disturbance_time_constant_s"] && !(rl.disturbance_rad_s > 0.0))
    fail(path, "truth.rate_disturbance_time_constant_s is set but rate_disturbance_rad_s is 0");
}

void read_sim_config(const std::string& path, const YAML::Node& root, TruthSimConfig* truth,
                     MocapSimConfig* mocap, MocapEstimatorConfig* estimator) {
  check_keys(path, root, {"ideal", "truth", "mocap", "estimator"}, "");
  if (root["ideal"] && get<bool>(path, root["ideal"], "ideal")) *truth = TruthSimConfig::ideal();
  if (const YAML::Node t = root["truth"]) read_truth(path, t, truth);
  if (const YAML::Node m = root["mocap"]) {
    check_keys(path, m,
               {"rate_hz", "position_noise_m", "attitude_noise_rad", "latency_ms", "jitter_ms",
                "dropout_probability"},
               "mocap");
    auto set = [&](const char* k, double* v) {
      if (m[k]) *v = get<double>(path, m[k], k);
    };
    set("rate_hz", &mocap->rate_hz);
    set("position_noise_m", &mocap->position_noise_m);
    set("attitude_noise_rad", &mocap->attitude_noise_rad);
    set("latency_ms", &mocap->latency_ms);
    set("jitter_ms", &mocap->jitter_ms);
    set("dropout_probability", &mocap->dropout_probability);
  }
  if (const YAML::Node e = root["estimator"]) {
    check_keys(path, e, {"compensate_latency", "stale_timeout_ms"}, "estimator");
    if (e["compensate_latency"])
      estimator->compensate_latency =
          get<bool>(path, e["compensate_latency"], "compensate_latency");
    if (e["stale_timeout_ms"])
      estimator->stale_timeout_ms = get<double>(path, e["stale_timeout_ms"], "stale_timeout_ms");
  }
  if (std::string e = truth->validate(); !e.empty()) fail(path, "truth: " + e);
  if (std::string e = mocap->validate(); !e.empty()) fail(path, "mocap: " + e);
  if (std::string e = estimator->validate(); !e.empty()) fail(path, "estimator: " + e);
}

}  // namespace

Task load_task(const std::string& path) {
  return guarded(path, [&](const YAML::Node& r) { return read_task(path, r); });
}

void load_optimizer_config(const std::string& path, OptimizerConfig* cfg) {
  guarded(path, [&](const YAML::Node& r) { read_optimizer_config(path, r, cfg); });
}

void load_sim_config(const std::string& path, TruthSimConfig* truth, MocapSimConfig* mocap,
                     MocapEstimatorConfig* estimator) {
  guarded(path, [&](const YAML::Node& r) { read_sim_config(path, r, truth, mocap, estimator); });
}

std::string task_to_json(const Task& t, const std::string& name) {
  std::ostringstream o;
  o.precision(9);
  o << "{\"name\": \"" << name << "\", \"arena\": {\"x_min_m\": " << t.arena.x_min_m
    << ", \"x_max_m\": " << t.arena.x_max_m << ", \"y_min_m\": " << t.arena.y_min_m
    << ", \"y_max_m\": " << t.arena.y_max_m << ", \"z_max_m\": " << t.arena.z_max_m
    << ", \"floor_z_m\": " << t.arena.floor_z_m
    << ", \"vehicle_radius_m\": " << t.arena.vehicle_radius_m << "}, \"obstacles\": [";
  for (int i = 0; i < t.arena.n_obstacles; ++i) {
    o << (i ? ", " : "") << "{\"x_m\": " << t.arena.obs_x_m[i]
      << ", \"y_m\": " << t.arena.obs_y_m[i] << ", \"radius_m\": " << t.arena.obs_radius_m[i]
      << "}";
  }
  o << "], \"waypoints\": [";
  for (int i = 0; i < t.n_waypoints; ++i) {
    o << (i ? ", " : "") << "[" << t.waypoints_m[i][0] << ", " << t.waypoints_m[i][1] << ", "
      << t.waypoints_m[i][2] << "]";
  }
  o << "], \"switch_radius_m\": " << t.switch_radius_m << ", \"laps\": " << t.laps
    << ", \"cost\": {\"w_obstacle\": " << t.cost.w_obstacle
    << ", \"obstacle_sharpness\": " << t.cost.obstacle_sharpness << ", \"w_xy\": " << t.cost.w_xy
    << ", \"w_z\": " << t.cost.w_z << ", \"w_attitude\": " << t.cost.w_attitude
    << ", \"w_velocity\": " << t.cost.w_velocity << ", \"w_crash\": " << t.cost.w_crash << "}}\n";
  return o.str();
}

}  // namespace pi2rh
