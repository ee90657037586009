#include "apps/config_io.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include <yaml-cpp/yaml.h>

namespace pi2rh {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw ConfigError(path + ": " + what);
}

YAML::Node load_file(const std::string& path) {
  if (!std::filesystem::exists(path)) fail(path, "file not found");
  try {
    YAML::Node n = YAML::LoadFile(path);
    if (!n.IsMap()) fail(path, "expected a mapping at the top level");
    return n;
  } catch (const YAML::Exception& e) {
    fail(path, std::string("malformed YAML: ") + e.what());
  }
}

template <typename T>
T get(const std::string& path, const YAML::Node& n, const std::string& key) {
  try {
    return n.as<T>();
  } catch (const YAML::Exception&) {
    std::ostringstream m;
    m << "key '" << key << "' (line " << n.Mark().line + 1 << ") has the wrong type";
    fail(path, m.str());
  }
}

float finite_float(const std::string& path, const YAML::Node& n, const std::string& key) {
  const double v = get<double>(path, n, key);
  if (!std::isfinite(v)) fail(path, "key '" + key + "' must be a finite number");
  return static_cast<float>(v);
}

void check_keys(const std::string& path, const YAML::Node& n, const std::set<std::string>& allowed,
                const std::string& where) {
  for (const auto& kv : n) {
    const std::string k = kv.first.as<std::string>();
    if (!allowed.count(k))
      fail(path, "unknown key '" + k + "'" + (where.empty() ? "" : " in " + where));
  }
}

void read_pair(const std::string& path, const YAML::Node& n, const std::string& key, float* lo,
               float* hi) {
  if (!n.IsSequence() || n.size() != 2) fail(path, "key '" + key + "' must be [min, max]");
  *lo = finite_float(path, n[0], key);
  *hi = finite_float(path, n[1], key);
  if (!(*lo < *hi)) fail(path, "key '" + key + "' must have min < max");
}

}  // namespace

Task load_task(const std::string& path) {
  const YAML::Node root = load_file(path);
  check_keys(path, root,
             {"name", "laps", "switch_radius_m", "max_time_s", "start_yaw_rad", "arena",
              "waypoints_m", "obstacles", "cost"},
             "");
  Task t;
  if (root["laps"]) t.laps = get<int>(path, root["laps"], "laps");
  if (t.laps < 1 || t.laps > 100) fail(path, "laps must be in [1, 100]");
  if (root["switch_radius_m"])
    t.switch_radius_m = finite_float(path, root["switch_radius_m"], "switch_radius_m");
  if (!(t.switch_radius_m > 0.f)) fail(path, "switch_radius_m must be > 0");
  if (root["max_time_s"]) t.max_time_s = finite_float(path, root["max_time_s"], "max_time_s");
  if (!(t.max_time_s > 0.f && t.max_time_s <= 3600.f))
    fail(path, "max_time_s must be in (0, 3600]");
  if (root["start_yaw_rad"])
    t.start_yaw_rad = finite_float(path, root["start_yaw_rad"], "start_yaw_rad");

  const YAML::Node arena = root["arena"];
  if (!arena || !arena.IsMap()) fail(path, "missing 'arena' section");
  check_keys(path, arena, {"x_m", "y_m", "z_max_m", "floor_z_m", "vehicle_radius_m"}, "arena");
  if (!arena["x_m"] || !arena["y_m"]) fail(path, "arena needs x_m and y_m as [min, max]");
  read_pair(path, arena["x_m"], "arena.x_m", &t.arena.x_min_m, &t.arena.x_max_m);
  read_pair(path, arena["y_m"], "arena.y_m", &t.arena.y_min_m, &t.arena.y_max_m);
  if (arena["z_max_m"]) t.arena.z_max_m = finite_float(path, arena["z_max_m"], "arena.z_max_m");
  if (arena["floor_z_m"])
    t.arena.floor_z_m = finite_float(path, arena["floor_z_m"], "arena.floor_z_m");
  if (arena["vehicle_radius_m"])
    t.arena.vehicle_radius_m =
        finite_float(path, arena["vehicle_radius_m"], "arena.vehicle_radius_m");
  if (!(t.arena.z_max_m > t.arena.floor_z_m)) fail(path, "arena.z_max_m must be above floor_z_m");
  if (!(t.arena.vehicle_radius_m >= 0.f)) fail(path, "arena.vehicle_radius_m must be >= 0");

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
      t.waypoints_m[i][j] = finite_float(path, w[static_cast<size_t>(j)], "waypoints_m");
    const Contact c =
        arena_contact(t.arena, t.waypoints_m[i][0], t.waypoints_m[i][1], t.waypoints_m[i][2]);
    if (c != Contact::kNone)
      fail(path, "waypoint " + std::to_string(i) + " is not free space (" + to_string(c) + ")");
  }

  const YAML::Node obs = root["obstacles"];
  if (obs) {
    if (!obs.IsSequence()) fail(path, "obstacles must be a list of {x_m, y_m, radius_m}");
    if (obs.size() > static_cast<size_t>(kMaxObstacles))
      fail(path, "at most " + std::to_string(kMaxObstacles) + " obstacles");
    t.arena.n_obstacles = static_cast<int>(obs.size());
    for (int i = 0; i < t.arena.n_obstacles; ++i) {
      const YAML::Node o = obs[static_cast<size_t>(i)];
      if (!o.IsMap() || !o["x_m"] || !o["y_m"] || !o["radius_m"])
        fail(path, "obstacle " + std::to_string(i) + " needs x_m, y_m, radius_m");
      check_keys(path, o, {"x_m", "y_m", "radius_m"}, "obstacle " + std::to_string(i));
      t.arena.obs_x_m[i] = finite_float(path, o["x_m"], "x_m");
      t.arena.obs_y_m[i] = finite_float(path, o["y_m"], "y_m");
      t.arena.obs_radius_m[i] = finite_float(path, o["radius_m"], "radius_m");
      if (!(t.arena.obs_radius_m[i] > 0.f))
        fail(path, "obstacle " + std::to_string(i) + " radius_m must be > 0");
    }
    for (int i = 0; i < t.n_waypoints; ++i) {
      if (arena_contact(t.arena, t.waypoints_m[i][0], t.waypoints_m[i][1], t.waypoints_m[i][2]) !=
          Contact::kNone) {
        fail(path, "waypoint " + std::to_string(i) + " lies inside an obstacle");
      }
    }
  }

  const YAML::Node cost = root["cost"];
  if (cost) {
    check_keys(path, cost,
               {"w_xy", "w_z", "w_attitude", "w_velocity", "w_obstacle", "obstacle_sharpness",
                "w_crash", "control_cost_scale"},
               "cost");
    auto set = [&](const char* k, float* v) {
      if (cost[k]) *v = finite_float(path, cost[k], std::string("cost.") + k);
      if (*v < 0.f) fail(path, std::string("cost.") + k + " must be >= 0");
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
  return t;
}

void load_optimizer_config(const std::string& path, OptimizerConfig* cfg) {
  const YAML::Node root = load_file(path);
  check_keys(path, root,
             {"rollouts", "horizon", "dt_s", "iterations", "lambda", "noise_std",
              "noise_hold_steps", "threads", "seed"},
             "");
  if (root["noise_hold_steps"])
    cfg->noise_hold_steps = get<int>(path, root["noise_hold_steps"], "noise_hold_steps");
  if (root["rollouts"]) cfg->rollouts = get<int>(path, root["rollouts"], "rollouts");
  if (root["horizon"]) cfg->horizon = get<int>(path, root["horizon"], "horizon");
  if (root["dt_s"]) cfg->dt_s = finite_float(path, root["dt_s"], "dt_s");
  if (root["iterations"]) cfg->iterations = get<int>(path, root["iterations"], "iterations");
  if (root["lambda"]) cfg->lambda = finite_float(path, root["lambda"], "lambda");
  if (root["threads"]) cfg->threads = get<int>(path, root["threads"], "threads");
  if (root["seed"]) cfg->seed = get<std::uint64_t>(path, root["seed"], "seed");
  if (const YAML::Node n = root["noise_std"]) {
    if (!n.IsSequence() || n.size() != kControlDim)
      fail(path, "noise_std must be [roll_rate, pitch_rate, yaw_rate, thrust_n]");
    for (int c = 0; c < kControlDim; ++c)
      cfg->noise_std[c] = finite_float(path, n[static_cast<size_t>(c)], "noise_std");
  }
  if (std::string e = cfg->validate(); !e.empty()) fail(path, e);
}

void load_sim_config(const std::string& path, TruthSimConfig* truth, MocapSimConfig* mocap,
                     MocapEstimatorConfig* estimator) {
  const YAML::Node root = load_file(path);
  check_keys(path, root, {"ideal", "truth", "mocap", "estimator"}, "");
  if (root["ideal"] && get<bool>(path, root["ideal"], "ideal")) *truth = TruthSimConfig::ideal();
  if (const YAML::Node t = root["truth"]) {
    check_keys(path, t,
               {"thrust_gain_sigma", "battery_sag_per_s", "motor_lag", "drag",
                "rate_bandwidth_per_s", "gyro_noise_rad_s", "wind", "wind_gust_sigma_n",
                "rate_disturbance_rad_s", "rate_disturbance_time_constant_s", "max_rate_rp_rad_s",
                "max_rate_yaw_rad_s", "true_mass_kg"},
               "truth");
    if (t["rate_disturbance_rad_s"]) {
      truth->rate_loop.disturbance_rad_s =
          get<double>(path, t["rate_disturbance_rad_s"], "rate_disturbance_rad_s");
      truth->rate_loop.disturbance_enabled = truth->rate_loop.disturbance_rad_s > 0.0;
    }
    if (t["rate_disturbance_time_constant_s"])
      truth->rate_loop.disturbance_time_constant_s = get<double>(
          path, t["rate_disturbance_time_constant_s"], "rate_disturbance_time_constant_s");
    if (t["max_rate_rp_rad_s"])
      truth->rate_loop.max_rate_rp_rad_s =
          get<double>(path, t["max_rate_rp_rad_s"], "max_rate_rp_rad_s");
    if (t["max_rate_yaw_rad_s"])
      truth->rate_loop.max_rate_yaw_rad_s =
          get<double>(path, t["max_rate_yaw_rad_s"], "max_rate_yaw_rad_s");
    if (t["true_mass_kg"]) {
      truth->mass.enabled = true;
      truth->mass.mass_kg = get<double>(path, t["true_mass_kg"], "true_mass_kg");
    }
    if (t["thrust_gain_sigma"])
      truth->thrust_gain.sigma = get<double>(path, t["thrust_gain_sigma"], "thrust_gain_sigma");
    if (t["battery_sag_per_s"])
      truth->battery_sag.rate_per_s =
          get<double>(path, t["battery_sag_per_s"], "battery_sag_per_s");
    if (t["motor_lag"]) truth->motor_lag.enabled = get<bool>(path, t["motor_lag"], "motor_lag");
    if (t["drag"]) truth->drag.enabled = get<bool>(path, t["drag"], "drag");
    if (t["rate_bandwidth_per_s"])
      truth->rate_loop.bandwidth_per_s =
          get<double>(path, t["rate_bandwidth_per_s"], "rate_bandwidth_per_s");
    if (t["gyro_noise_rad_s"])
      truth->rate_loop.gyro_noise_rad_s =
          get<double>(path, t["gyro_noise_rad_s"], "gyro_noise_rad_s");
    if (t["wind"]) truth->wind.enabled = get<bool>(path, t["wind"], "wind");
    if (t["wind_gust_sigma_n"])
      truth->wind.gust_sigma_n = get<double>(path, t["wind_gust_sigma_n"], "wind_gust_sigma_n");
  }
  if (const YAML::Node m = root["mocap"]) {
    check_keys(path, m,
               {"rate_hz", "position_noise_m", "attitude_noise_rad", "latency_ms", "jitter_ms",
                "dropout_probability"},
               "mocap");
    if (m["rate_hz"]) mocap->rate_hz = get<double>(path, m["rate_hz"], "rate_hz");
    if (m["position_noise_m"])
      mocap->position_noise_m = get<double>(path, m["position_noise_m"], "position_noise_m");
    if (m["attitude_noise_rad"])
      mocap->attitude_noise_rad = get<double>(path, m["attitude_noise_rad"], "attitude_noise_rad");
    if (m["latency_ms"]) mocap->latency_ms = get<double>(path, m["latency_ms"], "latency_ms");
    if (m["jitter_ms"]) mocap->jitter_ms = get<double>(path, m["jitter_ms"], "jitter_ms");
    if (m["dropout_probability"])
      mocap->dropout_probability =
          get<double>(path, m["dropout_probability"], "dropout_probability");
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
