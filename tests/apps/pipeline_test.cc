// The real-time pipeline (apps/pipeline.h) with in-process fakes of its parts: every cycle is
// logged and accounted for, the command that reaches the link is the one the policy decided, the
// estimate handed to the optimizer is predicted to when the plan's first command takes effect
// (closed forms below), and an optimizer stall or a mocap dropout ends in the interim policy's
// hold-then-zero-thrust; after a stalled send the radio writes the newest command and skips the
// older setpoints, never a stop. Real threads and clocks, but no assertion on how fast anything
// ran: every expected value follows from the recorded stamps, or from a stall the test holds.
#include "apps/pipeline.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <set>

#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "tests/apps/pipeline_fakes.h"

using namespace pi2rh;
using namespace pi2rh::flight;
using test::sleep_until;

namespace {

PipelineConfig test_config() {
  PipelineConfig c;
  c.task = load_task("configs/tasks/paper.yaml");
  // SCHED_OTHER and unpinned: these tests check behaviour, and share the machine.
  for (ThreadRtConfig* t : {&c.rx_thread, &c.estimator_thread, &c.optimizer_thread,
                            &c.worker_threads, &c.commander_thread, &c.radio_thread}) {
    t->fifo_priority = 0;
  }
  return c;
}

void run_for(TimeNs ns) { sleep_until(rt::monotonic_now_ns() + ns); }

constexpr TimeNs kMs = kNsPerMs;

Control hover_u(const QuadParams& p, float factor = 1.0f) {
  Control u;
  u[kThrust] = p.hover_thrust_n() * factor;
  return u;
}

bool same(const Control& a, const Control& b) {
  for (int c = 0; c < kControlDim; ++c) {
    if (a[c] != b[c]) return false;
  }
  return true;
}

struct Rig {
  PipelineConfig cfg;
  test::FakeMocap mocap;
  test::RecordingLink link;
  test::TestEncoder encoder;
  test::ConstantOptimizer optimizer;
  InterimCommandPolicy policy;
  test::CollectingSink sink;
  Pipeline::Parts parts() {
    Pipeline::Parts p;
    p.mocap = &mocap;
    p.link = &link;
    p.optimizer = &optimizer;
    p.policy = &policy;
    p.encoder = &encoder;
    p.sink = &sink;
    return p;
  }
  Rig(const PipelineConfig& c, double rate_hz, const double p0[3], const double v[3],
      const Control& u, const InterimPolicyConfig& pc = {})
      : cfg(c),
        mocap(rate_hz, p0, v, s_to_ns(c.mocap_latency_ms * 1e-3)),
        optimizer(u),
        policy(pc) {}
};

// Polls done() every poll_ns until it holds (true) or timeout_ns passes (false).
template <class Pred>
bool wait_for(Pred done, TimeNs timeout_ns = 5 * kNsPerS, TimeNs poll_ns = kMs / 2) {
  const TimeNs give_up = rt::monotonic_now_ns() + timeout_ns;
  while (!done()) {
    if (rt::monotonic_now_ns() > give_up) return false;
    run_for(poll_ns);
  }
  return true;
}

// The radio records of the commands written to the link (not skipped), in order.
std::vector<const RadioRecord*> written(const test::CollectingSink& sink) {
  std::vector<const RadioRecord*> w;
  for (const RadioRecord& r : sink.radio) {
    if (!r.skipped) w.push_back(&r);
  }
  return w;
}

const double kStill[3] = {0.0, 0.0, 0.0};
const double kStart[3] = {-1.6, -1.2, 1.0};  // the paper task's first waypoint

}  // namespace

TEST_CASE("every cycle is logged, the counts agree, and each packet is the command decided") {
  Rig rig(test_config(), 100.0, kStart, kStill, hover_u(QuadParams{}));
  {
    Pipeline p(rig.cfg, rig.parts());
    p.start();
    run_for(300 * kMs);
    p.set_phase(Phase::kFlying);
    // The shell's reader (progress(), report()) while the threads run, as `pi2rh fly` polls.
    std::uint64_t last_commands = 0;
    int regressions = 0;
    for (int i = 0; i < 14; ++i) {
      run_for(50 * kMs);
      const Progress pr = p.progress();
      regressions += pr.commands < last_commands ? 1 : 0;
      last_commands = pr.commands;
      (void)p.report();
    }
    CHECK(regressions == 0);
    CHECK(last_commands > 0);
    p.set_phase(Phase::kStopping);
    run_for(200 * kMs);
    p.stop();
    const PipelineReport r = p.report();
    CHECK(p.progress().commands == rig.sink.commands.size());
    CHECK(r.overflows.total() == 0);
    // One record per cycle of each thread.
    CHECK(rig.sink.rx.size() == r.rx_ok + r.rx_timeouts + r.rx_errors);
    CHECK(r.rx_ok == rig.mocap.delivered());
    CHECK(rig.sink.estimates.size() == r.estimates);
    std::uint64_t outcomes = 0;
    for (std::uint64_t n : r.plan_outcomes) outcomes += n;
    CHECK(rig.sink.plans.size() == outcomes);
    std::uint64_t sources = 0;
    for (std::uint64_t n : r.command_sources) sources += n;
    CHECK(rig.sink.commands.size() == sources);
    CHECK(rig.sink.radio.size() == rig.sink.commands.size());
    CHECK(r.sends == rig.link.count());
    CHECK(r.encode_errors == 0);
    // Every decided command was written or skipped (a loaded machine may delay the radio so
    // that two commands queue: then the older is skipped), and the counter agrees with the log.
    const std::vector<const RadioRecord*> sent = written(rig.sink);
    CHECK(r.sends + r.radio_skipped == rig.sink.commands.size());
    CHECK(rig.sink.radio.size() - sent.size() == r.radio_skipped);
    // Estimates were made from every frame (one estimate may take several frames).
    std::uint64_t frames_in_estimates = 0;
    for (const EstimateRecord& e : rig.sink.estimates)
      frames_in_estimates += static_cast<std::uint64_t>(e.frames);
    CHECK(frames_in_estimates == r.rx_ok);
    REQUIRE(r.plan_outcomes[static_cast<size_t>(PlanOutcome::kPlanned)] > 10);
    CHECK(r.command_sources[static_cast<size_t>(CommandSource::kPlan)] > 10);
    CHECK(r.command_sources[static_cast<size_t>(CommandSource::kStop)] > 0);

    // The radio saw the decided commands in order; each packet, in order, is the command
    // record of the same sequence number, with its u.
    std::size_t out_of_order = 0;
    for (std::size_t i = 0; i < rig.sink.radio.size(); ++i)
      out_of_order += rig.sink.radio[i].cmd.seq != rig.sink.commands[i].msg.seq ? 1 : 0;
    CHECK(out_of_order == 0);
    REQUIRE(rig.link.count() == sent.size());
    std::size_t mismatches = 0;
    for (std::size_t i = 0; i < rig.link.count(); ++i) {
      const test::SentPacket& s = rig.link.packet(i);
      REQUIRE(sent[i]->cmd.seq >= 1);
      const CommandMsg& m = rig.sink.commands[sent[i]->cmd.seq - 1].msg;
      if (s.seq != m.seq || s.kind != m.kind || !same(s.u, m.u)) ++mismatches;
    }
    CHECK(mismatches == 0);
    // Plan commands are the constant plan's; arming and stopping send zero thrust, then stop.
    for (const CommandRecord& c : rig.sink.commands) {
      if (c.msg.source == CommandSource::kPlan) CHECK(same(c.msg.u, hover_u(QuadParams{})));
      if (c.phase == Phase::kArming) CHECK(c.msg.source == CommandSource::kZeroThrust);
      if (c.msg.source == CommandSource::kZeroThrust) CHECK(same(c.msg.u, Control{}));
    }
    CHECK(rig.sink.commands.back().msg.kind == CommandKind::kStop);
    // The latency histograms took one sample per plan that had a command of its own (as the
    // newest plan) written to the link.
    std::set<std::uint64_t> plans_written;
    for (const RadioRecord* w : sent) {
      if (w->cmd.from_newest) plans_written.insert(w->cmd.chain.plan_seq);
    }
    CHECK(r.hist[static_cast<size_t>(Hist::kEndToEnd)].count == plans_written.size());
    CHECK(r.hist[static_cast<size_t>(Hist::kOverhead)].count == plans_written.size());
    CHECK(r.hist[static_cast<size_t>(Hist::kRx)].count == r.rx_ok);
    CHECK(r.stages[kStageRx].completions == r.rx_ok);
    CHECK(r.stages[kStageCommander].completions == rig.sink.commands.size());
  }
}

TEST_CASE("the estimate for the optimizer is predicted to tick + compute + link latency") {
  // A body at constant velocity, level, with hover-thrust commands: the analytic model keeps the
  // velocity, so the predicted position is the true position at the target instant.
  const double v[3] = {0.5, -0.3, 0.2};
  PipelineConfig cfg = test_config();
  Rig rig(cfg, 100.0, kStart, v, hover_u(QuadParams{}));
  Pipeline p(rig.cfg, rig.parts());
  p.start();
  run_for(400 * kMs);
  p.set_phase(Phase::kFlying);
  run_for(800 * kMs);
  p.stop();
  const TimeNs origin = p.progress().grid_origin_ns;
  const TimeNs period = s_to_ns(cfg.control_period_ms * 1e-3);
  const TimeNs lead = s_to_ns((cfg.expected_compute_ms + cfg.link_latency_ms) * 1e-3);
  REQUIRE(rig.optimizer.count() > 20);
  double worst_pos = 0.0, worst_vel = 0.0;
  std::size_t off_grid = 0;
  // Skip the first plans: the zero-thrust commands of arming are still inside their prediction
  // windows (the estimator integrates the commands that were really sent).
  for (std::size_t i = 8; i < rig.optimizer.count(); ++i) {
    const Stamped<State>& s = rig.optimizer.state(i);
    if ((s.measured_ns - origin - lead) % period != 0) ++off_grid;
    for (int a = 0; a < 3; ++a) {
      worst_pos =
          std::max(worst_pos, std::abs(s.value[kPx + a] - rig.mocap.position(a, s.measured_ns)));
      worst_vel = std::max(worst_vel, std::abs(s.value[kVx + a] - v[a]));
    }
  }
  CHECK(off_grid == 0);
  // Noise-free frames of a ramp: the constant-acceleration filter tracks it without bias once
  // settled; 1 mm / 1 cm/s leave room for its settling after 0.4 s + 8 plans.
  CHECK(worst_pos < 1e-3);
  CHECK(worst_vel < 1e-2);
  // (Without the forward prediction the position error would be |v| (target - measured), at
  // least 0.2 m/s x 13 ms = 2.6 mm on the slowest axis.)
}

TEST_CASE("the prediction integrates the commands already sent (closed form under thrust)") {
  // A still body while the commands ask for 1.3 x hover thrust, level: the model's vertical
  // acceleration is a = 0.3 g from the first command's effect on; the filter itself sees no
  // motion. So at every estimate whose window [frame measured, target] lies after the commands
  // began, vz = a (target - measured) and z = z0 + a (target - measured)^2 / 2.
  PipelineConfig cfg = test_config();
  const QuadParams qp;
  Rig rig(cfg, 100.0, kStart, kStill, hover_u(qp, 1.3f));
  Pipeline p(rig.cfg, rig.parts());
  p.start();
  run_for(300 * kMs);
  p.set_phase(Phase::kFlying);
  run_for(600 * kMs);
  p.stop();
  // The first command of 1.3 x hover written to the link, and when it took effect.
  TimeNs first_applied = 0;
  for (const RadioRecord& r : rig.sink.radio) {
    if (r.cmd.source == CommandSource::kPlan && !r.skipped) {
      first_applied = r.send_begin_ns + s_to_ns(cfg.link_latency_ms * 1e-3);
      break;
    }
  }
  REQUIRE(first_applied > 0);
  const double a = 0.3 * qp.gravity_m_s2;
  int checked = 0;
  double worst_vz = 0.0, worst_z = 0.0;
  for (const EstimateRecord& e : rig.sink.estimates) {
    const Chain& c = e.msg.chain;
    if (c.frame_measured_ns < first_applied + 50 * kMs) continue;  // filter has seen only stillness
    const double dt = static_cast<double>(e.msg.target_ns - c.frame_measured_ns) * 1e-9;
    worst_vz = std::max(worst_vz, std::abs(e.msg.predicted[kVz] - a * dt));
    worst_z = std::max(worst_z, std::abs(e.msg.predicted[kPz] - (kStart[2] + 0.5 * a * dt * dt)));
    ++checked;
  }
  REQUIRE(checked > 20);
  // RK4 is exact for a constant acceleration; what is left is the filter's own (tiny) velocity
  // from its settling: 5 mm/s and 0.2 mm allow for that. The vz without commands would be 0, an
  // error of a * dt >= 2.9 m/s^2 * 13 ms = 38 mm/s.
  CHECK(worst_vz < 5e-3);
  CHECK(worst_z < 2e-4);
}

TEST_CASE("optimizer stall: the last plan command is held for hold_ms, then zero thrust") {
  PipelineConfig cfg = test_config();
  Control u;
  u[kCmdP] = 0.1f;
  u[kCmdQ] = -0.2f;
  u[kCmdR] = 0.3f;
  u[kThrust] = 0.31f;
  InterimPolicyConfig pc;
  pc.hold_ms = 80.0;
  Rig rig(cfg, 100.0, kStart, kStill, u, pc);
  Pipeline p(rig.cfg, rig.parts());
  p.start();
  run_for(300 * kMs);
  p.set_phase(Phase::kFlying);
  run_for(400 * kMs);
  const TimeNs stall_at = rt::monotonic_now_ns();
  rig.optimizer.stall(2 * kNsPerS);  // the next plan() call hangs for 2 s
  run_for(600 * kMs);
  p.stop();
  // From the stall on: plan commands (until the newest plan ages out), then holds (the same u)
  // for hold_ms from the first hold, then zero thrust; the first hold came when the plan was no
  // longer on time. (Before the stall a loaded machine may have let a plan lapse: not checked.)
  std::size_t i = 0;
  const auto& cmds = rig.sink.commands;
  while (i < cmds.size() && cmds[i].msg.woke_ns < stall_at) ++i;
  REQUIRE(i < cmds.size());
  REQUIRE(cmds[i].phase == Phase::kFlying);
  while (i < cmds.size() && cmds[i].msg.source == CommandSource::kPlan) {
    CHECK(same(cmds[i].msg.u, u));
    CHECK(cmds[i].timeliness == rt::PlanTimeliness::kOnTime);
    ++i;
  }
  REQUIRE(i < cmds.size());
  const TimeNs link = s_to_ns(cfg.link_latency_ms * 1e-3);
  auto policy_now = [&](std::size_t k) { return cmds[k].msg.effect_ns - link; };
  const TimeNs hold_start = policy_now(i);
  CHECK(cmds[i].timeliness != rt::PlanTimeliness::kOnTime);
  int holds = 0;
  while (i < cmds.size() && cmds[i].msg.source == CommandSource::kHold) {
    CHECK(same(cmds[i].msg.u, u));
    ++holds;
    ++i;
  }
  CHECK(holds >= 1);
  REQUIRE(i < cmds.size());
  CHECK(cmds[i].msg.source == CommandSource::kZeroThrust);
  // On the clock the policy was given: the last hold within hold_ms of the first, the first zero
  // thrust at or beyond it.
  const TimeNs hold_ns = s_to_ns(pc.hold_ms * 1e-3);
  CHECK(policy_now(i - 1) - hold_start < hold_ns);
  CHECK(policy_now(i) - hold_start >= hold_ns);
  for (; i < cmds.size(); ++i) {
    CHECK(cmds[i].msg.source == CommandSource::kZeroThrust);
    CHECK(same(cmds[i].msg.u, Control{}));
  }
  // What reached the link is the same sequence, less what the radio skipped.
  const std::vector<const RadioRecord*> sent = written(rig.sink);
  REQUIRE(rig.link.count() == sent.size());
  for (std::size_t k = 0; k < sent.size(); ++k) {
    CHECK(rig.link.packet(k).seq == sent[k]->cmd.seq);
    REQUIRE(cmds[sent[k]->cmd.seq - 1].msg.seq == sent[k]->cmd.seq);
    CHECK(same(rig.link.packet(k).u, cmds[sent[k]->cmd.seq - 1].msg.u));
  }
}

TEST_CASE("mocap dropout: no estimate, no plan, hold then zero thrust; plans resume after") {
  PipelineConfig cfg = test_config();
  Rig rig(cfg, 100.0, kStart, kStill, hover_u(QuadParams{}));
  Pipeline p(rig.cfg, rig.parts());
  p.start();
  run_for(300 * kMs);
  p.set_phase(Phase::kFlying);
  run_for(300 * kMs);
  const TimeNs paused_at = rt::monotonic_now_ns();
  rig.mocap.pause(true);
  run_for(500 * kMs);
  const TimeNs resumed_at = rt::monotonic_now_ns();
  rig.mocap.pause(false);
  run_for(500 * kMs);
  p.stop();
  const PipelineReport r = p.report();
  CHECK(r.plan_outcomes[static_cast<size_t>(PlanOutcome::kNoEstimate)] > 5);
  // The command sources while flying, as runs: somewhere a plan run, a hold run, a zero-thrust
  // run that lies in the dropout (from its start to its end plus the estimator's restart), and
  // a plan run again. (A loaded machine may add a lapse elsewhere: not what this test is about.)
  struct Run {
    CommandSource source;
    TimeNs first_ns, last_ns;
  };
  std::vector<Run> runs;
  for (const CommandRecord& c : rig.sink.commands) {
    if (c.phase != Phase::kFlying) continue;
    if (runs.empty() || runs.back().source != c.msg.source)
      runs.push_back({c.msg.source, c.msg.woke_ns, c.msg.woke_ns});
    runs.back().last_ns = c.msg.woke_ns;
  }
  std::string got;
  for (const Run& run : runs) got += std::string(to_string(run.source)) + " ";
  CAPTURE(got);
  bool found = false;
  for (std::size_t k = 0; k + 3 < runs.size() && !found; ++k) {
    found = runs[k].source == CommandSource::kPlan && runs[k + 1].source == CommandSource::kHold &&
            runs[k + 2].source == CommandSource::kZeroThrust &&
            runs[k + 3].source == CommandSource::kPlan && runs[k + 1].first_ns >= paused_at &&
            runs[k + 2].last_ns >= resumed_at - 100 * kMs && runs[k + 2].first_ns <= resumed_at;
  }
  CHECK(found);
  CHECK(runs.back().source == CommandSource::kPlan);
}

TEST_CASE("the command policy is the one place the command is decided: a swapped one rules") {
  struct Fixed final : CommandPolicy {
    void reset() noexcept override {}
    CommandDecision step(const flight::PolicyInput& in) noexcept override {
      CommandDecision d;
      d.source = CommandSource::kOther;
      d.u[kCmdP] = 1.5f;
      d.u[kThrust] = static_cast<float>(in.phase == Phase::kFlying ? 0.2 : 0.1);
      return d;
    }
  } fixed;
  Rig rig(test_config(), 100.0, kStart, kStill, hover_u(QuadParams{}));
  Pipeline::Parts parts = rig.parts();
  parts.policy = &fixed;
  Pipeline p(rig.cfg, parts);
  p.start();
  run_for(200 * kMs);
  p.set_phase(Phase::kFlying);
  run_for(300 * kMs);
  p.stop();
  REQUIRE(rig.link.count() > 10);
  int flying = 0;
  for (std::size_t i = 0; i < rig.link.count(); ++i) {
    const Control& u = rig.link.packet(i).u;
    CHECK(u[kCmdP] == 1.5f);
    CHECK((u[kThrust] == 0.1f || u[kThrust] == 0.2f));
    flying += u[kThrust] == 0.2f ? 1 : 0;
  }
  CHECK(flying > 0);
}

TEST_CASE("a full log ring drops records and counts each one: logged + dropped = cycles") {
  PipelineConfig cfg = test_config();
  cfg.estimator.min_frames = 1;
  Rig rig(cfg, 5000.0, kStart, kStill, hover_u(QuadParams{}));  // 5 kHz: fills 4096 in < 1 s
  Pipeline p(rig.cfg, rig.parts());
  p.start();
  rig.sink.block_rx(true);  // the logger hangs in its first rx record
  // Until the mocap thread has made more records than the ring holds and some were dropped (a
  // loaded machine or a sanitizer build makes fewer than 5 kHz: it takes longer, bounded at 20 s).
  CHECK(wait_for([&] { return p.report().overflows.log_rx >= 100; }, 20 * kNsPerS, 50 * kMs));
  rig.sink.block_rx(false);
  run_for(100 * kMs);
  p.stop();
  const PipelineReport r = p.report();
  CHECK(r.overflows.log_rx > 0);
  CHECK(rig.sink.rx.size() + r.overflows.log_rx == r.rx_ok + r.rx_timeouts + r.rx_errors);
  CHECK(r.overflows.total() >= r.overflows.log_rx);
}

TEST_CASE("a bad config or a missing part is refused before any thread starts") {
  PipelineConfig cfg = test_config();
  cfg.commander_period_ms = 7.0;  // does not divide 20
  Rig rig(test_config(), 100.0, kStart, kStill, hover_u(QuadParams{}));
  CHECK_THROWS_AS(Pipeline(cfg, rig.parts()), std::invalid_argument);
  Pipeline::Parts parts = rig.parts();
  parts.link = nullptr;
  CHECK_THROWS_AS(Pipeline(test_config(), parts), std::invalid_argument);
  PipelineConfig c2 = test_config();
  c2.radio_thread.fifo_priority = 99;  // above rt::kMaxFifoPriority
  CHECK_THROWS_AS(Pipeline(c2, rig.parts()), std::invalid_argument);
}

TEST_CASE("radio_skips: only a setpoint with a newer command behind it, not before a stop") {
  CommandMsg sp, zero, stop;
  sp.u[kThrust] = 0.3f;
  stop.kind = CommandKind::kStop;
  struct Case {
    const CommandMsg* cmd;
    const CommandMsg* behind;
    bool lock_open;
    bool skips;
  };
  const Case cases[] = {
      {&sp, &sp, true, true},      // a newer setpoint replaces it
      {&sp, &zero, true, true},    // whatever its thrust
      {&sp, &sp, false, true},     // the thrust lock matters only for zero-thrust setpoints
      {&zero, &sp, true, true},    // zero thrust once the lock is open: a setpoint like any
      {&zero, &sp, false, false},  // the first zero thrust opens the lock: kept
      {&zero, &zero, false, false},
      {&sp, &stop, true, false},  // the setpoint a stop leaves in force
      {&zero, &stop, true, false},
      {&stop, &sp, true, false},  // events are never skipped
      {&stop, &stop, true, false},
      {&stop, &sp, false, false},
  };
  for (const Case& c : cases) {
    CAPTURE(&c - cases);
    CHECK(radio_skips(*c.cmd, *c.behind, c.lock_open) == c.skips);
  }
}

namespace {

// Step k of this policy decides command k (the commander numbers its commands from 1 after
// reset()): a setpoint with roll rate k (so each packet says which command it is) and thrust
// 0.3 N, zero thrust for k < zero_until. Relative to the seq b that the link holds
// (RecordingLink::held_seq, 0 until a send is held): command b + stop_at is a kStop, b + zero_at
// has zero thrust, and step b + block_at blocks inside step() until open() (bounded, 10 s). So
// while the link holds b, exactly the commands b + 1 .. b + block_at - 1 are queued for the radio,
// whatever the machine's load.
class StallScript final : public CommandPolicy {
 public:
  StallScript(const test::RecordingLink& link, int block_at) : link_(link), block_at_(block_at) {}
  int zero_until = 0, stop_at = 0, zero_at = 0;
  void reset() noexcept override { k_ = 0; }
  CommandDecision step(const PolicyInput&) noexcept override {
    const std::uint64_t k = ++k_;
    CommandDecision d;
    d.source = CommandSource::kOther;
    d.u[kCmdP] = static_cast<float>(k);
    d.u[kThrust] = k < static_cast<std::uint64_t>(zero_until) ? 0.0f : 0.3f;
    const std::uint64_t b = link_.held_seq();
    if (b == 0) return d;
    if (zero_at > 0 && k == b + static_cast<std::uint64_t>(zero_at)) d.u[kThrust] = 0.0f;
    if (stop_at > 0 && k == b + static_cast<std::uint64_t>(stop_at)) {
      d.kind = CommandKind::kStop;
      d.source = CommandSource::kStop;
      d.u = Control{};
    }
    if (k == b + static_cast<std::uint64_t>(block_at_)) {
      blocked_at_.store(k);
      const TimeNs give_up = rt::monotonic_now_ns() + 10 * kNsPerS;
      while (!open_.load() && rt::monotonic_now_ns() < give_up)
        sleep_until(rt::monotonic_now_ns() + 100'000);
    }
    return d;
  }
  std::uint64_t blocked_at() const { return blocked_at_.load(); }
  void open() { open_.store(true); }

 private:
  const test::RecordingLink& link_;
  const int block_at_;
  std::uint64_t k_ = 0;
  std::atomic<std::uint64_t> blocked_at_{0};
  std::atomic<bool> open_{false};
};

struct StallResult {
  std::uint64_t held = 0;  // the seq whose send stalled
  std::vector<RadioRecord> radio;
  std::vector<test::SentPacket> packets;
  std::vector<CommandRecord> commands;
  PipelineReport report;
};

// Flies `script` for a while (hold_first: the very first send stalls instead), stalls one send
// until the script blocks (block_at - 1 commands queued behind it), releases it, waits for
// `writes_after` more packets, then lets the script go on, and stops.
StallResult run_stall(StallScript& script, test::RecordingLink& link, bool hold_first,
                      std::size_t writes_after) {
  Rig rig(test_config(), 100.0, kStart, kStill, hover_u(QuadParams{}));
  Pipeline::Parts parts = rig.parts();
  parts.link = &link;
  parts.policy = &script;
  StallResult out;
  {
    Pipeline p(rig.cfg, parts);
    struct Unblock {  // a failed REQUIRE must not leave the commander or the radio stuck
      StallScript& s;
      test::RecordingLink& l;
      ~Unblock() {
        s.open();
        l.release();
      }
    } unblock{script, link};
    if (hold_first) link.hold_next();
    p.start();
    if (!hold_first) {
      run_for(200 * kMs);
      link.hold_next();
    }
    REQUIRE(wait_for([&] { return link.held_seq() != 0; }));
    REQUIRE(wait_for([&] { return script.blocked_at() != 0; }));
    const std::size_t before = link.count();  // the held packet is not recorded yet
    link.release();
    const bool drained = wait_for([&] { return link.count() >= before + 1 + writes_after; });
    run_for(20 * kMs);  // a wrong implementation would write more now
    script.open();
    run_for(100 * kMs);
    p.stop();
    CHECK(drained);
    out.report = p.report();
  }
  out.held = link.held_seq();
  out.radio = rig.sink.radio;
  out.commands = rig.sink.commands;
  for (std::size_t i = 0; i < link.count(); ++i) out.packets.push_back(link.packet(i));
  return out;
}

// The radio records of commands held + 1 .. held + n, in order, and the packets after held's.
struct AfterStall {
  std::vector<const RadioRecord*> radio;
  std::vector<std::uint64_t> packet_seqs;
};
AfterStall after_stall(const StallResult& r, int n) {
  AfterStall a;
  std::size_t i = 0;
  while (i < r.radio.size() && r.radio[i].cmd.seq != r.held) ++i;
  REQUIRE(i < r.radio.size());
  CHECK(!r.radio[i].skipped);
  for (int k = 1; k <= n && i + static_cast<std::size_t>(k) < r.radio.size(); ++k)
    a.radio.push_back(&r.radio[i + static_cast<std::size_t>(k)]);
  REQUIRE(a.radio.size() == static_cast<std::size_t>(n));
  std::size_t j = 0;
  while (j < r.packets.size() && r.packets[j].seq != r.held) ++j;
  REQUIRE(j < r.packets.size());
  for (++j; j < r.packets.size(); ++j) a.packet_seqs.push_back(r.packets[j].seq);
  return a;
}

// The log and the counters agree: one radio record per decided command, in order; the skipped
// ones counted; the packets are exactly the written ones, each with its command's kind and u.
void check_accounting(const StallResult& r) {
  REQUIRE(r.radio.size() == r.commands.size());
  std::uint64_t skipped = 0;
  std::vector<std::uint64_t> written_seqs;
  for (std::size_t i = 0; i < r.radio.size(); ++i) {
    CHECK(r.radio[i].cmd.seq == r.commands[i].msg.seq);
    if (r.radio[i].skipped) {
      ++skipped;
      CHECK(r.radio[i].skipped_total == skipped);
    } else {
      written_seqs.push_back(r.radio[i].cmd.seq);
    }
  }
  CHECK(r.report.radio_skipped == skipped);
  CHECK(r.report.sends == written_seqs.size());
  REQUIRE(r.packets.size() == written_seqs.size());
  for (std::size_t i = 0; i < r.packets.size(); ++i) {
    CHECK(r.packets[i].seq == written_seqs[i]);
    const CommandMsg& m = r.commands[r.packets[i].seq - 1].msg;
    CHECK(r.packets[i].kind == m.kind);
    CHECK(same(r.packets[i].u, m.u));
  }
}

}  // namespace

TEST_CASE("after a stalled send the radio writes the newest command and skips the queued ones") {
  // Held: command b. Queued meanwhile: b+1 .. b+4 (b+2 with zero thrust, the thrust lock long
  // open). Expected: b+1, b+2, b+3 skipped (3 = 4 queued - the newest), b+4 the next packet.
  test::RecordingLink link;
  StallScript script(link, 5);
  script.zero_until = 3;  // commands 1 and 2: zero thrust, opening the lock
  script.zero_at = 2;
  const StallResult r = run_stall(script, link, false, 1);
  REQUIRE(r.held > 2);
  CHECK(script.blocked_at() == r.held + 5);
  const AfterStall a = after_stall(r, 4);
  for (int k = 0; k < 3; ++k) {
    CAPTURE(k);
    CHECK(a.radio[static_cast<size_t>(k)]->skipped);
    CHECK(!a.radio[static_cast<size_t>(k)]->encoded);
  }
  CHECK(!a.radio[3]->skipped);
  REQUIRE(!a.packet_seqs.empty());
  CHECK(a.packet_seqs[0] == r.held + 4);
  CHECK(r.report.radio_skipped >= 3);
  check_accounting(r);
}

TEST_CASE("a stop queued behind a stalled send is still sent, in order, after its setpoint") {
  // Held: b. Queued: b+1 .. b+6, b+3 a kStop. Expected: b+1 skipped; b+2 written (the setpoint
  // the stop leaves in force); b+3 the stop; b+4, b+5 skipped; b+6 written.
  test::RecordingLink link;
  StallScript script(link, 7);
  script.zero_until = 3;
  script.stop_at = 3;
  const StallResult r = run_stall(script, link, false, 3);
  CHECK(script.blocked_at() == r.held + 7);
  const AfterStall a = after_stall(r, 6);
  const bool skipped[6] = {true, false, false, true, true, false};
  for (int k = 0; k < 6; ++k) {
    CAPTURE(k);
    CHECK(a.radio[static_cast<size_t>(k)]->skipped == skipped[k]);
  }
  REQUIRE(a.packet_seqs.size() >= 3);
  CHECK(a.packet_seqs[0] == r.held + 2);
  CHECK(a.packet_seqs[1] == r.held + 3);
  CHECK(a.packet_seqs[2] == r.held + 6);
  std::size_t stops = 0;
  for (const test::SentPacket& p : r.packets) stops += p.kind == CommandKind::kStop ? 1 : 0;
  CHECK(stops == 1);
  check_accounting(r);
}

TEST_CASE("before the thrust lock is open, a queued zero-thrust setpoint is not skipped") {
  // The very first send (command 1, 0.3 N) stalls; queued: 2, 3 (zero thrust), 4. Expected: 2
  // skipped, 3 written (it opens the thrust lock), 4 written. (The same script with the lock
  // open skips the zero-thrust command: the first stall test.)
  test::RecordingLink link;
  StallScript script(link, 4);
  script.zero_at = 2;
  const StallResult r = run_stall(script, link, true, 2);
  REQUIRE(r.held == 1);
  const AfterStall a = after_stall(r, 3);
  CHECK(a.radio[0]->skipped);
  CHECK(!a.radio[1]->skipped);
  CHECK(a.radio[1]->cmd.u[kThrust] == 0.0f);
  CHECK(!a.radio[2]->skipped);
  REQUIRE(a.packet_seqs.size() >= 2);
  CHECK(a.packet_seqs[0] == 3);
  CHECK(a.packet_seqs[1] == 4);
  check_accounting(r);
}

// What a supervising policy reads (PolicyInput beyond the interim policy's): the operator's
// requests, the newest estimate, the active waypoint, the optimizer's status; and what it may ask
// for (the fallback optimizer). A spy policy flies the plan's command at its effect instant,
// records what it saw, and asks for the fallback once it has seen an injected optimizer error.
TEST_CASE(
    "the policy sees requests, estimate, waypoint and optimizer status; the fallback rules "
    "after it asks") {
  struct Spy final : CommandPolicy {
    std::uint32_t max_land = 0;
    bool stop_seen = false, estimate_seen = false, error_seen = false, asked = false;
    int waypoint = -2;
    void reset() noexcept override {}
    CommandDecision step(const flight::PolicyInput& in) noexcept override {
      max_land = std::max(max_land, in.land_requests);
      stop_seen = stop_seen || in.stop_request;
      if (in.estimate != nullptr && in.estimate->valid) estimate_seen = true;
      if (in.phase == Phase::kFlying) waypoint = in.waypoint;
      CommandDecision d;
      d.source = CommandSource::kOther;
      if (in.plan != nullptr) {
        d.u = in.plan->value.at(in.effect_ns);
        d.source = CommandSource::kPlan;
        d.used = PlanUsed::kNewest;
      }
      if (in.optimizer_status == Status::kDeviceError) error_seen = true;
      if (error_seen && !asked) {
        d.request_fallback = true;
        asked = true;
      }
      return d;
    }
  } spy;
  PipelineConfig cfg = test_config();
  // plan() fails from 0.2 s of flight for 0.1 s (injected, not made): then the spy asks.
  cfg.optimizer_error = {0.2, 0.1};
  Rig rig(cfg, 100.0, kStart, kStill, hover_u(QuadParams{}));
  test::ConstantOptimizer fallback(hover_u(QuadParams{}, 0.9f));
  Pipeline::Parts parts = rig.parts();
  parts.policy = &spy;
  parts.fallback = &fallback;
  Pipeline p(rig.cfg, parts);
  p.start();
  run_for(150 * kMs);
  p.set_phase(Phase::kFlying);
  REQUIRE(wait_for([&] { return fallback.count() > 5; }));
  p.request_land();
  run_for(50 * kMs);
  p.request_land();
  p.request_stop();
  run_for(50 * kMs);
  p.stop();
  CHECK(spy.max_land == 2);
  CHECK(spy.stop_seen);
  CHECK(spy.estimate_seen);
  CHECK(spy.waypoint == 1);  // the paper task starts at waypoint 0 and flies to 1
  CHECK(spy.error_seen);
  const PipelineReport r = p.report();
  CHECK(r.errors_injected > 0);
  CHECK(r.fallback_used);
  // The primary planned before the error window and not after the switch; the packets carry the
  // primary's thrust first and the fallback's (0.9 hover) last.
  const std::size_t primary_plans = rig.optimizer.count();
  CHECK(primary_plans > 0);
  CHECK(fallback.count() > 5);
  const float hover = hover_u(QuadParams{})[kThrust], fb = hover_u(QuadParams{}, 0.9f)[kThrust];
  bool saw_primary = false;
  for (std::size_t i = 0; i < rig.link.count(); ++i)
    saw_primary = saw_primary || rig.link.packet(i).u[kThrust] == hover;
  CHECK(saw_primary);
  CHECK(rig.link.packet(rig.link.count() - 1).u[kThrust] == fb);
}

TEST_CASE("an injected optimizer stall delays plan() calls: counted, once per period") {
  PipelineConfig cfg = test_config();
  cfg.stall = {0.1, 60.0, 0.2};  // 60 ms before the first call at or after 0.1 s, 0.3 s, ...
  Rig rig(cfg, 100.0, kStart, kStill, hover_u(QuadParams{}));
  Pipeline p(rig.cfg, rig.parts());
  p.start();
  run_for(100 * kMs);
  p.set_phase(Phase::kFlying);
  run_for(600 * kMs);  // stall instants 0.1, 0.3, 0.5 s of flight
  p.stop();
  const std::uint64_t n = p.report().stalls_injected;
  // Three instants fall inside the flight; a loaded machine may start the flight's clock late but
  // not add instants (one call absorbs every instant that passed).
  CHECK(n >= 2);
  CHECK(n <= 3);
}
