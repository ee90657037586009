// Closed-loop tests in lockstep: the controller flies one lap of the paper task; a seed reproduces
// a flight; faults (mocap dropout, a stalled optimizer) end in hover fallback, not in a crash.
#include "apps/lockstep.h"

#include <sstream>

#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "control/cpu_optimizer.h"

namespace pi2rh {
namespace {

LockstepConfig one_lap() {
  LockstepConfig c;
  c.task = load_task("configs/tasks/paper.yaml");
  c.task.laps = 1;
  c.task.max_time_s = 20.0f;
  return c;
}

OptimizerConfig small_optimizer(std::uint64_t seed) {
  OptimizerConfig o;
  o.rollouts = 256;  // a quarter of the paper's K keeps the test quick and still flies the task
  o.seed = seed;
  return o;
}

TrialResult fly(const LockstepConfig& c, std::uint64_t seed, std::string* csv = nullptr) {
  std::string err;
  auto opt = make_cpu_optimizer(small_optimizer(seed), AnalyticModel{c.model_params}, c.task, &err);
  REQUIRE(opt);
  std::ostringstream log;
  const TrialResult r = run_trial(c, *opt, 0, seed, &log, nullptr);
  if (csv) *csv = log.str();
  return r;
}

TEST_CASE("one lap of the paper task in lockstep, reproducible for a seed") {
  const LockstepConfig c = one_lap();
  std::string a_log, b_log;
  const TrialResult a = fly(c, 3, &a_log);
  const TrialResult b = fly(c, 3, &b_log);
  CHECK(a.completed);
  CHECK(a.contact == Contact::kNone);
  CHECK(a.laps_done == 1);
  CHECK(a.passes >= 2);  // legs 1->2 and 2->3 each pass between two poles
  CHECK(a.time_s < 10.0);
  CHECK(a.total_cost == b.total_cost);
  CHECK(a_log == b_log);  // the whole log, bit for bit
  CHECK(a_log.rfind("t_s,true_px", 0) == 0);
}

TEST_CASE("a mocap dropout makes the commander hover until the estimate is back") {
  LockstepConfig c = one_lap();
  c.mocap.dropout_probability = 0.02;  // bursts of 30 frames: 300 ms blind, stale after 50 ms
  c.mocap.dropout_burst_frames = 30;
  const TrialResult r = fly(c, 5);
  CHECK(r.hover_fallback_steps > 100);
  CHECK(r.contact != Contact::kObstacle);
}

TEST_CASE("a compute latency longer than the horizon leaves only hover") {
  LockstepConfig c = one_lap();
  c.task.max_time_s = 3.0f;
  c.compute_latency_ms = 1100.0;  // every plan has expired when it arrives: the optimizer "stalls"
  // The lockstep commander's fallback is open-loop hover thrust, which holds only a vehicle the
  // model describes exactly; the closed-loop hover controller belongs to the safety supervisor.
  c.truth = TruthSimConfig::ideal();
  const TrialResult r = fly(c, 7);
  CHECK(r.timed_out);
  CHECK(r.contact == Contact::kNone);
  CHECK(r.hover_fallback_steps == static_cast<long>(3.0 / 0.002));
}

TEST_CASE("mean_of_smallest") {
  CHECK(mean_of_smallest({5, 1, 3, 2}, 2) == doctest::Approx(1.5));
  CHECK(mean_of_smallest({4}, 8) == doctest::Approx(4.0));
  CHECK(mean_of_smallest({}, 8) == 0.0);
}

}  // namespace
}  // namespace pi2rh
