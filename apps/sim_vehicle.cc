#include "apps/sim_vehicle.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>

#include <CLI/CLI.hpp>

#include "apps/cli.h"
#include "apps/config_io.h"
#include "apps/sim_telemetry.h"
#include "apps/station_config.h"
#include "drivers/sim_link.h"
#include "drivers/vicon_codec.h"
#include "drivers/vicon_sender.h"
#include "rt/periodic_timer.h"
#include "rt/rt_thread.h"
#include "rt/spsc_ring.h"
#include "rt/thread_setup.h"
#include "sim/crazyflie_firmware.h"
#include "sim/mocap_sim.h"
#include "sim/sim_random.h"
#include "sim/truth_sim.h"

namespace pi2rh {
namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

struct Faults {
  FaultWindow mocap_dropout, mocap_freeze, mocap_delay, link_down;
  double garbage_hz = 0.0;
  double link_loss = 0.0, ack_loss = 0.0;
};

struct Options {
  Task task;
  StationConfig station;
  TruthSimConfig truth;
  MocapSimConfig mocap;
  MocapEstimatorConfig unused_estimator;
  QuadParams params;
  CrazyflieFirmwareConfig firmware;
  Faults faults;
  std::uint64_t seed = 1;
  std::string report_path;
  double max_run_s = 0.0;
  pid_t parent_pid = 0;
};

// A frame waiting for its send time (the mocap delay fault); FIFO keeps the stream in order.
struct Pending {
  MocapFrame frame;
  TimeNs due_ns = 0;
};

struct Counters {
  std::uint64_t steps = 0, frames_sent = 0, frames_dropped_fault = 0, frames_frozen = 0;
  std::uint64_t frames_delayed = 0, garbage_sent = 0, send_errors = 0, telemetry_sent = 0;
  std::uint64_t crtp_delivered = 0, crtp_ring_full = 0, firmware_rejected = 0;
  std::uint64_t pending_full = 0;
  // The firmware supervisor's watchdog states (crazyflie-protocol.md §5.5), in flight time.
  std::uint64_t level_outs = 0;     // entries into WarningLevelOut
  double first_level_out_s = -1.0;  // < 0: none
  double locked_s = -1.0;           // < 0: never locked
};

class Vehicle {
 public:
  explicit Vehicle(const Options& o) : o_(o) {}

  void open() {
    if (truth_.configure(o_.truth, o_.params, o_.task.arena) != Status::kOk)
      throw ConfigError("sim-vehicle: the truth simulator rejected its config");
    if (mocap_.configure(o_.mocap) != Status::kOk)
      throw ConfigError("sim-vehicle: the mocap simulator rejected its config");
    if (firmware_.configure(o_.firmware) != Status::kOk)
      throw ConfigError("sim-vehicle: firmware config: " + o_.firmware.validate());
    const StationConfig& s = o_.station;
    ViconSenderConfig vc;
    vc.destination_address = s.mocap_bind_address;
    vc.destination_port = s.mocap_port;
    vc.source_address = s.mocap_source_address;
    vc.source_port = s.sim.mocap_source_port;
    try {
      vicon_.open(vc);
      ViconSenderConfig foreign = vc;  // garbage from another port: a foreign source
      foreign.source_port = 0;
      foreign_.open(foreign);
      SimVehicleLinkConfig lc;
      lc.bind_host = s.vehicle_host;
      lc.port = s.vehicle_port;
      lc.uplink_loss = o_.faults.link_loss;
      lc.ack_loss = o_.faults.ack_loss;
      lc.seed = o_.seed * 7919 + 3;
      link_.open(lc);
    } catch (const std::runtime_error& e) {
      throw ConfigError(std::string("sim-vehicle: ") + e.what());
    }
    tel_fd_ = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    tel_addr_.sin_family = AF_INET;
    tel_addr_.sin_port = htons(s.telemetry_port);
    inet_pton(AF_INET, "127.0.0.1", &tel_addr_.sin_addr);
  }

  void run();
  void write_report(const std::string& path) const;
  // One line per watchdog event of the firmware's supervisor (none: nothing printed).
  void print_watchdogs(std::ostream& out) const {
    if (c_.level_outs > 0)
      out << "pi2rh sim-vehicle: firmware levelled out " << c_.level_outs << " time(s), first at "
          << c_.first_level_out_s << " s (no setpoint for 500 ms: roll and pitch 0, thrust kept)\n";
    if (c_.locked_s >= 0.0) {
      out << "pi2rh sim-vehicle: firmware locked at " << c_.locked_s << " s ("
          << (firmware_.lock_reason() == FwLockReason::kSetpointTimeout ? "no setpoint for 2 s"
                                                                        : "emergency stop")
          << "): motors off, reboot required\n";
    }
  }

 private:
  void link_loop();
  void sim_loop();
  void send_frames(TimeNs now, double t_launch_s);
  void track_supervisor(TimeNs now);
  void send_garbage();
  void send_telemetry(TimeNs now, const Control& applied, bool final_packet);

  const Options& o_;
  TruthSim truth_;
  MocapSim mocap_;
  CrazyflieFirmware firmware_;
  ViconSender vicon_, foreign_;
  SimVehicleLink link_;
  int tel_fd_ = -1;
  sockaddr_in tel_addr_{};
  rt::SpscRing<VehicleRx, 512> rx_ring_;
  std::atomic<bool> stop_link_{false};
  std::atomic<TimeNs> last_packet_ns_{0};
  Counters c_;
  FwSupervisorState fw_state_ = FwSupervisorState::kLanded;
  std::uint64_t tel_seq_ = 0;
  bool launched_ = false;
  TimeNs launch_ns_ = 0;
  TimeNs start_ns_ = 0;
  Contact contact_ = Contact::kNone;
  double contact_time_s_ = 0.0;
  // Mocap faults.
  Pending pending_[256];
  int pending_head_ = 0, pending_n_ = 0;
  bool frozen_ = false;
  MocapFrame frozen_frame_{};
  double garbage_credit_ = 0.0;
  std::uint32_t garbage_kind_ = 0;
  SimRng garbage_rng_;
  rt::RtReport rt_report_;
  std::string stop_reason_ = "signal";
};

void Vehicle::run() {
  const StationConfig& s = o_.station;
  rt::RtConfig rc;
  rc.fifo_priority = s.sim.fifo_priority;
  rc.cpus = s.sim.cpus;
  rc.prefault_stack_bytes = 128 << 10;
  rt::RtThread link_thread;
  const std::string e = link_thread.start("pi2rh-veh-link", 512 << 10, [this, rc] {
    rt::RtReport r;
    rt::apply_thread(rc, r);
    link_loop();
  });
  if (!e.empty()) throw std::runtime_error(e);
  rt::apply_thread(rc, rt_report_);
  if (!rt::realtime_ok(rt_report_))
    std::cerr << "pi2rh sim-vehicle: not real-time (" << rt::summarize_problems(rt_report_)
              << "); carrying on\n";
  sim_loop();
  stop_link_.store(true);
  link_thread.join();
}

void Vehicle::link_loop() {
  VehicleRx rx;
  while (!stop_link_.load(std::memory_order_acquire)) {
    if (link_.receive(rx, 20 * kNsPerMs) != Status::kOk) continue;
    last_packet_ns_.store(rx.arrival_ns, std::memory_order_relaxed);
    if (!rx_ring_.push(rx)) ++c_.crtp_ring_full;
  }
}

void Vehicle::sim_loop() {
  const StationConfig& s = o_.station;
  const TimeNs step = s_to_ns(s.sim.step_ms * 1e-3);
  State x0;
  for (int i = 0; i < 3; ++i) x0[kPx + i] = o_.task.waypoints_m[0][i];
  x0[kYaw] = o_.task.start_yaw_rad;
  truth_.reset(o_.seed, x0);
  start_ns_ = rt::monotonic_now_ns();
  firmware_.reset(start_ns_);
  mocap_.reset(o_.seed * 0x9e3779b97f4a7c15ULL + 1, start_ns_);
  garbage_rng_.seed(o_.seed, 0x9a4b);
  rt::PeriodicTimer timer(start_ns_, step);
  TimeNs last = start_ns_;
  const TimeNs idle_ns = s_to_ns(s.sim.idle_exit_s);
  const TimeNs max_ns = s_to_ns(o_.max_run_s);
  Control applied;
  while (!g_stop.load(std::memory_order_relaxed)) {
    const TimeNs now = timer.wait().deadline_ns;
    ++c_.steps;
    VehicleRx rx;
    while (rx_ring_.pop(rx)) {
      ++c_.crtp_delivered;
      const TimeNs at = std::max(rx.arrival_ns, firmware_.now_ns());
      if (firmware_.receive(at, rx.packet).status != Status::kOk) ++c_.firmware_rejected;
    }
    (void)firmware_.advance_to(std::max(now, firmware_.now_ns()));
    track_supervisor(now);
    const FirmwareCommand cmd = firmware_.command();
    const State& xs = truth_.state();
    const double att[3] = {xs[kRoll], xs[kPitch], xs[kYaw]};
    const Control u = firmware_.rate_demand(cmd, att);
    if (!launched_ && u[kThrust] > 0.0f) {
      launched_ = true;
      launch_ns_ = now;
    }
    applied = Control{};
    // Mocap slots passed since the last step are captured at their own instants: a step that came
    // late (the process descheduled, the timer skipping periods) would otherwise hand a slot's
    // frame number the pose of a later instant, which no motion-capture system does.
    TimeNs t = last;
    for (TimeNs due = mocap_.next_due_ns(); due < now; due = mocap_.next_due_ns()) {
      if (launched_ && due > t) {
        truth_.step(u, ns_to_s(due - t));
        t = due;
      }
      mocap_.observe(std::max(due, t), truth_.state());
    }
    if (launched_) {
      truth_.step(u, ns_to_s(now - t));
      applied = u;
      if (contact_ == Contact::kNone && truth_.contact() != Contact::kNone) {
        contact_ = truth_.contact();
        contact_time_s_ = ns_to_s(now - launch_ns_);
      }
    } else {
      applied[kThrust] = static_cast<float>(o_.params.hover_thrust_n());  // held at hover
    }
    last = now;
    const double t_launch_s = launched_ ? ns_to_s(now - launch_ns_) : -1.0;
    link_.set_link_down(o_.faults.link_down.active(t_launch_s));
    mocap_.observe(now, truth_.state());
    send_frames(now, t_launch_s);
    if (o_.faults.garbage_hz > 0.0) {
      garbage_credit_ += o_.faults.garbage_hz * ns_to_s(step);
      while (garbage_credit_ >= 1.0) {
        garbage_credit_ -= 1.0;
        send_garbage();
      }
    }
    send_telemetry(now, applied, false);
    const TimeNs last_pkt = last_packet_ns_.load(std::memory_order_relaxed);
    if (last_pkt > 0 && now - last_pkt > idle_ns) {
      stop_reason_ = "no CRTP packet for " + std::to_string(s.sim.idle_exit_s) + " s";
      break;
    }
    if (now - start_ns_ > max_ns) {
      stop_reason_ = "maximum run time";
      break;
    }
    if (o_.parent_pid > 0 && (c_.steps % 100) == 0 && getppid() != o_.parent_pid) {
      stop_reason_ = "the station exited";
      break;
    }
  }
  send_telemetry(rt::monotonic_now_ns(), applied, true);
}

void Vehicle::track_supervisor(TimeNs now) {
  const FwSupervisorState st = firmware_.supervisor_state();
  if (st == fw_state_) return;
  const double t = launched_ ? ns_to_s(now - launch_ns_) : 0.0;
  if (st == FwSupervisorState::kWarningLevelOut) {
    ++c_.level_outs;
    if (c_.first_level_out_s < 0.0) c_.first_level_out_s = t;
  }
  if (st == FwSupervisorState::kLocked) c_.locked_s = t;
  fw_state_ = st;
}

void Vehicle::send_frames(TimeNs now, double t_launch_s) {
  const Faults& f = o_.faults;
  MocapFrame fr;
  while (mocap_.pop_arrived(now, &fr)) {
    const double t_meas = launched_ ? ns_to_s(fr.measured_ns - launch_ns_) : -1.0;
    if (f.mocap_dropout.active(t_meas)) {
      ++c_.frames_dropped_fault;
      continue;
    }
    if (f.mocap_freeze.active(t_meas)) {
      if (!frozen_) {
        frozen_ = true;
        frozen_frame_ = fr;
      }
      const std::uint32_t n = fr.frame_number;
      std::memcpy(fr.position_m, frozen_frame_.position_m, sizeof fr.position_m);
      std::memcpy(fr.attitude_rad, frozen_frame_.attitude_rad, sizeof fr.attitude_rad);
      fr.frame_number = n;
      ++c_.frames_frozen;
    } else {
      frozen_ = false;
    }
    TimeNs due = fr.arrival_ns;
    if (f.mocap_delay.active(t_meas)) {
      due += s_to_ns(f.mocap_delay.value * 1e-3);
      ++c_.frames_delayed;
    }
    if (pending_n_ == 256) {
      ++c_.pending_full;
      continue;
    }
    pending_[(pending_head_ + pending_n_) % 256] = Pending{fr, due};
    ++pending_n_;
  }
  (void)t_launch_s;
  const StationConfig& s = o_.station;
  while (pending_n_ > 0 && pending_[pending_head_].due_ns <= now) {
    const MocapFrame& m = pending_[pending_head_].frame;
    vicon::ViconObjectPose objs[2];
    objs[0].name = s.object;
    for (int i = 0; i < 3; ++i) {
      objs[0].position_m[i] = m.position_m[i];
      objs[0].attitude_rad[i] = m.attitude_rad[i];
    }
    int n = 1;
    if (!s.sim.extra_object.empty()) {
      objs[1].name = s.sim.extra_object;
      objs[1].position_m[0] = 2.0;  // a wand lying on the floor, away from the task
      objs[1].position_m[1] = 2.0;
      n = 2;
    }
    if (!m.occluded) {
      if (vicon_.send(m.frame_number, std::span(objs, static_cast<std::size_t>(n))) == Status::kOk)
        ++c_.frames_sent;
      else
        ++c_.send_errors;
    } else if (n == 2) {
      // Occluded: the tracked object is missing from the frame, the other one is there.
      if (vicon_.send(m.frame_number, std::span(objs + 1, 1)) == Status::kOk) ++c_.frames_sent;
    }
    pending_head_ = (pending_head_ + 1) % 256;
    --pending_n_;
  }
}

void Vehicle::send_garbage() {
  std::uint8_t buf[1500] = {};
  std::size_t n = 0;
  vicon::ViconObjectPose obj;
  obj.name = o_.station.object;
  const State& xs = truth_.state();
  for (int i = 0; i < 3; ++i) obj.position_m[i] = xs[kPx + i];
  switch (garbage_kind_++ % 5) {
    case 0:  // random bytes
      n = 40 + static_cast<std::size_t>(garbage_rng_.uniform() * 200.0);
      for (std::size_t i = 0; i < n; ++i)
        buf[i] = static_cast<std::uint8_t>(garbage_rng_.uniform() * 256.0);
      break;
    case 1:  // a valid datagram cut short
      (void)vicon::encode_datagram(0, std::span(&obj, 1), 256, std::span(buf, 256));
      n = 30;
      break;
    case 2:  // larger than any Vicon block
      (void)vicon::encode_datagram(0, std::span(&obj, 1), 1024, std::span(buf, 1024));
      n = 1400;
      break;
    case 3: {  // non-finite translation in an otherwise valid datagram
      (void)vicon::encode_datagram(0, std::span(&obj, 1), 256, std::span(buf, 256));
      const double nan = std::nan("");
      std::memcpy(buf + 32, &nan, 8);
      n = 256;
      break;
    }
    default:  // a valid datagram from a foreign source port
      (void)vicon::encode_datagram(0, std::span(&obj, 1), 256, std::span(buf, 256));
      if (foreign_.send_raw(std::span(buf, 256)) == Status::kOk) ++c_.garbage_sent;
      return;
  }
  if (vicon_.send_raw(std::span(buf, n)) == Status::kOk) ++c_.garbage_sent;
}

void Vehicle::send_telemetry(TimeNs now, const Control& applied, bool final_packet) {
  SimTelemetry t;
  t.seq = ++tel_seq_;
  t.mono_ns = now;
  t.sim_time_s = truth_.time_s();
  const State& xs = truth_.state();
  for (int i = 0; i < kStateDim; ++i) t.state[i] = xs[i];
  for (int c = 0; c < kControlDim; ++c) t.applied[c] = applied[c];
  t.contact = static_cast<std::uint8_t>(truth_.contact());
  if (truth_.contact() != Contact::kNone) {
    const double* v = truth_.contact_event().impact_velocity_m_s;
    t.impact_speed_m_s = static_cast<float>(std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
  }
  t.launched = launched_ ? 1 : 0;
  t.firmware_output = static_cast<std::uint8_t>(firmware_.command().output);
  t.final_packet = final_packet ? 1 : 0;
  t.mocap_frames_sent = static_cast<std::uint32_t>(c_.frames_sent);
  t.crtp_packets = static_cast<std::uint32_t>(c_.crtp_delivered);
  std::uint8_t buf[sizeof(SimTelemetry)];
  const std::size_t n = encode_telemetry(t, buf);
  if (sendto(tel_fd_, buf, n, 0, reinterpret_cast<const sockaddr*>(&tel_addr_), sizeof tel_addr_) ==
      static_cast<ssize_t>(n))
    ++c_.telemetry_sent;
}

void Vehicle::write_report(const std::string& path) const {
  std::ostringstream js;
  js.precision(9);
  const SimVehicleCounters& l = link_.counters();
  js << "{\"stop_reason\": \"" << stop_reason_
     << "\", \"launched\": " << (launched_ ? "true" : "false")
     << ", \"flight_time_s\": " << (launched_ ? truth_.time_s() : 0.0)
     << ", \"thrust_gain_draw\": " << truth_.thrust_gain_draw()
     << ", \"thrust_gain_end\": " << truth_.thrust_gain() << ", \"contact\": \""
     << contact_id(contact_) << "\", \"contact_time_s\": " << contact_time_s_
     << ", \"steps\": " << c_.steps << ", \"mocap\": {\"captured\": " << mocap_.frames_captured()
     << ", \"dropped_by_model\": " << mocap_.frames_dropped() << ", \"sent\": " << c_.frames_sent
     << ", \"dropped_by_fault\": " << c_.frames_dropped_fault
     << ", \"frozen\": " << c_.frames_frozen << ", \"delayed\": " << c_.frames_delayed
     << ", \"garbage_sent\": " << c_.garbage_sent << ", \"send_errors\": " << c_.send_errors
     << "}, \"link\": {\"datagrams\": " << l.datagrams << ", \"delivered\": " << l.delivered
     << ", \"duplicates\": " << l.duplicates << ", \"dropped_uplink\": " << l.dropped_uplink
     << ", \"dropped_acks\": " << l.dropped_acks
     << ", \"dropped_link_down\": " << l.dropped_link_down << ", \"acks_sent\": " << l.acks_sent
     << ", \"ring_full\": " << c_.crtp_ring_full
     << "}, \"firmware\": {\"rejected\": " << c_.firmware_rejected
     << ", \"supervisor_state\": " << static_cast<int>(firmware_.supervisor_state())
     << ", \"lock_reason\": " << static_cast<int>(firmware_.lock_reason())
     << ", \"level_outs\": " << c_.level_outs << ", \"first_level_out_s\": " << c_.first_level_out_s
     << ", \"locked_s\": " << c_.locked_s << ", \"packets\": {";
  const char* names[] = {"rpyt",
                         "stop",
                         "manual",
                         "notify_stop",
                         "ext_position",
                         "ext_pose",
                         "ext_pose_packed",
                         "param_set",
                         "arm",
                         "emergency_stop",
                         "emergency_stop_watchdog",
                         "echo",
                         "null",
                         "unsupported",
                         "malformed"};
  for (int k = 0; k < static_cast<int>(FwPacketKind::kCount); ++k)
    js << (k ? ", " : "") << "\"" << names[k]
       << "\": " << firmware_.count(static_cast<FwPacketKind>(k));
  js << "}}, \"telemetry_sent\": " << c_.telemetry_sent << ", \"realtime\": \""
     << (rt::realtime_ok(rt_report_) ? "ok" : "not real-time") << "\"}\n";
  std::ofstream f(path);
  f << js.str();
}

}  // namespace

FaultWindow parse_fault_window(const std::string& flag, const std::string& text, bool want_value) {
  FaultWindow w;
  std::istringstream in(text);
  char c1 = 0, c2 = 0;
  in >> w.start_s >> c1 >> w.duration_s;
  if (want_value) in >> c2 >> w.value;
  const bool ok = !in.fail() && in.peek() == EOF && c1 == ':' && (!want_value || c2 == ':') &&
                  std::isfinite(w.start_s) && w.start_s >= 0 && std::isfinite(w.duration_s) &&
                  w.duration_s > 0 && (!want_value || (std::isfinite(w.value) && w.value >= 0));
  if (!ok)
    throw ConfigError(flag + " '" + text + "': expected " +
                      (want_value ? "START:DURATION:VALUE" : "START:DURATION") +
                      " (seconds after launch, non-negative, duration > 0)");
  return w;
}

struct SimVehicleCommand::Flags {
  CLI::App* app = nullptr;
  std::string task_path = "configs/tasks/paper.yaml";
  std::string station_path = "configs/station/sim.yaml";
  std::string sim_path;
  std::string report_path;
  std::uint64_t seed = 1;
  int parent_pid = 0;
  std::string dropout, freeze, delay, link_down;
  double garbage_hz = 0.0, link_loss = 0.0, ack_loss = 0.0;
  int firmware_version = CrazyflieFirmwareConfig{}.version_yyyymm;
};

SimVehicleCommand::SimVehicleCommand(CLI::App& root) : f_(std::make_unique<Flags>()) {
  Flags& f = *f_;
  CLI::App* a = root.add_subcommand(
      "sim-vehicle",
      "Run the simulated vehicle in real time: Vicon UDP stream out, CRTP in over the sim link");
  f.app = a;
  a->add_option("--task", f.task_path, "task file (YAML): arena and start")->capture_default_str();
  a->add_option("--station", f.station_path, "station file (YAML): ports, object, sim_vehicle")
      ->capture_default_str();
  a->add_option("--sim", f.sim_path, "simulator file (YAML): truth / mocap overrides");
  a->add_option("--seed", f.seed, "seed of the truth and mocap simulators")->capture_default_str();
  a->add_option("--report", f.report_path, "write counters as JSON here at exit");
  a->add_option("--parent-pid", f.parent_pid, "exit when this process (the station) exits");
  a->add_option("--firmware", f.firmware_version, "firmware version yyyymm")->capture_default_str();
  a->add_option("--mocap-dropout", f.dropout, "fault: no mocap for D s from S (S:D)");
  a->add_option("--mocap-freeze", f.freeze, "fault: mocap pose frozen for D s from S (S:D)");
  a->add_option("--mocap-delay", f.delay, "fault: mocap MS ms late for D s from S (S:D:MS)");
  a->add_option("--garbage-hz", f.garbage_hz, "fault: malformed mocap datagrams per second");
  a->add_option("--link-loss", f.link_loss, "fault: uplink datagram loss probability");
  a->add_option("--ack-loss", f.ack_loss, "fault: ack loss probability");
  a->add_option("--link-down", f.link_down, "fault: link down for D s from S (S:D)");
}

SimVehicleCommand::~SimVehicleCommand() = default;
bool SimVehicleCommand::parsed() const { return f_->app->parsed(); }

int SimVehicleCommand::run() const {
  const Flags& f = *f_;
  Options o;
  o.task = load_task(f.task_path);
  load_station_config(f.station_path, &o.station);
  if (!f.sim_path.empty()) load_sim_config(f.sim_path, &o.truth, &o.mocap, &o.unused_estimator);
  o.seed = f.seed;
  o.report_path = f.report_path;
  o.parent_pid = f.parent_pid;
  o.firmware.version_yyyymm = f.firmware_version;
  o.firmware.max_thrust_per_motor_n = o.station.max_thrust_per_motor_n;
  if (std::string e = o.firmware.validate(); !e.empty()) throw ConfigError("--firmware: " + e);
  if (!f.dropout.empty())
    o.faults.mocap_dropout = parse_fault_window("--mocap-dropout", f.dropout, false);
  if (!f.freeze.empty())
    o.faults.mocap_freeze = parse_fault_window("--mocap-freeze", f.freeze, false);
  if (!f.delay.empty()) o.faults.mocap_delay = parse_fault_window("--mocap-delay", f.delay, true);
  if (!f.link_down.empty())
    o.faults.link_down = parse_fault_window("--link-down", f.link_down, false);
  auto prob = [](const char* flag, double p) {
    if (!(p >= 0.0 && p <= 1.0)) throw ConfigError(std::string(flag) + " must be in [0, 1]");
    return p;
  };
  o.faults.link_loss = prob("--link-loss", f.link_loss);
  o.faults.ack_loss = prob("--ack-loss", f.ack_loss);
  if (!(f.garbage_hz >= 0.0 && f.garbage_hz <= 1000.0))
    throw ConfigError("--garbage-hz must be in [0, 1000]");
  o.faults.garbage_hz = f.garbage_hz;
  if (std::string e = o.mocap.validate(); !e.empty()) throw ConfigError("mocap: " + e);
  o.max_run_s = o.task.max_time_s + 120.0;
  if (o.parent_pid > 0) {
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != o.parent_pid) return kExitOk;  // the station is gone already
  }
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);

  rt::RtConfig proc;
  proc.lock_memory = o.station.lock_memory;
  proc.prefault_heap_bytes = 16 << 20;
  rt::RtReport pr;
  rt::apply_process_memory(proc, pr);

  auto v = std::make_unique<Vehicle>(o);
  v->open();
  std::cerr << "pi2rh sim-vehicle: streaming '" << o.station.object << "' to "
            << o.station.mocap_bind_address << ":" << o.station.mocap_port << ", CRTP on udp://"
            << o.station.vehicle_host << ":" << o.station.vehicle_port << ", telemetry to port "
            << o.station.telemetry_port << "\n";
  v->run();
  v->print_watchdogs(std::cerr);
  if (!o.report_path.empty()) v->write_report(o.report_path);
  return kExitOk;
}

}  // namespace pi2rh
