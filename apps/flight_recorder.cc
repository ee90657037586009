#include "apps/flight_recorder.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "apps/config_io.h"
#include "apps/trial_log.h"
#include "control/cost.h"

namespace pi2rh {
namespace {

using namespace flight;

std::ofstream open_csv(const std::string& path, const char* header) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error("cannot write " + path);
  f.precision(10);
  f << header << '\n';
  return f;
}

double ms(TimeNs ns) { return static_cast<double>(ns) * 1e-6; }

}  // namespace

FlightRecorder::FlightRecorder(const RecorderConfig& cfg) : cfg_(cfg) {
  const std::string& d = cfg.dir;
  mocap_ = open_csv(d + "/mocap.csv",
                    "status,pushed,frame,measured_ns,arrival_ns,pushed_ns,occluded,x,y,z,roll,"
                    "pitch,yaw,datagrams,frames,foreign,truncated,oversized,garbage,duplicate,"
                    "out_of_order,gap_frames,occluded_total,wraps");
  estimates_ = open_csv(d + "/estimates.csv",
                        "seq,valid,frames,tick_ns,target_ns,frame_measured_ns,frame_arrival_ns,"
                        "frame_pushed_ns,published_ns,x,y,z,vx,vy,vz,roll,pitch,yaw,frames_used,"
                        "frames_occluded,frames_rejected,restarts");
  plans_ = open_csv(d + "/plans.csv",
                    "tick_ns,woke_ns,outcome,status,estimate_seq,estimate_tick_ns,target_ns,"
                    "waypoint,legs_done,plan_begin_ns,plan_end_ns,published_ns,plan_ms,u_p,u_q,"
                    "u_r,u_thrust_n,min_cost,mean_cost,effective_samples,shift_steps");
  commands_ =
      open_csv(d + "/commands.csv",
               "seq,phase,source,kind,timeliness,first_of_plan,deadline_ns,woke_ns,"
               "pushed_ns,effect_ns,plan_seq,u_p,u_q,u_r,u_thrust_n,pushed,mode,ref_x,ref_y,"
               "ref_z,blind,state_x,state_y,state_z,state_vx,state_vy,state_vz,thrust_gain");
  radio_ = open_csv(d + "/radio.csv",
                    "seq,source,popped_ns,send_begin_ns,send_end_ns,encoded,status,acked,retries,"
                    "sent,acked_total,retries_total,lost,ack_rate,rssi_dbm,skipped,first_written,"
                    "skipped_total");
  truth_.reserve(1 << 16);
  ticks_.reserve(1 << 13);
  commanded_.reserve(1 << 14);
  if (cfg.telemetry_port != 0) {
    fd_ = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd_ < 0) throw std::runtime_error(std::string("telemetry socket: ") + std::strerror(errno));
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(cfg.telemetry_port);
    if (inet_pton(AF_INET, cfg.telemetry_address.c_str(), &a.sin_addr) != 1)
      throw ConfigError("telemetry address '" + cfg.telemetry_address + "' is not IPv4");
    if (bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      const int e = errno;
      ::close(fd_);
      fd_ = -1;
      throw ConfigError("telemetry port " + cfg.telemetry_address + ":" +
                        std::to_string(cfg.telemetry_port) + ": " + std::strerror(e) +
                        (e == EADDRINUSE ? " (port in use: another pi2rh fly running?)" : ""));
    }
  }
}

FlightRecorder::~FlightRecorder() {
  if (fd_ >= 0) ::close(fd_);
}

void FlightRecorder::on_rx(const RxRecord& r) {
  ++records_;
  const MocapFrame& f = r.msg.frame;
  const MocapRxStats& s = r.stats;
  mocap_ << to_string(r.status) << ',' << r.pushed << ',' << f.frame_number << ',' << f.measured_ns
         << ',' << f.arrival_ns << ',' << r.msg.pushed_ns << ',' << f.occluded << ','
         << f.position_m[0] << ',' << f.position_m[1] << ',' << f.position_m[2] << ','
         << f.attitude_rad[0] << ',' << f.attitude_rad[1] << ',' << f.attitude_rad[2] << ','
         << s.datagrams << ',' << s.frames << ',' << s.foreign_source << ',' << s.truncated << ','
         << s.oversized << ',' << s.garbage << ',' << s.duplicate << ',' << s.out_of_order << ','
         << s.gap_frames << ',' << s.occluded << ',' << s.wraps << '\n';
}

void FlightRecorder::on_estimate(const EstimateRecord& r) {
  ++records_;
  const EstimateMsg& e = r.msg;
  estimates_ << e.seq << ',' << e.valid << ',' << r.frames << ',' << e.tick_ns << ',' << e.target_ns
             << ',' << e.chain.frame_measured_ns << ',' << e.chain.frame_arrival_ns << ','
             << e.chain.frame_pushed_ns << ',' << e.chain.estimate_published_ns;
  for (int i = 0; i < 9; ++i) estimates_ << ',' << e.predicted[i];
  estimates_ << ',' << r.frames_used << ',' << r.frames_occluded << ',' << r.frames_rejected << ','
             << r.restarts << '\n';
}

void FlightRecorder::on_plan(const PlanRecord& r) {
  ++records_;
  const Chain& c = r.chain;
  const double plan_ms = r.outcome == PlanOutcome::kPlanned || r.outcome == PlanOutcome::kFailed
                             ? ms(c.plan_end_ns - c.plan_begin_ns)
                             : 0.0;
  plans_ << r.tick_ns << ',' << r.woke_ns << ',' << to_string(r.outcome) << ','
         << to_string(r.status) << ',' << r.estimate_seq << ',' << r.estimate_tick_ns << ','
         << r.target_ns << ',' << r.waypoint << ',' << r.legs_done << ',' << c.plan_begin_ns << ','
         << c.plan_end_ns << ',' << c.plan_published_ns << ',' << plan_ms;
  for (int i = 0; i < kControlDim; ++i) plans_ << ',' << r.u0[i];
  plans_ << ',' << r.stats.min_cost << ',' << r.stats.mean_cost << ',' << r.stats.effective_samples
         << ',' << r.stats.shift_steps << '\n';
  if (r.outcome == PlanOutcome::kNotFlying) return;
  Tick t;
  t.tick_ns = r.tick_ns;
  t.est_valid = r.estimate_valid && r.estimate_tick_ns == r.tick_ns;
  t.est = r.at_tick;
  t.waypoint = r.waypoint;
  t.legs_done = r.legs_done;
  t.planned = r.outcome == PlanOutcome::kPlanned;
  t.plan_ms = plan_ms;
  ticks_.push_back(t);
}

void FlightRecorder::on_command(const CommandRecord& r) {
  ++records_;
  const CommandMsg& m = r.msg;
  commands_ << m.seq << ',' << to_string(r.phase) << ',' << to_string(m.source) << ','
            << (m.kind == CommandKind::kStop       ? "stop"
                : m.kind == CommandKind::kAttitude ? "attitude"
                                                   : "setpoint")
            << ',' << rt::to_string(r.timeliness) << ',' << m.first_of_plan << ',' << m.deadline_ns
            << ',' << m.woke_ns << ',' << m.pushed_ns << ',' << m.effect_ns << ','
            << m.chain.plan_seq;
  for (int i = 0; i < kControlDim; ++i) commands_ << ',' << m.u[i];
  commands_ << ',' << r.pushed << ','
            << (m.supervisor_mode >= 0 ? to_string(static_cast<Mode>(m.supervisor_mode)) : "");
  for (float v : m.reference_m) commands_ << ',' << v;
  commands_ << ',' << m.blind;
  for (float v : m.acted_on) commands_ << ',' << v;
  commands_ << ',' << m.thrust_gain << '\n';
  commanded_.push_back(Commanded{
      m.effect_ns, m.supervisor_mode, {m.reference_m[0], m.reference_m[1], m.reference_m[2]}});
}

void FlightRecorder::on_radio(const RadioRecord& r) {
  ++records_;
  const LinkStats& s = r.stats;
  radio_ << r.cmd.seq << ',' << to_string(r.cmd.source) << ',' << r.popped_ns << ','
         << r.send_begin_ns << ',' << r.send_end_ns << ',' << r.encoded << ','
         << to_string(r.status) << ',' << r.result.acked << ',' << r.result.retries << ',' << s.sent
         << ',' << s.acked << ',' << s.retries << ',' << s.lost << ',' << s.ack_rate << ','
         << s.rssi_dbm << ',' << r.skipped << ',' << r.first_written << ',' << r.skipped_total
         << '\n';
}

void FlightRecorder::on_idle(TimeNs) { drain_telemetry(); }

void FlightRecorder::drain_telemetry() {
  if (fd_ < 0) return;
  std::uint8_t buf[512];
  for (;;) {
    const ssize_t n = recv(fd_, buf, sizeof buf, 0);
    if (n < 0) break;  // EAGAIN: nothing more now
    SimTelemetry t;
    if (!decode_telemetry(buf, static_cast<std::size_t>(n), &t)) {
      ++bad_telemetry_;
      continue;
    }
    truth_.push_back(t);
    telemetry_n_.store(truth_.size());
    if (t.contact != 0 && contact_.load() == 0) {
      contact_ns_.store(t.mono_ns);
      impact_speed_.store(t.impact_speed_m_s);
      contact_.store(t.contact);
    }
    if (t.final_packet) goodbye_.store(true);
  }
}

const SimTelemetry* FlightRecorder::truth_at(TimeNs t, std::size_t* hint) const {
  std::size_t i = *hint;
  while (i + 1 < truth_.size() && truth_[i + 1].mono_ns <= t) ++i;
  *hint = i;
  if (truth_.empty() || truth_[i].mono_ns > t) return nullptr;
  return &truth_[i];
}

// Hover-holds from the command log: a run of commands in kHoverHold is one hold, from the first
// one's effect instant to the next command's. Its deviation: the largest distance between the true
// position (telemetry) and the reference of the command in effect at that sample, as the lockstep
// shell measures it (apps/lockstep.h HoldRecord). Causes and where it went are the events'
// business (events.csv); speed_at_start is the truth's at the first sample.
std::vector<HoldRecord> FlightRecorder::holds(TimeNs flight_start_ns, TimeNs end_ns) const {
  std::vector<HoldRecord> out;
  const auto hold = static_cast<std::int8_t>(Mode::kHoverHold);
  std::size_t j = 0;  // the newest command at or before the sample
  bool in_hold = false;
  double start_p[3] = {};
  for (const SimTelemetry& s : truth_) {
    if (s.mono_ns < flight_start_ns || s.mono_ns > end_ns) continue;
    while (j + 1 < commanded_.size() && commanded_[j + 1].effect_ns <= s.mono_ns) ++j;
    if (commanded_.empty() || commanded_[j].effect_ns > s.mono_ns) continue;
    const Commanded& c = commanded_[j];
    const bool h = c.mode == hold && std::isfinite(c.ref[0]);
    if (h && !in_hold) {
      HoldRecord rec;
      std::size_t k = j;  // back to the run's first command
      while (k > 0 && commanded_[k - 1].mode == hold) --k;
      rec.t_start_s = ns_to_s(commanded_[k].effect_ns - flight_start_ns);
      rec.speed_at_start_m_s = std::sqrt(s.state[kVx] * s.state[kVx] + s.state[kVy] * s.state[kVy] +
                                         s.state[kVz] * s.state[kVz]);
      for (int i = 0; i < 3; ++i) start_p[i] = s.state[kPx + i];
      out.push_back(rec);
    } else if (!h && in_hold) {
      out.back().t_end_s = ns_to_s(c.effect_ns - flight_start_ns);
      out.back().next = static_cast<Mode>(std::max<std::int8_t>(c.mode, 0));
    }
    in_hold = h;
    if (!h) continue;
    double d2 = 0.0, s2 = 0.0;
    for (int i = 0; i < 3; ++i) {
      const double e = s.state[kPx + i] - static_cast<double>(c.ref[i]);
      const double f = s.state[kPx + i] - start_p[i];
      d2 += e * e;
      s2 += f * f;
    }
    out.back().max_deviation_m = std::max(out.back().max_deviation_m, std::sqrt(d2));
    out.back().max_from_start_m = std::max(out.back().max_from_start_m, std::sqrt(s2));
  }
  return out;
}

TrialResult FlightRecorder::finish(TimeNs flight_start_ns, TimeNs end_ns, bool completed_task,
                                   bool timed_out) {
  drain_telemetry();
  for (std::ofstream* f : {&mocap_, &estimates_, &plans_, &commands_, &radio_}) f->flush();
  const Task& task = cfg_.task;
  const TimeNs period = s_to_ns(cfg_.control_period_ms * 1e-3);
  std::ofstream csv(cfg_.dir + "/trial_00.csv");
  if (!csv) throw std::runtime_error("cannot write " + cfg_.dir + "/trial_00.csv");
  csv.precision(7);
  write_trial_log_header(csv);

  TrialResult r;
  r.trial = 0;
  int crashed_flag = 0;
  std::size_t hint = 0;
  std::vector<double> plan_ms;
  for (const Tick& k : ticks_) {
    if (k.tick_ns < flight_start_ns || k.tick_ns > end_ns) continue;
    if (k.planned) {
      ++r.plans;
      plan_ms.push_back(k.plan_ms);
    } else {
      ++r.hover_fallback_steps;  // no plan this tick (the interim policy held or cut thrust)
    }
    TrialLogRow row;
    row.t = k.tick_ns - flight_start_ns;
    const SimTelemetry* s = truth_at(k.tick_ns, &hint);
    for (int i = 0; i < kStateDim; ++i) row.truth[i] = s ? s->state[i] : std::nan("");
    row.contact = s ? static_cast<Contact>(s->contact) : Contact::kNone;
    row.est = k.est;
    row.est_valid = k.est_valid;
    row.waypoint = k.waypoint;
    row.lap = k.legs_done / std::max(1, task.n_waypoints);
    if (s) {
      float xf[kStateDim];
      for (int i = 0; i < kStateDim; ++i) xf[i] = static_cast<float>(s->state[i]);
      const float* w = task.waypoints_m[k.waypoint];
      row.cost = state_cost(task.cost, task.arena, xf, w, &crashed_flag);
    } else {
      row.cost = std::nan("");
    }
    r.total_cost += row.cost;
    // The mean of the commands flown over [tick, tick + period): telemetry sample j holds the
    // command applied over (mono_ns[j-1], mono_ns[j]].
    double sum[kControlDim] = {}, covered = 0.0;
    const TimeNs a = k.tick_ns, b = k.tick_ns + period;
    for (std::size_t j = std::max<std::size_t>(hint, 1);
         j < truth_.size() && truth_[j - 1].mono_ns < b; ++j) {
      const TimeNs lo = std::max(a, truth_[j - 1].mono_ns), hi = std::min(b, truth_[j].mono_ns);
      if (hi <= lo) continue;
      const double w = static_cast<double>(hi - lo);
      for (int c = 0; c < kControlDim; ++c) sum[c] += w * truth_[j].applied[c];
      covered += w;
    }
    Control cmd;
    for (int c = 0; c < kControlDim; ++c)
      cmd[c] = covered > 0 ? static_cast<float>(sum[c] / covered) : (s ? s->applied[c] : NAN);
    write_trial_log_row(csv, row, cmd);
    ++rows_;
    r.laps_done = row.lap;
  }
  PassTracker passes(task.arena, cfg_.pass_radius_m);
  for (const SimTelemetry& s : truth_) {
    if (s.mono_ns < flight_start_ns || s.mono_ns > end_ns) continue;
    State x;
    for (int i = 0; i < kStateDim; ++i) x[i] = s.state[i];
    passes.update(x);
  }
  const std::vector<double> pv = passes.finish();
  r.passes = static_cast<int>(pv.size());
  r.closest_passes_mean_m = mean_of_smallest(pv, 8);
  r.contact = contact();
  if (r.contact != Contact::kNone && touchdown_.load()) {
    r.contact = Contact::kNone;
    r.landed = true;
    r.touchdown_speed_m_s = impact_speed_.load();
  }
  r.holds = holds(flight_start_ns, end_ns);
  r.completed = completed_task && r.contact == Contact::kNone;
  r.timed_out = timed_out;
  r.time_s = ns_to_s(end_ns - flight_start_ns);
  r.cost_per_s = r.time_s > 0 ? r.total_cost / r.time_s : 0.0;
  if (!plan_ms.empty()) {
    std::sort(plan_ms.begin(), plan_ms.end());
    r.plan_ms_median = plan_ms[plan_ms.size() / 2];
    r.plan_ms_p99 = plan_ms[std::min(plan_ms.size() - 1, plan_ms.size() * 99 / 100)];
  }
  return r;
}

}  // namespace pi2rh
