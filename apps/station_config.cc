#include "apps/station_config.h"

#include <sstream>

#include "apps/yaml_util.h"

namespace pi2rh {
namespace {

using namespace yaml;

void read_range(const std::string& path, const YAML::Node& n, const std::string& key, float r[2]) {
  read_pair(path, n, key, &r[0], &r[1]);
}

void read_thread(const std::string& path, const YAML::Node& n, const std::string& name,
                 flight::ThreadRtConfig* t) {
  check_keys(path, n, {"priority", "cpus", "stack_kib", "prefault_stack_kib"}, "threads." + name);
  if (n["priority"]) t->fifo_priority = get<int>(path, n["priority"], name + ".priority");
  if (n["cpus"]) t->cpus = get<std::vector<int>>(path, n["cpus"], name + ".cpus");
  if (n["stack_kib"])
    t->stack_bytes =
        static_cast<std::size_t>(number_in(path, n["stack_kib"], name + ".stack_kib", 64, 1 << 20))
        << 10;
  if (n["prefault_stack_kib"])
    t->prefault_stack_bytes =
        static_cast<std::size_t>(
            number_in(path, n["prefault_stack_kib"], name + ".prefault_stack_kib", 0, 1 << 20))
        << 10;
}

std::uint16_t port(const std::string& path, const YAML::Node& n, const std::string& key) {
  return static_cast<std::uint16_t>(number_in(path, n, key, 1, 65535));
}

void read_station(const std::string& path, const YAML::Node& root, StationConfig* c) {
  check_keys(path, root,
             {"mocap", "link", "telemetry_port", "flight_space", "preflight", "policy", "timing",
              "budgets", "memory", "threads", "sim_vehicle"},
             "");
  auto num = [&](const YAML::Node& sec, const char* k, double* v, double lo, double hi) {
    if (sec[k]) *v = number_in(path, sec[k], k, lo, hi);
  };
  auto str = [&](const YAML::Node& sec, const char* k, std::string* v) {
    if (sec[k]) *v = get<std::string>(path, sec[k], k);
  };
  if (const YAML::Node m = root["mocap"]) {
    check_keys(path, m,
               {"bind_address", "port", "source_address", "object", "latency_ms", "rate_hz"},
               "mocap");
    str(m, "bind_address", &c->mocap_bind_address);
    if (m["port"]) c->mocap_port = port(path, m["port"], "mocap.port");
    str(m, "source_address", &c->mocap_source_address);
    str(m, "object", &c->object);
    num(m, "latency_ms", &c->mocap_latency_ms, 0, 200);
    num(m, "rate_hz", &c->mocap_rate_hz, 0, 2000);
  }
  if (const YAML::Node l = root["link"]) {
    check_keys(path, l,
               {"vehicle_host", "vehicle_port", "ack_timeout_ms", "max_retries", "setpoint_format",
                "max_thrust_per_motor_n"},
               "link");
    str(l, "vehicle_host", &c->vehicle_host);
    if (l["vehicle_port"]) c->vehicle_port = port(path, l["vehicle_port"], "link.vehicle_port");
    num(l, "ack_timeout_ms", &c->ack_timeout_ms, 0.1, 1000);
    if (l["max_retries"]) c->max_retries = get<int>(path, l["max_retries"], "link.max_retries");
    str(l, "setpoint_format", &c->setpoint_format);
    num(l, "max_thrust_per_motor_n", &c->max_thrust_per_motor_n, 0.01, 1.0);
  }
  if (root["telemetry_port"])
    c->telemetry_port = port(path, root["telemetry_port"], "telemetry_port");
  if (const YAML::Node f = root["flight_space"]) {
    check_keys(path, f, {"x_m", "y_m", "z_m"}, "flight_space");
    if (f["x_m"]) read_range(path, f["x_m"], "flight_space.x_m", c->flight_space.x_m);
    if (f["y_m"]) read_range(path, f["y_m"], "flight_space.y_m", c->flight_space.y_m);
    if (f["z_m"]) read_range(path, f["z_m"], "flight_space.z_m", c->flight_space.z_m);
  }
  if (const YAML::Node p = root["preflight"]) {
    check_keys(
        path, p,
        {"vehicle_timeout_s", "mocap_timeout_s", "estimator_timeout_s", "arming_s", "stop_s"},
        "preflight");
    num(p, "vehicle_timeout_s", &c->vehicle_timeout_s, 0.1, 60);
    num(p, "mocap_timeout_s", &c->mocap_timeout_s, 0.1, 60);
    num(p, "estimator_timeout_s", &c->estimator_timeout_s, 0.1, 60);
    num(p, "arming_s", &c->arming_s, 0.0, 10);
    num(p, "stop_s", &c->stop_s, 0.0, 10);
  }
  if (const YAML::Node p = root["policy"]) {
    check_keys(path, p, {"hold_ms", "stop_after_ms"}, "policy");
    num(p, "hold_ms", &c->policy.hold_ms, -1e9, 1e9);
    num(p, "stop_after_ms", &c->policy.stop_after_ms, -1e9, 1e9);
  }
  flight::PipelineConfig& pc = c->pipeline;
  if (const YAML::Node t = root["timing"]) {
    check_keys(
        path, t,
        {"commander_period_ms", "expected_compute_ms", "link_latency_ms", "receive_timeout_ms",
         "plan_compute_budget_ms", "plan_max_age_ms", "logger_period_ms", "tick_after_frame_ms"},
        "timing");
    num(t, "commander_period_ms", &pc.commander_period_ms, -1e9, 1e9);
    num(t, "expected_compute_ms", &pc.expected_compute_ms, -1e9, 1e9);
    num(t, "link_latency_ms", &pc.link_latency_ms, -1e9, 1e9);
    num(t, "receive_timeout_ms", &pc.receive_timeout_ms, -1e9, 1e9);
    num(t, "plan_compute_budget_ms", &pc.plan_compute_budget_ms, -1e9, 1e9);
    num(t, "plan_max_age_ms", &pc.plan_max_age_ms, -1e9, 1e9);
    num(t, "logger_period_ms", &pc.logger_period_ms, -1e9, 1e9);
    num(t, "tick_after_frame_ms", &c->tick_after_frame_ms, -1.0, 100.0);
  }
  if (const YAML::Node b = root["budgets"]) {
    check_keys(path, b, {"rx_ms", "estimator_ms", "commander_ms", "radio_ms"}, "budgets");
    num(b, "rx_ms", &pc.rx_budget_ms, -1e9, 1e9);
    num(b, "estimator_ms", &pc.estimator_budget_ms, -1e9, 1e9);
    num(b, "commander_ms", &pc.commander_budget_ms, -1e9, 1e9);
    num(b, "radio_ms", &pc.radio_budget_ms, -1e9, 1e9);
  }
  if (const YAML::Node m = root["memory"]) {
    check_keys(path, m, {"lock", "prefault_heap_mib"}, "memory");
    if (m["lock"]) c->lock_memory = get<bool>(path, m["lock"], "memory.lock");
    if (m["prefault_heap_mib"])
      c->prefault_heap_bytes = static_cast<std::size_t>(number_in(path, m["prefault_heap_mib"],
                                                                  "prefault_heap_mib", 0, 4096))
                               << 20;
  }
  if (const YAML::Node t = root["threads"]) {
    check_keys(path, t, {"mocap", "estimator", "optimizer", "workers", "commander", "radio"},
               "threads");
    if (t["mocap"]) read_thread(path, t["mocap"], "mocap", &pc.rx_thread);
    if (t["estimator"]) read_thread(path, t["estimator"], "estimator", &pc.estimator_thread);
    if (t["optimizer"]) read_thread(path, t["optimizer"], "optimizer", &pc.optimizer_thread);
    if (t["workers"]) read_thread(path, t["workers"], "workers", &pc.worker_threads);
    if (t["commander"]) read_thread(path, t["commander"], "commander", &pc.commander_thread);
    if (t["radio"]) read_thread(path, t["radio"], "radio", &pc.radio_thread);
  }
  if (const YAML::Node s = root["sim_vehicle"]) {
    check_keys(path, s,
               {"step_ms", "priority", "cpus", "mocap_source_port", "extra_object", "idle_exit_s"},
               "sim_vehicle");
    num(s, "step_ms", &c->sim.step_ms, 0.1, 20);
    if (s["priority"]) c->sim.fifo_priority = get<int>(path, s["priority"], "sim_vehicle.priority");
    if (s["cpus"]) c->sim.cpus = get<std::vector<int>>(path, s["cpus"], "sim_vehicle.cpus");
    if (s["mocap_source_port"])
      c->sim.mocap_source_port =
          port(path, s["mocap_source_port"], "sim_vehicle.mocap_source_port");
    str(s, "extra_object", &c->sim.extra_object);
    num(s, "idle_exit_s", &c->sim.idle_exit_s, 0.5, 3600);
  }
  if (std::string e = c->validate(); !e.empty()) fail(path, e);
}

}  // namespace

std::string StationConfig::validate() const {
  std::ostringstream e;
  if (object.empty() || object.size() > 24) e << "mocap.object must be 1..24 characters; ";
  if (!(mocap_latency_ms >= 0 && mocap_latency_ms <= 200)) e << "mocap.latency_ms in [0, 200]; ";
  // Tracker streams at up to 2 kHz (mocap-udp.md §2.1); below 1 Hz nothing could fly on it.
  if (!(mocap_rate_hz == 0 || (mocap_rate_hz >= 1 && mocap_rate_hz <= 2000)))
    e << "mocap.rate_hz 0 (stamp at arrival) or in [1, 2000]; ";
  if (setpoint_format != "manual" && setpoint_format != "rpyt")
    e << "link.setpoint_format must be manual or rpyt (got '" << setpoint_format << "'); ";
  if (max_retries < 0 || max_retries > 15) e << "link.max_retries must be in [0, 15]; ";
  if (!(flight_space.x_m[0] < flight_space.x_m[1] && flight_space.y_m[0] < flight_space.y_m[1] &&
        flight_space.z_m[0] < flight_space.z_m[1]))
    e << "flight_space: each range must have min < max; ";
  if (mocap_port == telemetry_port || mocap_port == sim.mocap_source_port ||
      telemetry_port == sim.mocap_source_port)
    e << "mocap.port, telemetry_port and sim_vehicle.mocap_source_port must differ; ";
  if (std::string s = policy.validate(); !s.empty()) e << "policy: " << s << "; ";
  if (sim.fifo_priority < 0 || sim.fifo_priority > rt::kMaxFifoPriority)
    e << "sim_vehicle.priority must be in [0, " << rt::kMaxFifoPriority << "]; ";
  if (sim.extra_object == object) e << "sim_vehicle.extra_object must differ from mocap.object; ";
  std::string out = e.str();
  if (!out.empty()) out.resize(out.size() - 2);
  return out;
}

rt::RtConfig StationConfig::process_rt() const {
  rt::RtConfig c;
  c.lock_memory = lock_memory;
  c.prefault_heap_bytes = prefault_heap_bytes;
  return c;
}

void load_station_config(const std::string& path, StationConfig* cfg) {
  guarded(path, [&](const YAML::Node& r) { read_station(path, r, cfg); });
}

std::string check_task_in_flight_space(const Task& task, const FlightSpace& s) {
  std::ostringstream e;
  const Arena& a = task.arena;
  auto range = [&](const char* what, float lo, float hi, const float r[2]) {
    if (lo < r[0] || hi > r[1])
      e << what << " [" << lo << ", " << hi << "] m is outside the flight space [" << r[0] << ", "
        << r[1] << "] m; ";
  };
  range("the task's arena x", a.x_min_m, a.x_max_m, s.x_m);
  range("the task's arena y", a.y_min_m, a.y_max_m, s.y_m);
  range("the task's arena z", a.floor_z_m, a.z_max_m, s.z_m);
  for (int i = 0; i < task.n_waypoints; ++i) {
    const float* w = task.waypoints_m[i];
    if (w[0] < s.x_m[0] || w[0] > s.x_m[1] || w[1] < s.y_m[0] || w[1] > s.y_m[1] ||
        w[2] < s.z_m[0] || w[2] > s.z_m[1])
      e << "waypoint " << i << " (" << w[0] << ", " << w[1] << ", " << w[2]
        << ") is outside the flight space; ";
  }
  std::string out = e.str();
  if (!out.empty()) out.resize(out.size() - 2);
  return out;
}

}  // namespace pi2rh
