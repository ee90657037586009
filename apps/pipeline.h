// The real-time flight pipeline (DESIGN.md "The data path"): the same cores as the lockstep shell
// (MocapEstimator, an Optimizer backend, the task's WaypointTracker) on pinned threads, against a
// MocapSource and a Link (real sockets in flight, in-process fakes in tests).
//
//   mocap rx   MocapSource::receive (bounded timeout) -> frame ring -> doorbell
//   estimator  doorbell (bounded wait); sent-command ring -> MocapEstimator::on_command; frame ring
//              -> on_frame; publishes the state predicted to when the next plan's first command
//              takes effect: the next optimizer tick + expected compute + link latency (the mocap
//              latency is covered too: the prediction starts at the frame's measured_ns), under the
//              commands already written to the link (latest estimate)
//   optimizer  periodic at the control period (one plan per rollout step, so the warm start
//              shifts by whole steps): latest estimate -> tracker -> plan() -> latest plan, stamped
//   commander  periodic at its own rate, phase-shifted by the expected compute so that a tick
//              falls when a fresh plan's t0 is one link latency away; rt::PlanDeadline checks the
//              newest plan; CommandPolicy::step() (apps/command_policy.h) decides the command
//              -> command ring -> doorbell
//   radio      doorbell (bounded wait); command ring -> CommandEncoder -> Link::send, newest
//              first (below); sent-command ring -> estimator
//   logger     not real-time: drains one log ring per real-time thread into a LogSink
//
// Radio, skip-to-newest. The vehicle should fly the newest decided command, so after a slow
// Link::send (lost acks, a USB stall) the radio does not work through the backlog: a command it
// pops is skipped when radio_skips() says so for the command queued right behind it (a one-
// command look-ahead, taken once the previous send has returned), else encoded and sent. A
// skipped command is not encoded, not sent, not handed to the estimator (the prediction
// integrates only what the vehicle got) and completes no radio stage; it is logged
// (RadioRecord::skipped: every decided command has its CommandRecord and its RadioRecord) and
// counted (PipelineReport::radio_skipped). The rule: a setpoint is state, a newer one replaces
// it; any other kind is an event, never skipped:
//   - a command that is not a setpoint (today kStop, notify-setpoint-stop) is always sent, in
//     order. An e-stop or arming request, once the supervisor sends them, is an event too; the
//     setpoints before it are skipped (an e-stop cuts the motors whatever the setpoint and
//     nothing may delay it; a disarmed vehicle ignores setpoints): radio_skips() is the one
//     place a new kind is classified;
//   - the setpoint right before a kStop is sent: notify-setpoint-stop only relaxes the priority
//     of the setpoint in force, which stays in force (crazyflie-protocol.md §5.3), so that must
//     be the newest one decided before the stop (kStopping's zero thrust), not an older plan
//     command;
//   - until a zero-thrust setpoint has been written (kOk), zero-thrust setpoints are not skipped:
//     the firmware's thrust lock opens only on one (§5.1, §5.5), so it is the arming command of
//     auto-arming firmware.
// The latency samples (kPlanToCommand, kEndToEnd, kOverhead) are taken at the first command of
// each plan that is written, whether or not earlier ones of that plan were skipped.
//
// Every cycle of every real-time thread pushes one log record; a full ring drops the record and
// counts it (report().overflows). Latency histograms per stage (Hist) and deadline misses per
// stage (Stage) are recorded by the thread that completes the stage.
//
// Real-time contract of the five real-time threads after start-up (a test counts it): no
// allocation, no mutex, no synchronous I/O other than the thread's own socket, no wait without a
// deadline (timers, doorbells and receive timeouts are all bounded). start(), stop(), report()
// and the constructor are set-up code on the shell's thread.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "apps/command_policy.h"
#include "apps/flight_types.h"
#include "apps/lockstep_faults.h"
#include "control/optimizer.h"
#include "control/task.h"
#include "drivers/link.h"
#include "drivers/mocap_source.h"
#include "estimation/mocap_estimator.h"
#include "models/quad_params.h"
#include "rt/latency_histogram.h"
#include "rt/thread_setup.h"

namespace pi2rh::flight {

// One thread's real-time settings (rt/thread_setup.h RtConfig's per-thread part).
struct ThreadRtConfig {
  int fifo_priority = 0;              // 0: not SCHED_FIFO
  std::vector<int> cpus;              // empty: not pinned
  std::size_t stack_bytes = 1 << 20;  // the thread's stack (rt/rt_thread.h)
  std::size_t prefault_stack_bytes = 256 << 10;
  rt::RtConfig rt() const;  // as an RtConfig with the process items off
  static ThreadRtConfig fifo(int priority) {
    ThreadRtConfig c;
    c.fifo_priority = priority;
    return c;
  }
};

struct PipelineConfig {
  Task task;
  QuadParams model_params;
  MocapEstimatorConfig estimator;
  double control_period_ms = 20.0;    // optimizer period; equals the rollout step dt_s
  double commander_period_ms = 10.0;  // divides the control period
  double expected_compute_ms = 5.0;   // plan() time the prediction allows for (and its budget)
  double link_latency_ms = 2.0;       // a command written now takes effect this much later
  double mocap_latency_ms = 6.0;      // only for frames whose source left measured_ns at 0
  double receive_timeout_ms = 50.0;   // MocapSource::receive's bound
  // rt::PlanDeadline: produced - frame measured <= plan_compute_budget_ms, now - frame measured
  // <= plan_max_age_ms.
  double plan_compute_budget_ms = 40.0;
  double plan_max_age_ms = 100.0;
  // Stage budgets (rt::DeadlineMonitor), each measured by the stage's own thread:
  double rx_budget_ms = 1.0;         // kernel arrival -> frame in the ring
  double estimator_budget_ms = 2.0;  // frame in the ring -> estimate published
  double commander_budget_ms = 2.0;  // commander grid instant -> command in the ring
  double radio_budget_ms = 5.0;      // command in the ring -> Link::send returned
  ThreadRtConfig rx_thread = ThreadRtConfig::fifo(70);
  ThreadRtConfig estimator_thread = ThreadRtConfig::fifo(65);
  ThreadRtConfig optimizer_thread = ThreadRtConfig::fifo(20);
  ThreadRtConfig worker_threads = ThreadRtConfig::fifo(20);
  ThreadRtConfig commander_thread = ThreadRtConfig::fifo(75);
  ThreadRtConfig radio_thread = ThreadRtConfig::fifo(80);
  double logger_period_ms = 5.0;  // how often the logger drains the rings
  // Fault injection (`pi2rh fly --stall`, --optimizer-error; tests), in flight time (from the
  // first optimizer tick in kFlying), as the lockstep shell's (apps/lockstep_faults.h): the
  // optimizer thread sleeps stall.duration_ms before the plan() call that starts first at or
  // after each stall instant; plan() calls in the optimizer_error window are not made and count
  // as Status::kDeviceError (the fallback optimizer, once switched to, is not affected).
  StallFault stall;
  LockstepFaultWindow optimizer_error;
  // Every value in range and the periods consistent. Empty when valid.
  std::string validate() const;
};

// Control -> CRTP packet (drivers/crtp once it lands; a test double in tests). noexcept and
// allocation-free: it runs on the radio thread.
class CommandEncoder {
 public:
  virtual ~CommandEncoder() = default;
  virtual bool encode(const CommandMsg& cmd, CrtpPacket* out) noexcept = 0;
};

// Whether the radio skips `cmd` because `behind` is queued right behind it ("Radio" above).
// thrust_lock_open: a zero-thrust setpoint has been written. Pure, noexcept.
bool radio_skips(const CommandMsg& cmd, const CommandMsg& behind, bool thrust_lock_open) noexcept;

// Receives every log record, on the logger thread (not real-time: may allocate, write files).
class LogSink {
 public:
  virtual ~LogSink() = default;
  virtual void on_rx(const RxRecord&) {}
  virtual void on_estimate(const EstimateRecord&) {}
  virtual void on_plan(const PlanRecord&) {}
  virtual void on_command(const CommandRecord&) {}
  virtual void on_radio(const RadioRecord&) {}
  virtual void on_idle(TimeNs /*now_ns*/) {}  // once per logger cycle, after the rings
};

// Called by each real-time thread (and each optimizer worker) on itself, after its set-up and
// right before its loop; and by each real-time thread after its loop. For the real-time tests.
class ThreadProbe {
 public:
  virtual ~ThreadProbe() = default;
  virtual void on_ready(const char* thread) noexcept = 0;
  virtual void on_exit(const char* /*thread*/) noexcept {}
};

// Real-time settings for the optimizer's worker threads: pass hook() as
// OptimizerConfig::worker_init before the optimizer is built; each worker applies `cfg` to itself.
class WorkerRtSetup {
 public:
  WorkerRtSetup(const ThreadRtConfig& cfg, ThreadProbe* probe = nullptr);
  WorkerThreadInit hook() { return WorkerThreadInit{&WorkerRtSetup::apply, this}; }
  rt::RtReport report() const;
  int workers_started() const;

 private:
  static void apply(void* self, int worker);
  rt::RtConfig cfg_;
  ThreadProbe* probe_;
  mutable std::mutex mu_;  // set-up only: the workers' first moments
  rt::RtReport report_;
  int started_ = 0;
};

enum class Hist : int {
  kRx = 0,           // kernel arrival -> frame in the ring (mocap thread)
  kMocapToEstimate,  // kernel arrival -> estimate published
  kEstimateToPlan,   // estimate published -> plan published (wait for the tick + plan())
  kPlanCompute,      // plan() alone
  kPlanToCommand,    // plan published -> its first command written to the link
  kEndToEnd,         // kernel arrival -> the first command of the plan made from it written
  kOverhead,         // the same cycle without plan() and without the waits for the periodic
                     // ticks: the pipeline's own cost (see Pipeline::overhead_ns)
  kOptimizerWake,    // optimizer wake-up latency (woke - grid instant)
  kCommanderWake,    // commander wake-up latency
  kCommanderCycle,   // commander woke -> command in the ring
  kRadioSend,        // Link::send duration (the ack wait)
  kCount
};
inline constexpr int kHistCount = static_cast<int>(Hist::kCount);
const char* to_string(Hist h);

enum Stage : int { kStageRx = 0, kStageEstimator, kStageOptimizer, kStageCommander, kStageRadio };
inline constexpr int kStageCount = 5;

struct RingOverflows {
  std::uint64_t frames = 0, sent_commands = 0, commands = 0;
  std::uint64_t log_rx = 0, log_estimate = 0, log_plan = 0, log_command = 0, log_radio = 0;
  std::uint64_t total() const {
    return frames + sent_commands + commands + log_rx + log_estimate + log_plan + log_command +
           log_radio;
  }
};

struct Progress {
  Phase phase = Phase::kArming;
  TimeNs grid_origin_ns = 0;
  TimeNs flight_start_ns = 0;  // first optimizer tick in kFlying; 0 before
  TimeNs done_ns = 0;          // the tick at which the tracker finished; 0 before
  int waypoint = 0;
  int legs_done = 0;
  bool estimate_valid = false;
  TimeNs last_estimate_ns = 0;
  std::uint64_t frames = 0, estimates = 0, plans = 0, commands = 0, sends = 0;
  MocapRxStats rx;
  LinkStats link;
};

struct PipelineReport {
  std::vector<rt::HistogramSnapshot> hist;  // kHistCount, indexed by Hist
  std::array<rt::StageCounts, kStageCount> stages{};
  std::uint64_t plan_deadline_plans = 0, plan_deadline_late = 0, plan_deadline_lapses = 0;
  RingOverflows overflows;
  std::uint64_t rx_ok = 0, rx_timeouts = 0, rx_errors = 0;
  MocapRxStats rx;  // the mocap source's counters, as last published by the receiver thread
  std::uint64_t estimates = 0, estimates_invalid = 0;
  std::array<std::uint64_t, 5> plan_outcomes{};  // indexed by PlanOutcome
  std::array<std::uint64_t, kCommandSources> command_sources{};
  std::uint64_t encode_errors = 0, send_errors = 0, sends = 0, acks = 0;
  std::uint64_t radio_skipped = 0;  // commands superseded in the radio's ring, not sent
  std::uint64_t optimizer_overruns = 0, optimizer_skipped = 0;
  std::uint64_t commander_overruns = 0, commander_skipped = 0;
  std::uint64_t worker_parts = 0;                          // not tracked by the pipeline (0)
  std::uint64_t stalls_injected = 0, errors_injected = 0;  // fault injection
  bool fallback_used = false;  // the policy switched planning to Parts::fallback
  rt::RtReport rt;             // every thread's set-up checks
  std::string rt_message;      // one line (empty when all real-time)
};

class Pipeline {
 public:
  struct Parts {
    MocapSource* mocap = nullptr;
    Link* link = nullptr;
    Optimizer* optimizer = nullptr;
    CommandPolicy* policy = nullptr;
    // Planned with once the policy asks for it (CommandDecision::request_fallback); may be null.
    Optimizer* fallback = nullptr;
    CommandEncoder* encoder = nullptr;
    LogSink* sink = nullptr;                 // may be null: records are drained and dropped
    ThreadProbe* probe = nullptr;            // may be null
    const WorkerRtSetup* workers = nullptr;  // may be null: its report joins report().rt
  };

  // Allocates and touches every channel. Throws std::invalid_argument for a bad config or a
  // missing part.
  Pipeline(const PipelineConfig& cfg, const Parts& parts);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  // Starts the six threads, each applying its real-time settings to itself, and returns once all
  // of them are ready, with their set-up checks. Throws std::runtime_error when a thread cannot
  // be created. The optimizer grid starts at grid_origin_ns (0: a few ms from now).
  rt::RtReport start(TimeNs grid_origin_ns = 0);
  void set_phase(Phase p) noexcept;
  // The operator's requests, any thread, passed to the policy each cycle (PolicyInput): a land
  // request per call (SIGINT/SIGTERM: the first lands, the second stops the motors), a stop
  // request (motors off now).
  void request_land() noexcept;
  void request_stop() noexcept;
  // Stops and joins the real-time threads, then lets the logger drain every ring and joins it.
  // Idempotent.
  void stop();

  // One reader thread (the shell's): reads the rx and link stats slots.
  Progress progress();
  PipelineReport report() const;
  const PipelineConfig& config() const { return cfg_; }

  // The overhead of one cycle from the stamps of its chain and its command: every hand-off and
  // every thread's own work, without plan() itself and without the two waits for a periodic tick
  // (estimate published -> optimizer grid instant, plan published -> commander grid instant),
  // nor the wake-up latency of those ticks:
  //   (pushed - arrival) + (estimate published - pushed) + (plan begin - optimizer woke)
  //   + (plan published - plan end) + (command pushed - commander woke) + (send begin - pushed).
  static TimeNs overhead_ns(const CommandMsg& cmd, TimeNs send_begin_ns) noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  PipelineConfig cfg_;
};

}  // namespace pi2rh::flight
