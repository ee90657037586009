#include "apps/fly.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <CLI/CLI.hpp>

#include "apps/cli.h"
#include "apps/config_io.h"
#include "apps/crtp_encoder.h"
#include "apps/experiment.h"
#include "apps/flight_recorder.h"
#include "apps/flight_report.h"
#include "apps/fly_summary.h"
#include "apps/pipeline.h"
#include "apps/safety_policy.h"
#include "apps/sim_vehicle.h"
#include "apps/spawn.h"
#include "apps/station_config.h"
#include "drivers/sim_link.h"
#include "drivers/vicon_receiver.h"
#include "rt/periodic_timer.h"
#include "rt/rt_thread.h"

namespace pi2rh {
namespace {

using namespace flight;

// SIGINT / SIGTERM: the first lands, the second stops the motors (safety/commander.h).
std::atomic<int> g_signals{0};
void on_signal(int) { g_signals.fetch_add(1); }
bool signalled() { return g_signals.load() > 0; }

// Sleeps s, or until the signal count passes `signals_seen`.
void sleep_s(double s, int signals_seen = 0) {
  const TimeNs ns = s_to_ns(s);
  timespec ts{static_cast<time_t>(ns / kNsPerS), static_cast<long>(ns % kNsPerS)};
  while (nanosleep(&ts, &ts) != 0 && g_signals.load() <= signals_seen) {
  }
}

constexpr double kFlyStartHoldS = 0.5;

struct FlyOptions {
  Task task;
  std::string task_path;
  std::string model = "analytic";
  OptimizerConfig optimizer;
  TruthSimConfig truth;
  MocapSimConfig mocap;
  MocapEstimatorConfig estimator;
  QuadParams params;
  StationConfig station;
  std::string station_path, controller_path, sim_path;
  std::string out_dir;
  bool plots = true;
  bool allow_non_rt = false;
  bool start_vehicle = true;              // false: --link udp://HOST:PORT (already running)
  std::string hardware_link;              // radio://...: hardware named
  std::vector<std::string> vehicle_args;  // fault flags for the sim-vehicle
  PipelineConfig pipeline;
  std::string safety_path;
  SafetyPolicyConfig safety;
};

// A UDP port that can be bound now (bound and released at once): checked before the simulated
// vehicle starts, so that "port in use" is a clear start-up error.
std::string udp_port_free(const std::string& address, std::uint16_t port) {
  const int fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return std::strerror(errno);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  if (inet_pton(AF_INET, address.c_str(), &a.sin_addr) != 1) {
    ::close(fd);
    return "'" + address + "' is not an IPv4 address";
  }
  const int rc = bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  const int e = errno;
  ::close(fd);
  if (rc == 0) return {};
  return std::string(std::strerror(e)) + (e == EADDRINUSE ? " (port in use)" : "");
}

std::string default_session_dir(const std::string& model) {
  const std::time_t now = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", std::localtime(&now));
  std::string m = model;
  for (char& c : m) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return "runs/fly-" + std::string(buf) + "_" + m;
}

std::string last_line(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty()) last = line;
  }
  return last;
}

void copy_into(const std::string& file, const std::string& dir) {
  if (file.empty()) return;
  namespace fs = std::filesystem;
  fs::copy_file(file, fs::path(dir) / fs::path(file).filename(),
                fs::copy_options::overwrite_existing);
}

const char* outcome_text(const TrialResult& r) {
  if (r.completed) return "completed";
  switch (r.contact) {
    case Contact::kObstacle: return "crashed: obstacle";
    case Contact::kFloor: return "crashed: floor";
    case Contact::kLeftArena: return "crashed: left arena";
    case Contact::kNone: break;
  }
  if (r.timed_out) return "timed out";
  return "stopped";
}

}  // namespace

struct FlyCommand::Flags {
  CLI::App* app = nullptr;
  std::string task_path = "configs/tasks/paper.yaml";
  std::string station_path = "configs/station/sim.yaml";
  std::string model = "analytic";
  // The product's default controller (the paper's settings are trapped on the re-laid paper task,
  // README issue 10); "none": the built-in OptimizerConfig defaults (the paper's settings).
  std::string controller_path = "configs/controllers/default.yaml";
  std::string sim_path, out_dir, link, object;
  bool no_plots = false;
  bool allow_non_rt = false;
  std::uint64_t vehicle_seed = 1;
  std::string dropout, freeze, delay, link_down;
  double garbage_hz = 0.0, link_loss = 0.0, ack_loss = 0.0;
  double latency_ms = -1.0;  // < 0: the station file's expected_compute_ms
  std::string safety_path, fallback;
  std::vector<double> stall, optimizer_error;  // START_S,DURATION_MS[,PERIOD_S]; START_S,DUR_S
  FlagLayer<OptimizerConfig> optimizer;
};

FlyCommand::FlyCommand(CLI::App& root) : f_(std::make_unique<Flags>()) {
  Flags& f = *f_;
  CLI::App* a = root.add_subcommand(
      "fly", "Fly a task in real time through the flight pipeline (simulated vehicle by default)");
  f.app = a;
  a->add_option("--task", f.task_path, "task file (YAML)")->capture_default_str();
  a->add_option("--model", f.model,
                "dynamics model the controller uses: analytic, or lwpr:FILE (from pi2rh train)")
      ->capture_default_str();
  a->add_option("--controller", f.controller_path,
                "controller file (YAML) with OptimizerConfig keys; flags given here win over it "
                "(none: the built-in paper settings)")
      ->capture_default_str();
  a->add_option("--sim", f.sim_path,
                "simulator file (YAML): truth / mocap for the vehicle, estimator for the station");
  a->add_option("--station", f.station_path, "station file (YAML): sockets, threads, timing")
      ->capture_default_str();
  a->add_option("--out", f.out_dir, "session folder (default runs/fly-<time>_<model>)");
  a->add_option("--link", f.link,
                "fly a vehicle already running at udp://HOST:PORT instead of starting one "
                "(radio:// needs the Crazyradio driver, not in this build)");
  a->add_option("--object", f.object, "the mocap object to fly (default: the station file's)");
  a->add_flag("--allow-non-rt", f.allow_non_rt,
              "fly hardware even when the real-time set-up failed");
  a->add_flag("--no-plots", f.no_plots, "do not draw the PNG plots");
  a->add_option("--vehicle-seed", f.vehicle_seed, "seed of the simulated vehicle")
      ->capture_default_str();
  a->add_option("--mocap-dropout", f.dropout, "vehicle fault: no mocap for D s from S (S:D)");
  a->add_option("--mocap-freeze", f.freeze, "vehicle fault: mocap frozen for D s from S (S:D)");
  a->add_option("--mocap-delay", f.delay,
                "vehicle fault: mocap MS ms late for D s from S (S:D:MS)");
  a->add_option("--garbage-hz", f.garbage_hz, "vehicle fault: malformed mocap datagrams per s");
  a->add_option("--link-loss", f.link_loss, "vehicle fault: uplink loss probability");
  a->add_option("--ack-loss", f.ack_loss, "vehicle fault: ack loss probability");
  a->add_option("--link-down", f.link_down, "vehicle fault: link down for D s from S (S:D)");
  a->add_option("--latency-ms", f.latency_ms,
                "expected compute: a plan's first command takes effect this long (plus the link "
                "latency) after its tick (default: the station file's timing.expected_compute_ms)");
  a->add_option("--safety", f.safety_path,
                "safety file (YAML): supervisor, geofence, hover controller keys "
                "(configs/safety/default.yaml lists them)");
  a->add_option("--fallback", f.fallback,
                "on an optimizer error: cpu (switch to the CPU backend) or none (hover, then land)")
      ->check(CLI::IsMember({"cpu", "none"}));
  a->add_option("--stall", f.stall,
                "station fault: START_S,DURATION_MS[,PERIOD_S]: the optimizer thread sleeps before "
                "a plan (once, or every PERIOD_S); flight time")
      ->expected(2, 3)
      ->delimiter(',')
      ->group("Fault injection");
  a->add_option("--optimizer-error", f.optimizer_error,
                "station fault: START_S,DURATION_S: plan() fails (Status::kDeviceError)")
      ->expected(2, 2)
      ->delimiter(',')
      ->group("Fault injection");
  add_optimizer_flags(a, f.optimizer);
}

FlyCommand::~FlyCommand() = default;
bool FlyCommand::parsed() const { return f_->app->parsed(); }

namespace {

FlyOptions resolve(const auto& f) {
  FlyOptions o;
  o.task = load_task(f.task_path);
  o.task_path = f.task_path;
  o.model = f.model;
  const bool controller = !f.controller_path.empty() && f.controller_path != "none";
  if (controller) load_optimizer_config(f.controller_path, &o.optimizer);
  if (!f.sim_path.empty()) load_sim_config(f.sim_path, &o.truth, &o.mocap, &o.estimator);
  f.optimizer.apply(&o.optimizer);
  if (std::string e = o.optimizer.validate(o.params); !e.empty()) throw ConfigError(e);
  check_model_config(o.model, o.optimizer);  // as experiment: a config error before any start-up
  load_station_config(f.station_path, &o.station);
  if (!f.object.empty()) {
    if (f.object.size() > 24) throw ConfigError("--object must be 1..24 characters");
    o.station.object = f.object;
  }
  o.station_path = f.station_path;
  o.controller_path = controller ? f.controller_path : std::string();
  o.sim_path = f.sim_path;
  o.out_dir = f.out_dir;
  o.plots = !f.no_plots;
  o.allow_non_rt = f.allow_non_rt;
  if (!f.link.empty()) {
    if (f.link.rfind("radio://", 0) == 0) {
      o.hardware_link = f.link;
      return o;  // run() checks the real-time set-up first, then refuses for want of a driver
    }
    const std::string p = "udp://";
    const std::size_t colon = f.link.rfind(':');
    if (f.link.rfind(p, 0) != 0 || colon == std::string::npos || colon < p.size())
      throw ConfigError("--link must be udp://HOST:PORT (got '" + f.link + "')");
    o.station.vehicle_host = f.link.substr(p.size(), colon - p.size());
    int port = 0;
    try {
      port = std::stoi(f.link.substr(colon + 1));
    } catch (const std::exception&) {
    }
    if (port < 1 || port > 65535) throw ConfigError("--link: bad port in '" + f.link + "'");
    o.station.vehicle_port = static_cast<std::uint16_t>(port);
    o.start_vehicle = false;
  }
  if (std::string e = check_task_in_flight_space(o.task, o.station.flight_space); !e.empty())
    throw ConfigError(f.task_path + ": " + e + " (" + f.station_path + " flight_space)");
  // The sim-vehicle's fault flags, checked here so a typo fails before anything starts.
  auto window = [&](const char* flag, const std::string& v, bool value) {
    if (v.empty()) return;
    (void)parse_fault_window(flag, v, value);
    o.vehicle_args.push_back(flag);
    o.vehicle_args.push_back(v);
  };
  window("--mocap-dropout", f.dropout, false);
  window("--mocap-freeze", f.freeze, false);
  window("--mocap-delay", f.delay, true);
  window("--link-down", f.link_down, false);
  auto number = [&](const char* flag, double v, double hi) {
    if (!(v >= 0.0 && v <= hi))
      throw ConfigError(std::string(flag) + " must be in [0, " + std::to_string(hi) + "]");
    if (v > 0.0) {
      o.vehicle_args.push_back(flag);
      std::ostringstream s;
      s << std::setprecision(9) << v;
      o.vehicle_args.push_back(s.str());
    }
  };
  number("--garbage-hz", f.garbage_hz, 1000.0);
  number("--link-loss", f.link_loss, 1.0);
  number("--ack-loss", f.ack_loss, 1.0);
  if (!o.start_vehicle && !o.vehicle_args.empty())
    throw ConfigError(
        "fault flags act on the simulated vehicle this command starts; not with --link");
  o.vehicle_args.push_back("--seed");
  o.vehicle_args.push_back(std::to_string(f.vehicle_seed));

  o.safety_path = f.safety_path;
  // A real flight hovers before the optimizer flies (the thrust gain is learned there,
  // safety/commander.h start_hold_s); a safety file may say otherwise.
  o.safety.commander.start_hold_s = kFlyStartHoldS;
  if (!f.safety_path.empty()) load_safety_config(f.safety_path, &o.safety.commander);
  if (f.fallback == "none") o.safety.commander.fallback_backend = false;
  if (f.fallback == "cpu") o.safety.commander.fallback_backend = true;
  o.safety.stale_ms = o.estimator.stale_timeout_ms;
  o.safety.stop_after_ms = o.station.policy.stop_after_ms;
  if (std::string e = o.safety.validate(); !e.empty())
    throw ConfigError(
        "safety" + (f.safety_path.empty() ? std::string() : " (" + f.safety_path + ")") + ": " + e);

  PipelineConfig& pc = o.pipeline;
  pc = o.station.pipeline;
  if (!f.stall.empty()) {
    pc.stall.start_s = f.stall[0];
    pc.stall.duration_ms = f.stall[1];
    pc.stall.period_s = f.stall.size() > 2 ? f.stall[2] : 0.0;
  }
  if (!f.optimizer_error.empty()) {
    pc.optimizer_error.start_s = f.optimizer_error[0];
    pc.optimizer_error.duration_s = f.optimizer_error[1];
  }
  pc.task = o.task;
  pc.model_params = o.params;
  pc.estimator = o.estimator;
  pc.control_period_ms = static_cast<double>(o.optimizer.dt_s) * 1e3;
  pc.mocap_latency_ms = o.station.mocap_latency_ms;
  if (f.latency_ms >= 0.0) pc.expected_compute_ms = f.latency_ms;
  if (std::string e = pc.validate(); !e.empty())
    throw ConfigError("pipeline (" + f.station_path +
                      ", --latency-ms, --stall, --optimizer-error): " + e);
  const double horizon_ms = o.optimizer.horizon * o.optimizer.dt_s * 1e3;
  if (horizon_ms <= pc.control_period_ms + pc.expected_compute_ms + pc.link_latency_ms)
    throw ConfigError("the horizon (" + std::to_string(horizon_ms) +
                      " ms) must outlast the control period plus compute and link latency");
  return o;
}

}  // namespace

// Hardware flight: the real-time set-up is checked as the flight would apply it (process memory,
// then the radio thread's settings on a thread of their own) and decided by rt::decide_start,
// which refuses a non-real-time set-up unless --allow-non-rt. Then the missing driver.
static int refuse_hardware(const FlyOptions& o) {
  rt::RtReport r;
  rt::apply_process_memory(o.station.process_rt(), r);
  rt::RtThread probe;
  rt::RtReport thread_report;
  const rt::RtConfig radio = o.station.pipeline.radio_thread.rt();
  const std::string e = probe.start("pi2rh-rt-check", o.station.pipeline.radio_thread.stack_bytes,
                                    [&] { rt::apply_thread(radio, thread_report); });
  if (!e.empty()) throw std::runtime_error(e);
  probe.join();
  r.checks.insert(r.checks.end(), thread_report.checks.begin(), thread_report.checks.end());
  const rt::StartDecision d = rt::decide_start(r, rt::FlightKind::kHardware, o.allow_non_rt);
  if (!d.start) {
    std::cerr << "pi2rh: " << d.message << "\n";
    return kExitFailure;
  }
  if (!d.message.empty()) std::cerr << "pi2rh: " << d.message << "\n";
  throw ConfigError("--link " + o.hardware_link +
                    ": radio:// links need the Crazyradio USB driver, which this build does not "
                    "have; leave --link out to fly the simulated vehicle");
}

int FlyCommand::run() const {
  const FlyOptions o = resolve(*f_);
  if (!o.hardware_link.empty()) return refuse_hardware(o);
  const StationConfig& st = o.station;
  namespace fs = std::filesystem;

  // ---- session folder and every socket, before anything flies ----
  const std::string dir = o.out_dir.empty() ? default_session_dir(o.model) : o.out_dir;
  fs::create_directories(dir + "/config");
  for (const std::string& file : {o.task_path, o.station_path, o.controller_path, o.sim_path})
    copy_into(file, dir + "/config");
  {
    std::ofstream tj(dir + "/task.json");
    tj << task_to_json(o.task, o.task_path);
  }
  if (o.start_vehicle) {
    if (std::string e = udp_port_free(st.vehicle_host, st.vehicle_port); !e.empty())
      throw ConfigError("vehicle port " + st.vehicle_host + ":" + std::to_string(st.vehicle_port) +
                        ": " + e);
    if (std::string e = udp_port_free(st.mocap_source_address, st.sim.mocap_source_port);
        !e.empty())
      throw ConfigError("mocap source port " + std::to_string(st.sim.mocap_source_port) + ": " + e);
  }
  ViconReceiver mocap_rx;
  ViconReceiverConfig vc;
  vc.bind_address = st.mocap_bind_address;
  vc.port = st.mocap_port;
  vc.source_address = st.mocap_source_address;
  vc.source_port = o.start_vehicle ? st.sim.mocap_source_port : 0;
  vc.object_name = st.object;
  vc.latency_ms = st.mocap_latency_ms;
  // A simulated flight knows the rate its vehicle streams at; 0 in the station file stays off.
  vc.clock.rate_hz =
      st.mocap_rate_hz == 0.0 ? 0.0 : (o.start_vehicle ? o.mocap.rate_hz : st.mocap_rate_hz);
  try {
    mocap_rx.open(vc);
  } catch (const std::runtime_error& e) {
    throw ConfigError(e.what());
  }
  RecorderConfig rec_cfg;
  rec_cfg.dir = dir;
  rec_cfg.task = o.task;
  rec_cfg.control_period_ms = o.pipeline.control_period_ms;
  rec_cfg.telemetry_port = st.telemetry_port;
  auto recorder = std::make_unique<FlightRecorder>(rec_cfg);
  SimLink link;
  SimLinkConfig lc;
  lc.vehicle_host = st.vehicle_host;
  lc.vehicle_port = st.vehicle_port;
  lc.ack_timeout_ns = s_to_ns(st.ack_timeout_ms * 1e-3);
  lc.max_retries = st.max_retries;
  try {
    link.open(lc);
  } catch (const std::runtime_error& e) {
    throw ConfigError(e.what());
  }
  const std::string link_uri = "udp://" + st.vehicle_host + ":" + std::to_string(st.vehicle_port);

  std::cout << "pi2rh fly: task " << o.task_path << ", model " << o.model
            << ", K = " << o.optimizer.rollouts << ", T = " << o.optimizer.horizon << ", "
            << o.optimizer.iterations << " iterations/step, backend "
            << to_string(o.optimizer.backend) << "\n  vehicle: "
            << (o.start_vehicle ? "simulated (pi2rh sim-vehicle, started here)" : "external")
            << " on " << link_uri << "; mocap object '" << st.object << "' on port "
            << st.mocap_port << "\n  session folder: " << dir << "\n";

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  // ---- the simulated vehicle ----
  ChildProcess vehicle;
  const std::string vehicle_log = dir + "/sim_vehicle.log";
  if (o.start_vehicle) {
    std::vector<std::string> argv = {
        self_executable(), "sim-vehicle",           "--task",   o.task_path,
        "--station",       o.station_path,          "--report", dir + "/sim_vehicle.json",
        "--parent-pid",    std::to_string(getpid())};
    if (!o.sim_path.empty()) {
      argv.push_back("--sim");
      argv.push_back(o.sim_path);
    }
    argv.insert(argv.end(), o.vehicle_args.begin(), o.vehicle_args.end());
    if (std::string e = vehicle.start(argv, vehicle_log); !e.empty())
      throw std::runtime_error("cannot start the simulated vehicle: " + e);
  }
  auto vehicle_failed = [&]() -> int {
    if (!o.start_vehicle || vehicle.running()) return -1;
    const int status = vehicle.exit_status();
    std::cerr << "pi2rh: the simulated vehicle exited with status " << status << ": "
              << last_line(vehicle_log) << " (" << vehicle_log << ")\n";
    return status == kExitBadInput ? kExitBadInput : kExitFailure;
  };

  // ---- memory, optimizer ----
  rt::RtReport process;
  rt::apply_process_memory(st.process_rt(), process);
  WorkerRtSetup workers(o.pipeline.worker_threads);
  OptimizerConfig oc = o.optimizer;
  oc.worker_init = workers.hook();
  // The optimizer plans inside the geofence, as in lockstep (planning_task); the tracker and the
  // supervisor see the task's arena.
  const Task plan_task = planning_task(o.task, o.safety.commander.fence);
  const OptimizerFactory factory = model_factory(o.model, o.params, plan_task, oc.backend);
  std::string err;
  std::unique_ptr<Optimizer> optimizer = factory(oc, &err);
  if (!optimizer) throw std::runtime_error("cannot build the optimizer: " + err);
  // The fallback: the CPU backend, built now so that switching costs nothing in flight.
  std::unique_ptr<Optimizer> fallback;
  if (o.safety.commander.fallback_backend && oc.backend != Backend::kCpu) {
    OptimizerConfig fc = oc;
    fc.backend = Backend::kCpu;
    fallback = model_factory(o.model, o.params, plan_task, Backend::kCpu)(fc, &err);
    if (!fallback) throw std::runtime_error("cannot build the fallback optimizer: " + err);
  }
  SafetyCommandPolicy policy;
  if (policy.configure(o.safety, o.params, o.task, &err) != Status::kOk)
    throw ConfigError("safety: " + err);
  const crtp::RateSetpointFormat format = st.setpoint_format == "rpyt"
                                              ? crtp::RateSetpointFormat::kRpyt
                                              : crtp::RateSetpointFormat::kManual;
  crtp::ThrustScale scale;
  scale.max_thrust_per_motor_n = st.max_thrust_per_motor_n;
  CrtpCommandEncoder encoder(format, scale);

  // ---- pre-flight: the vehicle answers, the object is in the stream ----
  {
    CommandMsg zero;  // zero-thrust setpoint: also opens the RPYT thrust lock
    CrtpPacket pkt;
    encoder.encode(zero, &pkt);
    const TimeNs deadline = rt::monotonic_now_ns() + s_to_ns(st.vehicle_timeout_s);
    bool acked = false;
    while (!acked && rt::monotonic_now_ns() < deadline && !signalled()) {
      LinkResult res;
      if (link.send(pkt, res, rt::monotonic_now_ns()) == Status::kOk && res.acked) acked = true;
      if (const int rc2 = vehicle_failed(); rc2 >= 0) return rc2;
      if (!acked) sleep_s(0.02);
    }
    if (signalled()) {
      std::cerr << "pi2rh: stopped before the flight (signal)\n";
      return kExitOk;
    }
    if (!acked)
      throw ConfigError("no vehicle answering on " + link_uri + " within " +
                        std::to_string(st.vehicle_timeout_s) + " s");
    if (format == crtp::RateSetpointFormat::kRpyt) {
      for (const char* name : {"stabModeRoll", "stabModePitch"}) {
        CrtpPacket p;
        if (crtp::param_set_u8("flightmode", name, 0, p) != Status::kOk)
          throw std::runtime_error("cannot encode the stabMode parameter");
        LinkResult res;
        if (link.send(p, res, rt::monotonic_now_ns()) != Status::kOk || !res.acked)
          throw std::runtime_error(std::string("the vehicle did not take flightmode.") + name);
      }
    }
    const ViconObjectCheck check = mocap_rx.wait_for_object(s_to_ns(st.mocap_timeout_s));
    if (!check.found) {
      if (const int rc2 = vehicle_failed(); rc2 >= 0) return rc2;
      throw ConfigError("mocap: " + check.message);
    }
  }

  // ---- the optimizer grid, phase-locked to the stream; stale frames dropped ----
  TimeNs grid_origin = 0;
  {
    MocapFrame f;
    while (mocap_rx.receive(f, 0) == Status::kOk) {
    }
    if (st.tick_after_frame_ms >= 0.0 && mocap_rx.receive(f, 200 * kNsPerMs) == Status::kOk) {
      const TimeNs period = s_to_ns(o.pipeline.control_period_ms * 1e-3);
      grid_origin = f.arrival_ns + s_to_ns(st.tick_after_frame_ms * 1e-3);
      while (grid_origin < rt::monotonic_now_ns() + 20 * kNsPerMs) grid_origin += period;
    }
  }

  // ---- threads ----
  Pipeline::Parts parts;
  parts.mocap = &mocap_rx;
  parts.link = &link;
  parts.optimizer = optimizer.get();
  parts.policy = &policy;
  parts.fallback = fallback.get();
  parts.encoder = &encoder;
  parts.sink = recorder.get();
  parts.workers = &workers;
  Pipeline pipeline(o.pipeline, parts);
  rt::RtReport all = process;
  {
    const rt::RtReport threads = pipeline.start(grid_origin);
    all.checks.insert(all.checks.end(), threads.checks.begin(), threads.checks.end());
  }
  const rt::StartDecision decision =
      rt::decide_start(all, rt::FlightKind::kSimulated, o.allow_non_rt);
  if (!decision.message.empty()) std::cerr << "pi2rh: " << decision.message << "\n";
  if (!decision.start) {
    pipeline.stop();
    return kExitFailure;
  }

  // ---- estimate, arm, fly ----
  std::string stop_reason;
  int rc = kExitOk;
  const TimeNs est_deadline = rt::monotonic_now_ns() + s_to_ns(st.estimator_timeout_s);
  while (!pipeline.progress().estimate_valid && rt::monotonic_now_ns() < est_deadline &&
         !signalled())
    sleep_s(0.01);
  bool flew = false;
  if (signalled()) {
    stop_reason = "signal before the flight";
  } else if (!pipeline.progress().estimate_valid) {
    stop_reason =
        "the estimate did not become valid within " + std::to_string(st.estimator_timeout_s) + " s";
    rc = kExitFailure;
  } else {
    sleep_s(st.arming_s);
    pipeline.set_phase(Phase::kFlying);
    flew = true;
  }
  // The supervisor's events, as they happen: events.csv, and each mode switch on stderr.
  std::ofstream events_csv(dir + "/events.csv");
  events_csv << "t_s,kind,from,to,cause\n";
  events_csv.precision(9);
  std::uint64_t n_events = 0;
  Cause last_cause = Cause::kNone;         // of the newest mode switch
  std::vector<CommanderEvent> all_events;  // for the trial's row (the shell's thread)
  auto drain_events = [&](bool print) {
    CommanderEvent ev;
    const TimeNs t0 = pipeline.progress().flight_start_ns;
    while (policy.pop_event(&ev)) {
      ++n_events;
      all_events.push_back(ev);
      if (ev.kind == EventKind::kTransition) last_cause = ev.cause;
      const double t = ns_to_s(ev.t_ns - t0);
      events_csv << t << ',' << to_string(ev.kind) << ',' << to_string(ev.from) << ','
                 << to_string(ev.to) << ',' << to_string(ev.cause) << '\n';
      if (!print) continue;
      std::cerr << "\n  t " << std::fixed << std::setprecision(2) << t << " s  ";
      if (ev.kind == EventKind::kTransition)
        std::cerr << to_string(ev.from) << " -> " << to_string(ev.to) << " (" << to_string(ev.cause)
                  << ")";
      else
        std::cerr << to_string(ev.kind);
      std::cerr << std::defaultfloat;
    }
  };
  TimeNs end_ns = 0;
  bool completed = false, timed_out = false, stopped = false;
  const TimeNs max_ns = s_to_ns(o.task.max_time_s);
  // Landing from the highest waypoint at the reference's land speed takes a few seconds; a landing
  // still going after this long is a failure (motors stopped).
  constexpr double kLandTimeoutS = 20.0;
  TimeNs next_print = 0, landing_since = 0;
  bool landing = false;
  int signals_handled = 0;
  auto begin_landing = [&](TimeNs now) {
    if (landing) return;
    landing = true;
    landing_since = now;
    pipeline.set_phase(Phase::kStopping);  // the policy lands (a first land request)
  };
  while (flew) {
    sleep_s(0.02, signals_handled);
    const Progress p = pipeline.progress();
    const TimeNs now = rt::monotonic_now_ns();
    drain_events(true);
    if (const int sig = g_signals.load(); sig > signals_handled) {
      for (int i = signals_handled; i < std::min(sig, 2); ++i) pipeline.request_land();
      signals_handled = sig;
      if (!landing) {
        stopped = true;
        end_ns = now;
        stop_reason = "signal: landed";
        begin_landing(now);
      }
      if (sig >= 2) stop_reason = "second signal: motors stopped";
    }
    if (const int rc2 = vehicle_failed(); rc2 >= 0) {
      if (end_ns == 0) end_ns = now;
      stop_reason = "the simulated vehicle exited";
      rc = kExitFailure;
      break;
    }
    if (p.link.last_ack_ns != 0 && now - p.link.last_ack_ns > 2 * kNsPerS) {
      // The vehicle's own 2 s setpoint watchdog has cut its motors (crazyflie-protocol.md §5.5).
      if (end_ns == 0) end_ns = now;
      stop_reason = "the vehicle stopped answering";
      rc = kExitFailure;
      break;
    }
    const Contact contact = recorder->contact();
    // A floor contact while landing, no faster than a Crazyflie survives, is the touchdown
    // (lockstep's rule, LockstepConfig::touchdown_max_speed_m_s).
    const bool touchdown =
        contact == Contact::kFloor &&
        recorder->impact_speed_m_s() <= LockstepConfig{}.touchdown_max_speed_m_s &&
        (landing || policy.mode() == Mode::kLanding || policy.mode() == Mode::kLanded ||
         policy.mode() == Mode::kStopped);
    if (touchdown) recorder->accept_touchdown();
    if (landing) {
      if (policy.down()) break;
      if (contact != Contact::kNone && !touchdown) {
        // Crashed on the way down (an obstacle in the braking path, the floor too fast): motors
        // off now, not after the landing timeout (a CI run's SIGINT landing hit an obstacle and
        // flew on against it for 20 s).
        pipeline.request_stop();
        stop_reason += std::string("; contact while landing: ") + contact_id(contact);
        rc = kExitFailure;
        break;
      }
      if (now - landing_since > s_to_ns(kLandTimeoutS)) {
        pipeline.request_stop();
        stop_reason += "; the landing did not finish within " +
                       std::to_string(static_cast<int>(kLandTimeoutS)) + " s (motors stopped)";
        rc = kExitFailure;
        break;
      }
      continue;
    }
    if (policy.down() && policy.started()) {
      // The supervisor landed (or stopped) on its own: mocap lost, estimator diverged, far
      // outside the fence, a hold that timed out.
      end_ns = now;
      stop_reason = std::string("the supervisor ended the flight (") + to_string(last_cause) + ")";
      rc = kExitFailure;
      break;
    }
    if (p.done_ns != 0) {
      completed = true;
      end_ns = p.done_ns;
      stop_reason = "task complete, landed";
      begin_landing(now);
    } else if (contact != Contact::kNone && !touchdown) {
      end_ns = recorder->contact_ns();
      stop_reason = std::string("contact: ") + contact_id(recorder->contact());
      rc = kExitFailure;
      pipeline.request_stop();  // a crashed vehicle: motors off
      begin_landing(now);
    } else if (p.flight_start_ns != 0 && now - p.flight_start_ns > max_ns) {
      timed_out = true;
      end_ns = p.flight_start_ns + max_ns;
      stop_reason = "the task's max_time_s ran out, landed";
      rc = kExitFailure;
      begin_landing(now);
    } else if (now >= next_print && p.flight_start_ns != 0) {
      next_print = now + 500 * kNsPerMs;
      const int n = std::max(1, o.task.n_waypoints);
      std::cerr << "\r  t " << std::fixed << std::setprecision(1)
                << ns_to_s(now - p.flight_start_ns) << " s  " << to_string(policy.mode())
                << "  lap " << std::min(o.task.laps, p.legs_done / n + 1) << "/" << o.task.laps
                << "  waypoint " << p.waypoint << "  plans " << p.plans << "  frames " << p.frames
                << "  ack rate " << std::setprecision(2) << p.link.ack_rate << "   "
                << std::defaultfloat << std::flush;
    }
  }
  if (flew) std::cerr << "\n";
  pipeline.set_phase(Phase::kStopping);
  // On the ground: zero thrust for stop_after_ms, then notify-setpoint-stop for stop_s.
  sleep_s(o.safety.stop_after_ms * 1e-3 + st.stop_s, 2);
  const TimeNs flight_start = pipeline.progress().flight_start_ns;
  if (end_ns == 0) end_ns = rt::monotonic_now_ns();
  pipeline.stop();
  drain_events(false);
  if (o.start_vehicle) vehicle.terminate(3.0);

  // ---- results ----
  const PipelineReport report = pipeline.report();
  TrialResult r =
      recorder->finish(flight_start != 0 ? flight_start : end_ns, end_ns, completed, timed_out);
  // The supervisor's side of the row, as lockstep fills it (apps/lockstep.cc run_trial).
  const CommanderStats& cs = policy.stats();
  r.final_mode = policy.mode();
  r.landed = r.final_mode == Mode::kLanded && r.contact == Contact::kNone;
  r.stalls = static_cast<long>(report.stalls_injected);
  add_commander_stats(cs, &r);
  r.fallback_used = report.fallback_used;
  r.events = all_events;
  r.trapped = !r.completed && cs.trapped_reports > 0;  // reported; the flight went on
  std::cout << "\nflight: " << outcome_text(r) << " (" << stop_reason << ")\n";
  const std::string table = format_results({r}, o.model, std::cout);
  std::cout << "\nper-stage latency (" << report.hist[static_cast<size_t>(Hist::kEndToEnd)].count
            << " plan cycles; CLOCK_MONOTONIC):\n";
  print_latency_table(report, std::cout);
  std::cout << "\ndeadlines:\n";
  print_deadlines(report, std::cout);
  std::cout << "real-time set-up: "
            << (rt::realtime_ok(all) ? "all items ok" : rt::summarize_problems(all)) << "\n";
  print_supervisor_summary(r, cs, report, n_events, std::cout);
  {
    std::ofstream lj(dir + "/latency.json");
    lj << report_json(report);
  }
  {
    std::ofstream sj(dir + "/summary.json");  // the Table 3 form of `pi2rh experiment`
    sj << table;
    std::ofstream fj(dir + "/flight.json");
    fj << "{\"outcome\": \"" << outcome_text(r) << "\", \"stop_reason\": \"" << stop_reason
       << "\", \"log_records\": " << recorder->records()
       << ", \"trial_rows\": " << recorder->rows_written()
       << ", \"telemetry_samples\": " << recorder->telemetry_count()
       << ", \"bad_telemetry\": " << recorder->bad_telemetry()
       << ", \"realtime_ok\": " << (rt::realtime_ok(all) ? "true" : "false")
       << ", \"supervisor\": " << supervisor_json(r, cs, report, n_events) << "}\n";
  }
  std::cout << "  wrote " << dir << "/{trial_00.csv, summary.json, latency.json, flight.json, "
            << "events.csv, mocap.csv, estimates.csv, plans.csv, commands.csv, radio.csv, "
               "sim_vehicle.json}\n";
  if (o.plots) {
    std::string perr;
    const int p1 =
        run_program({"/usr/bin/python3", "tools/plot_trial.py", dir}, dir + "/plots.log", &perr);
    const int p2 = run_program({"/usr/bin/python3", "tools/plot_latency.py", dir + "/latency.json"},
                               dir + "/plots.log", &perr);
    if (p1 == 0 && p2 == 0) {
      std::cout << "  plots: " << dir << "/trial_00.png, " << dir << "/latency.png\n";
    } else {
      std::cout << "  plots: not all drawn (see " << dir << "/plots.log)\n";
    }
  }
  if (report.overflows.total() > 0)
    std::cerr << "pi2rh: " << report.overflows.total() << " ring overflows (records lost)\n";
  if (stopped && rc == kExitOk) return kExitOk;  // the operator's signal: landed (or stopped)
  if (rc == kExitOk && !completed) rc = kExitFailure;
  return rc;
}

}  // namespace pi2rh
