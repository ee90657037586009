// The flight shell's log sink (apps/pipeline.h LogSink), on the pipeline's non-real-time logger
// thread: streams every record of every real-time thread to CSV files in the session folder
// (mocap.csv, estimates.csv, plans.csv, commands.csv, radio.csv: "every cycle logged"), receives
// the simulated vehicle's truth telemetry (apps/sim_telemetry.h) on a loopback UDP port, and at the
// end turns both into the trial CSV in the lockstep format (apps/trial_log.h, so
// tools/plot_trial.py reads it) and the Table 3 row of the flight (apps/lockstep.h TrialResult).
//
// Scoring, as the lockstep shell does it: one row per optimizer tick from the flight start, the
// true state at the tick (the newest telemetry sample at or before it), the estimate the tick
// used (at the tick; NaN when the tick had none), the waypoint the tracker held after the tick,
// the task's running cost of the true state toward it (summed over rows: the total cost), and as
// command the mean of the commands the vehicle really flew over [tick, next tick) (from the
// telemetry). Passes by the obstacles from every telemetry sample.
//
// Threads: the LogSink methods run on the logger thread; contact(), telemetry_count() and
// last_telemetry_ns() may be read from any thread while it runs; finish() after the pipeline
// stopped. Set-up and logging code: allocates, writes files.
#pragma once

#include <atomic>
#include <fstream>
#include <string>
#include <vector>

#include "apps/lockstep.h"
#include "apps/pipeline.h"
#include "apps/sim_telemetry.h"
#include "control/task.h"

namespace pi2rh {

struct RecorderConfig {
  std::string dir;  // session folder (exists)
  Task task;
  double control_period_ms = 20.0;
  std::uint16_t telemetry_port = 0;  // 0: no telemetry (no truth: NaN columns, no score)
  std::string telemetry_address = "127.0.0.1";
  double pass_radius_m = 1.0;
};

class FlightRecorder final : public flight::LogSink {
 public:
  // Opens the event files and binds the telemetry port. Throws ConfigError when the port is in
  // use or the address is bad, std::runtime_error when a file cannot be written.
  explicit FlightRecorder(const RecorderConfig& cfg);
  ~FlightRecorder() override;

  void on_rx(const flight::RxRecord& r) override;
  void on_estimate(const flight::EstimateRecord& r) override;
  void on_plan(const flight::PlanRecord& r) override;
  void on_command(const flight::CommandRecord& r) override;
  void on_radio(const flight::RadioRecord& r) override;
  void on_idle(TimeNs now_ns) override;

  // Any thread.
  Contact contact() const { return static_cast<Contact>(contact_.load()); }
  TimeNs contact_ns() const { return contact_ns_.load(); }
  float impact_speed_m_s() const { return impact_speed_.load(); }  // of that contact
  // The contact was the landing's touchdown (the shell judged it soft): finish() reports it as
  // landed, not as a crash.
  void accept_touchdown() { touchdown_.store(true); }
  std::uint64_t telemetry_count() const { return telemetry_n_.load(); }
  bool vehicle_said_goodbye() const { return goodbye_.load(); }

  // After the pipeline stopped: writes trial_00.csv and returns the flight's row. flight_start:
  // the first flying tick; end: the tick of completion, or when the flight was stopped.
  TrialResult finish(TimeNs flight_start_ns, TimeNs end_ns, bool completed_task, bool timed_out);
  std::uint64_t rows_written() const { return rows_; }
  std::uint64_t records() const { return records_; }
  std::uint64_t bad_telemetry() const { return bad_telemetry_; }

 private:
  struct Tick {  // what a row needs of a PlanRecord
    TimeNs tick_ns;
    bool est_valid;
    State est;
    int waypoint;
    int legs_done;
    bool planned;
    double plan_ms;
  };
  struct Commanded {  // what the hold measurement needs of a CommandRecord
    TimeNs effect_ns;
    std::int8_t mode;
    float ref[3];
  };
  void drain_telemetry();
  std::vector<HoldRecord> holds(TimeNs flight_start_ns, TimeNs end_ns) const;
  const SimTelemetry* truth_at(TimeNs t, std::size_t* hint) const;

  RecorderConfig cfg_;
  std::ofstream mocap_, estimates_, plans_, commands_, radio_;
  int fd_ = -1;
  std::vector<SimTelemetry> truth_;
  std::vector<Tick> ticks_;
  std::vector<Commanded> commanded_;
  std::atomic<int> contact_{0};
  std::atomic<TimeNs> contact_ns_{0};
  std::atomic<float> impact_speed_{0.f};
  std::atomic<bool> touchdown_{false};
  std::atomic<std::uint64_t> telemetry_n_{0};
  std::atomic<bool> goodbye_{false};
  std::uint64_t bad_telemetry_ = 0;
  std::uint64_t rows_ = 0;
  std::uint64_t records_ = 0;
};

}  // namespace pi2rh
