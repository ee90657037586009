#include "apps/config_io.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include <yaml-cpp/yaml.h>

#include "apps/yaml_util.h"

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
             {"rollouts",
              "horizon",
              "dt_s",
              "iterations",
              "lambda",
              "noise_std",
              "noise_hold_steps",
              "threads",
              "seed",
              "backend",
              "subrollouts",
              "variance",
              "cuda_kernel",
              "weighting",
              "terminal_weight",
              "terminal_grid_m",
              "terminal_clearance_m",
              "stall_time_s",
              "stall_progress_m",
              "stall_noise_scale",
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
             {"thrust_gain_sigma", "battery_sag_per_s", "motor_lag", "drag", "rate_bandwidth_per_s",
              "gyro_noise_rad_s", "wind", "wind_gust_sigma_n", "rate_disturbance_rad_s",
              "rate_disturbance_time_constant_s", "max_rate_rp_rad_s", "max_rate_yaw_rad_s",
              "true_mass_kg"},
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

// A number key of a section into *v when present.
void num_key(const std::string& path, const YAML::Node& sec, const char* key, double* v) {
  if (sec[key]) *v = get<double>(path, sec[key], key);
}

void read_window(const std::string& path, const YAML::Node& n, const std::string& name,
                 const char* extra_key, double* start_s, double* duration_s, double* extra) {
  std::set<std::string> keys{"start_s", "duration_s"};
  if (extra_key != nullptr) keys.insert(extra_key);
  check_keys(path, n, keys, "faults." + name);
  num_key(path, n, "start_s", start_s);
  num_key(path, n, "duration_s", duration_s);
  if (extra_key != nullptr) num_key(path, n, extra_key, extra);
}

void read_faults(const std::string& path, const YAML::Node& f, const SimConfigRefs& r) {
  check_keys(path, f,
             {"stall", "optimizer_error", "link_loss", "land_request_s", "mocap_dropout",
              "mocap_freeze", "mocap_delay", "mocap_noise", "gust"},
             "faults");
  auto need = [&](const char* key, const void* target) {
    if (f[key] && target == nullptr)
      fail(path, std::string("faults.") + key + " is not used by this command");
    return static_cast<bool>(f[key]);
  };
  if (need("stall", r.faults)) {
    const YAML::Node n = f["stall"];
    check_keys(path, n, {"start_s", "duration_ms", "period_s"}, "faults.stall");
    num_key(path, n, "start_s", &r.faults->stall.start_s);
    num_key(path, n, "duration_ms", &r.faults->stall.duration_ms);
    num_key(path, n, "period_s", &r.faults->stall.period_s);
  }
  if (need("optimizer_error", r.faults)) {
    LockstepFaultWindow& w = r.faults->optimizer_error;
    read_window(path, f["optimizer_error"], "optimizer_error", nullptr, &w.start_s, &w.duration_s,
                nullptr);
  }
  if (need("link_loss", r.faults)) {
    LockstepFaultWindow& w = r.faults->link_loss;
    read_window(path, f["link_loss"], "link_loss", nullptr, &w.start_s, &w.duration_s, nullptr);
  }
  if (need("land_request_s", r.faults)) {
    const YAML::Node n = f["land_request_s"];
    if (!n.IsSequence() || n.size() < 1 || n.size() > 2)
      fail(path, "faults.land_request_s must be [t1] or [t1, t2]");
    for (size_t i = 0; i < 2; ++i)
      r.faults->land_request_s[i] =
          i < n.size() ? get<double>(path, n[i], "faults.land_request_s") : -1.0;
  }
  if (need("mocap_dropout", r.mocap)) {
    MocapFaultWindow& w = r.mocap->faults.dropout;
    read_window(path, f["mocap_dropout"], "mocap_dropout", nullptr, &w.start_s, &w.duration_s,
                nullptr);
  }
  if (need("mocap_freeze", r.mocap)) {
    MocapFaultWindow& w = r.mocap->faults.freeze;
    read_window(path, f["mocap_freeze"], "mocap_freeze", nullptr, &w.start_s, &w.duration_s,
                nullptr);
  }
  if (need("mocap_delay", r.mocap)) {
    MocapFaultWindow& w = r.mocap->faults.delay;
    read_window(path, f["mocap_delay"], "mocap_delay", "delay_ms", &w.start_s, &w.duration_s,
                &r.mocap->faults.delay_ms);
  }
  if (need("mocap_noise", r.mocap)) {
    MocapFaultWindow& w = r.mocap->faults.noise;
    read_window(path, f["mocap_noise"], "mocap_noise", "std_m", &w.start_s, &w.duration_s,
                &r.mocap->faults.noise_position_m);
  }
  if (need("gust", r.truth)) {
    const YAML::Node n = f["gust"];
    check_keys(path, n, {"start_s", "duration_s", "force_n"}, "faults.gust");
    TruthGust& g = r.truth->gust;
    num_key(path, n, "start_s", &g.start_s);
    num_key(path, n, "duration_s", &g.duration_s);
    if (const YAML::Node v = n["force_n"]) {
      if (!v.IsSequence() || v.size() != 3) fail(path, "faults.gust.force_n must be [fx, fy, fz]");
      for (size_t i = 0; i < 3; ++i) g.force_n[i] = get<double>(path, v[i], "faults.gust.force_n");
    }
  }
}

void read_sim_config(const std::string& path, const YAML::Node& root, const SimConfigRefs& r) {
  check_keys(path, root, {"ideal", "truth", "mocap", "estimator", "firmware", "faults"}, "");
  for (const char* k : {"truth", "mocap", "estimator", "firmware", "faults"}) {
    const bool have = std::string(k) == "truth"       ? r.truth != nullptr
                      : std::string(k) == "mocap"     ? r.mocap != nullptr
                      : std::string(k) == "estimator" ? r.estimator != nullptr
                      : std::string(k) == "firmware"  ? r.firmware != nullptr
                                                      : true;  // faults: checked per key
    if (root[k] && !have)
      fail(path, std::string("section '") + k + "' is not used by this command");
  }
  TruthSimConfig* truth = r.truth;
  MocapSimConfig* mocap = r.mocap;
  MocapEstimatorConfig* estimator = r.estimator;
  if (root["ideal"] && get<bool>(path, root["ideal"], "ideal")) {
    if (truth == nullptr) fail(path, "key 'ideal' is not used by this command");
    *truth = TruthSimConfig::ideal();
  }
  if (const YAML::Node t = root["truth"]) read_truth(path, t, truth);
  if (const YAML::Node m = root["mocap"]) {
    check_keys(path, m,
               {"rate_hz", "position_noise_m", "attitude_noise_rad", "latency_ms", "jitter_ms",
                "dropout_probability"},
               "mocap");
    num_key(path, m, "rate_hz", &mocap->rate_hz);
    num_key(path, m, "position_noise_m", &mocap->position_noise_m);
    num_key(path, m, "attitude_noise_rad", &mocap->attitude_noise_rad);
    num_key(path, m, "latency_ms", &mocap->latency_ms);
    num_key(path, m, "jitter_ms", &mocap->jitter_ms);
    num_key(path, m, "dropout_probability", &mocap->dropout_probability);
  }
  if (const YAML::Node e = root["estimator"]) {
    check_keys(path, e,
               {"compensate_latency", "stale_timeout_ms", "freeze_frames", "innovation_gate",
                "divergence_frames"},
               "estimator");
    if (e["compensate_latency"])
      estimator->compensate_latency =
          get<bool>(path, e["compensate_latency"], "compensate_latency");
    num_key(path, e, "stale_timeout_ms", &estimator->stale_timeout_ms);
    if (e["freeze_frames"])
      estimator->freeze_frames = get<int>(path, e["freeze_frames"], "freeze_frames");
    num_key(path, e, "innovation_gate", &estimator->innovation_gate);
    if (e["divergence_frames"])
      estimator->divergence_frames = get<int>(path, e["divergence_frames"], "divergence_frames");
  }
  if (const YAML::Node fw = root["firmware"]) {
    check_keys(path, fw,
               {"level_out_timeout_ms", "shutdown_timeout_ms", "attitude_gain_per_s",
                "attitude_bias_sigma_rad"},
               "firmware");
    num_key(path, fw, "level_out_timeout_ms", &r.firmware->level_out_timeout_ms);
    num_key(path, fw, "shutdown_timeout_ms", &r.firmware->shutdown_timeout_ms);
    num_key(path, fw, "attitude_gain_per_s", &r.firmware->attitude_gain_per_s);
    num_key(path, fw, "attitude_bias_sigma_rad", &r.firmware->attitude_bias_sigma_rad);
  }
  if (const YAML::Node f = root["faults"]) read_faults(path, f, r);
  if (truth != nullptr) {
    if (std::string e = truth->validate(); !e.empty()) fail(path, "truth: " + e);
  }
  if (mocap != nullptr) {
    if (std::string e = mocap->validate(); !e.empty()) fail(path, "mocap: " + e);
  }
  if (estimator != nullptr) {
    if (std::string e = estimator->validate(); !e.empty()) fail(path, "estimator: " + e);
  }
  if (r.firmware != nullptr) {
    if (std::string e = r.firmware->validate(); !e.empty()) fail(path, "firmware: " + e);
  }
  if (r.faults != nullptr) {
    if (std::string e = r.faults->validate(); !e.empty()) fail(path, "faults: " + e);
  }
}

void read_safety(const std::string& path, const YAML::Node& root, CommanderConfig* c) {
  check_keys(path, root,
             {"plan_deadline_ms",
              "handback_plans",
              "start_hold_s",
              "mocap_stale_hold_s",
              "hold_timeout_s",
              "armed_timeout_s",
              "link_timeout_ms",
              "takeoff_height_m",
              "touchdown_tolerance_m",
              "touchdown_confirm_s",
              "blind_touchdown_wait_s",
              "trap_time_s",
              "trap_progress_m",
              "fallback_backend",
              "thrust_gain_time_constant_s",
              "onboard_attitude_gain_per_s",
              "blind_max_tilt_rad",
              "motor_tau_up_s",
              "motor_tau_down_s",
              "fence",
              "hover",
              "reference"},
             "");
  num_key(path, root, "plan_deadline_ms", &c->plan_deadline_ms);
  num_key(path, root, "start_hold_s", &c->start_hold_s);
  if (root["handback_plans"])
    c->handback_plans = get<int>(path, root["handback_plans"], "handback_plans");
  num_key(path, root, "mocap_stale_hold_s", &c->mocap_stale_hold_s);
  num_key(path, root, "hold_timeout_s", &c->hold_timeout_s);
  num_key(path, root, "armed_timeout_s", &c->armed_timeout_s);
  num_key(path, root, "link_timeout_ms", &c->link_timeout_ms);
  num_key(path, root, "takeoff_height_m", &c->takeoff_height_m);
  num_key(path, root, "touchdown_tolerance_m", &c->touchdown_tolerance_m);
  num_key(path, root, "touchdown_confirm_s", &c->touchdown_confirm_s);
  num_key(path, root, "blind_touchdown_wait_s", &c->blind_touchdown_wait_s);
  num_key(path, root, "trap_time_s", &c->trap_time_s);
  num_key(path, root, "trap_progress_m", &c->trap_progress_m);
  if (root["fallback_backend"])
    c->fallback_backend = get<bool>(path, root["fallback_backend"], "fallback_backend");
  num_key(path, root, "thrust_gain_time_constant_s", &c->thrust_gain_time_constant_s);
  num_key(path, root, "onboard_attitude_gain_per_s", &c->onboard_attitude_gain_per_s);
  num_key(path, root, "blind_max_tilt_rad", &c->blind_max_tilt_rad);
  num_key(path, root, "motor_tau_up_s", &c->motor_tau_up_s);
  num_key(path, root, "motor_tau_down_s", &c->motor_tau_down_s);
  if (const YAML::Node f = root["fence"]) {
    check_keys(path, f,
               {"margin_m", "floor_margin_m", "far_outside_m", "hold_inset_m", "stop_check",
                "stop_check_after_s", "check_horizon_s", "plan_margin_m"},
               "fence");
    if (f["stop_check"]) c->fence.stop_check = get<bool>(path, f["stop_check"], "stop_check");
    num_key(path, f, "stop_check_after_s", &c->fence.stop_check_after_s);
    num_key(path, f, "check_horizon_s", &c->fence.check_horizon_s);
    num_key(path, f, "plan_margin_m", &c->fence.plan_margin_m);
    num_key(path, f, "hold_inset_m", &c->fence.hold_inset_m);
    num_key(path, f, "margin_m", &c->fence.margin_m);
    num_key(path, f, "floor_margin_m", &c->fence.floor_margin_m);
    num_key(path, f, "far_outside_m", &c->fence.far_outside_m);
  }
  if (const YAML::Node h = root["hover"]) {
    check_keys(path, h,
               {"pos_kp_per_s2", "vel_kd_per_s", "max_accel_xy_m_s2", "max_accel_up_m_s2",
                "max_accel_down_m_s2", "max_tilt_rad", "attitude_gain_per_s", "yaw_gain_per_s",
                "drag_linear_per_s", "drag_quadratic_per_m"},
               "hover");
    HoverGains& g = c->hover;
    num_key(path, h, "pos_kp_per_s2", &g.pos_kp_per_s2);
    num_key(path, h, "vel_kd_per_s", &g.vel_kd_per_s);
    num_key(path, h, "max_accel_xy_m_s2", &g.max_accel_xy_m_s2);
    num_key(path, h, "max_accel_up_m_s2", &g.max_accel_up_m_s2);
    num_key(path, h, "max_accel_down_m_s2", &g.max_accel_down_m_s2);
    num_key(path, h, "max_tilt_rad", &g.max_tilt_rad);
    num_key(path, h, "attitude_gain_per_s", &g.attitude_gain_per_s);
    num_key(path, h, "yaw_gain_per_s", &g.yaw_gain_per_s);
    num_key(path, h, "drag_linear_per_s", &g.drag_linear_per_s);
    num_key(path, h, "drag_quadratic_per_m", &g.drag_quadratic_per_m);
  }
  if (const YAML::Node rf = root["reference"]) {
    check_keys(path, rf,
               {"brake_accel_m_s2", "max_accel_m_s2", "lag_s", "max_jerk_m_s3",
                "approach_omega_per_s", "approach_speed_m_s", "land_speed_m_s",
                "land_final_speed_m_s", "land_slow_height_m", "climb_speed_m_s"},
               "reference");
    ReferenceConfig& g = c->reference;
    num_key(path, rf, "brake_accel_m_s2", &g.brake_accel_m_s2);
    num_key(path, rf, "max_accel_m_s2", &g.max_accel_m_s2);
    num_key(path, rf, "lag_s", &g.lag_s);
    num_key(path, rf, "max_jerk_m_s3", &g.max_jerk_m_s3);
    num_key(path, rf, "approach_omega_per_s", &g.approach_omega_per_s);
    num_key(path, rf, "approach_speed_m_s", &g.approach_speed_m_s);
    num_key(path, rf, "land_speed_m_s", &g.land_speed_m_s);
    num_key(path, rf, "land_final_speed_m_s", &g.land_final_speed_m_s);
    num_key(path, rf, "land_slow_height_m", &g.land_slow_height_m);
    num_key(path, rf, "climb_speed_m_s", &g.climb_speed_m_s);
  }
  if (std::string e = c->validate(); !e.empty()) fail(path, e);
}

}  // namespace

Task load_task(const std::string& path) {
  return guarded(path, [&](const YAML::Node& r) { return read_task(path, r); });
}

void load_optimizer_config(const std::string& path, OptimizerConfig* cfg) {
  guarded(path, [&](const YAML::Node& r) { read_optimizer_config(path, r, cfg); });
}

void load_sim_config(const std::string& path, const SimConfigRefs& refs) {
  guarded(path, [&](const YAML::Node& r) { read_sim_config(path, r, refs); });
}

void load_sim_config(const std::string& path, TruthSimConfig* truth, MocapSimConfig* mocap,
                     MocapEstimatorConfig* estimator) {
  load_sim_config(path, SimConfigRefs{truth, mocap, estimator, nullptr, nullptr});
}

void load_safety_config(const std::string& path, CommanderConfig* cfg) {
  guarded(path, [&](const YAML::Node& r) { read_safety(path, r, cfg); });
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
