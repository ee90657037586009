#include "apps/bench_pipeline.h"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <ostream>
#include <sstream>
#include <vector>

#include "apps/cli.h"
#include "apps/config_io.h"
#include "apps/crtp_encoder.h"
#include "apps/flight_report.h"
#include "apps/pipeline.h"
#include "apps/station_config.h"
#include "apps/synthetic_parts.h"

namespace pi2rh {
namespace {

using namespace flight;

// The parts of each plan cycle's overhead, gathered on the (non-real-time) logger thread.
class OverheadParts final : public LogSink {
 public:
  void on_radio(const RadioRecord& r) override {
    if (!r.cmd.first_of_plan) return;
    const Chain& c = r.cmd.chain;
    rx.push_back(c.frame_pushed_ns - c.frame_arrival_ns);
    estimator.push_back(c.estimate_published_ns - c.frame_pushed_ns);
    optimizer.push_back((c.plan_begin_ns - c.plan_woke_ns) + (c.plan_published_ns - c.plan_end_ns));
    commander.push_back(r.cmd.pushed_ns - r.cmd.woke_ns);
    radio.push_back(r.send_begin_ns - r.cmd.pushed_ns);
    total.push_back(Pipeline::overhead_ns(r.cmd, r.send_begin_ns));
  }
  std::vector<TimeNs> rx, estimator, optimizer, commander, radio, total;
};

TimeNs pct(std::vector<TimeNs> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t rank =
      static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, rank == 0 ? 0 : rank - 1)];
}

void sleep_s(double s) {
  const TimeNs ns = s_to_ns(s);
  timespec ts{static_cast<time_t>(ns / kNsPerS), static_cast<long>(ns % kNsPerS)};
  while (nanosleep(&ts, &ts) != 0) {
  }
}

}  // namespace

int run_pipeline_bench(const PipelineBenchOptions& opt, std::ostream& out) {
  if (!(opt.seconds >= 1.0 && opt.seconds <= 3600.0)) throw ConfigError("--seconds in [1, 3600]");
  if (!(opt.mocap_rate_hz >= 10.0 && opt.mocap_rate_hz <= 1000.0))
    throw ConfigError("--mocap-rate in [10, 1000] Hz");
  const Task task = load_task("configs/tasks/paper.yaml");
  StationConfig st;
  load_station_config(opt.station_path, &st);
  OptimizerConfig oc;
  oc.rollouts = opt.rollouts;
  if (std::string e = oc.validate(); !e.empty()) throw ConfigError(e);
  PipelineConfig pc = st.pipeline;
  pc.task = task;
  pc.control_period_ms = oc.dt_s * 1e3;
  pc.mocap_latency_ms = st.mocap_latency_ms;
  if (std::string e = pc.validate(); !e.empty()) throw ConfigError(opt.station_path + ": " + e);

  rt::RtReport all;
  rt::apply_process_memory(st.process_rt(), all);
  WorkerRtSetup workers(pc.worker_threads);
  oc.worker_init = workers.hook();
  const OptimizerFactory factory = model_factory(opt.model, pc.model_params, task, oc.backend);
  std::string err;
  auto optimizer = factory(oc, &err);
  if (!optimizer) throw std::runtime_error("cannot build the optimizer: " + err);
  const double start[3] = {task.waypoints_m[0][0], task.waypoints_m[0][1], task.waypoints_m[0][2]};
  SyntheticMocap mocap(opt.mocap_rate_hz, start, s_to_ns(st.mocap_latency_ms * 1e-3));
  InstantLink link;
  crtp::ThrustScale scale;
  scale.max_thrust_per_motor_n = st.max_thrust_per_motor_n;
  CrtpCommandEncoder encoder(crtp::RateSetpointFormat::kManual, scale);
  InterimCommandPolicy policy(st.policy);
  OverheadParts parts_log;
  Pipeline::Parts parts;
  parts.mocap = &mocap;
  parts.link = &link;
  parts.optimizer = optimizer.get();
  parts.policy = &policy;
  parts.encoder = &encoder;
  parts.sink = &parts_log;
  parts.workers = &workers;
  Pipeline p(pc, parts);
  {
    const rt::RtReport r = p.start();
    all.checks.insert(all.checks.end(), r.checks.begin(), r.checks.end());
  }
  out << "pipeline overhead benchmark: in-process mocap at " << opt.mocap_rate_hz
      << " Hz, instant link, CPU optimizer K = " << opt.rollouts << " (" << opt.model
      << "), station " << opt.station_path << ", " << opt.seconds << " s flying\n";
  out << "real-time set-up: "
      << (rt::realtime_ok(all) ? "all items ok" : rt::summarize_problems(all)) << "\n";
  sleep_s(0.5);
  p.set_phase(Phase::kFlying);
  sleep_s(opt.seconds);
  p.set_phase(Phase::kStopping);
  sleep_s(0.2);
  p.stop();
  const PipelineReport rep = p.report();
  out << "\n";
  print_latency_table(rep, out);
  out << "\n";
  print_deadlines(rep, out);

  struct Row {
    const char* name;
    const std::vector<TimeNs>* v;
  };
  const Row rows[] = {{"mocap rx (arrival -> ring)", &parts_log.rx},
                      {"estimator (ring -> estimate published)", &parts_log.estimator},
                      {"optimizer outside plan()", &parts_log.optimizer},
                      {"commander (woke -> command in ring)", &parts_log.commander},
                      {"radio (ring -> send begins)", &parts_log.radio},
                      {"total overhead per plan cycle", &parts_log.total}};
  out << "\noverhead per plan cycle (" << parts_log.total.size() << " cycles), us:\n"
      << std::left << std::setw(42) << "part" << std::right << std::setw(9) << "p50" << std::setw(9)
      << "p99" << std::setw(9) << "p99.9" << std::setw(9) << "max\n";
  std::ostringstream js;
  js << std::setprecision(6)
     << "{\"benchmark\": \"pipeline overhead\", \"mocap_rate_hz\": " << opt.mocap_rate_hz
     << ", \"rollouts\": " << opt.rollouts << ", \"seconds\": " << opt.seconds
     << ", \"cycles\": " << parts_log.total.size() << ", \"parts_us\": {";
  bool first = true;
  for (const Row& r : rows) {
    const double p50 = pct(*r.v, 50) * 1e-3, p99 = pct(*r.v, 99) * 1e-3,
                 p999 = pct(*r.v, 99.9) * 1e-3,
                 mx = r.v->empty() ? 0.0 : *std::max_element(r.v->begin(), r.v->end()) * 1e-3;
    out << std::left << std::setw(42) << r.name << std::right << std::fixed << std::setprecision(1)
        << std::setw(9) << p50 << std::setw(9) << p99 << std::setw(9) << p999 << std::setw(8) << mx
        << "\n";
    js << (first ? "" : ", ") << "\"" << r.name << "\": {\"p50\": " << p50 << ", \"p99\": " << p99
       << ", \"p999\": " << p999 << ", \"max\": " << mx << "}";
    first = false;
  }
  out << std::defaultfloat;
  const double p99 = pct(parts_log.total, 99) * 1e-3;
  out << "\npipeline overhead p99 " << std::fixed << std::setprecision(1) << p99
      << " us (target <= " << opt.target_us
      << " us): " << (p99 <= opt.target_us ? "met" : "NOT met") << std::defaultfloat << "\n";
  js << "}, \"overhead_p99_us\": " << p99 << ", \"target_us\": " << opt.target_us
     << ", \"pipeline\": " << report_json(rep) << "}\n";
  if (!opt.json_path.empty()) {
    ensure_parent_dir(opt.json_path);
    std::ofstream f(opt.json_path);
    f << js.str();
    out << "wrote " << opt.json_path << "\n";
  }
  return kExitOk;
}

}  // namespace pi2rh
