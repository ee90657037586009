// Closed-loop tests in lockstep: the controller flies one lap of the wide-gap paper layout
// (tests/apps/data/wide_gates.yaml); a seed reproduces a flight; faults (mocap dropout, a stalled
// optimizer) end in the supervisor's hover-hold, not in a crash; no progress ends a trial as
// trapped. The fault scenarios are in lockstep_safety_test.cc.
#include "apps/lockstep.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "control/cpu_optimizer.h"

namespace pi2rh {
namespace {

LockstepConfig one_lap() {
  LockstepConfig c;
  c.task = load_task("tests/apps/data/wide_gates.yaml");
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

TrialResult fly(const LockstepConfig& c, std::uint64_t seed, std::string* csv = nullptr,
                FlightLog* flight = nullptr) {
  std::string err;
  auto opt = make_cpu_optimizer(small_optimizer(seed), AnalyticModel{c.model_params},
                                planning_task(c), &err);
  REQUIRE(opt);
  std::ostringstream log;
  const TrialResult r = run_trial(c, *opt, 0, seed, &log, nullptr, flight);
  if (csv) *csv = log.str();
  return r;
}

// Whether segment a-b (xy) crosses segment c-d.
bool crosses(const double a[2], const double b[2], const double c[2], const double d[2]) {
  auto side = [](const double p[2], const double q[2], const double r[2]) {
    return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
  };
  return side(a, b, c) * side(a, b, d) < 0 && side(c, d, a) * side(c, d, b) < 0;
}

TEST_CASE("one lap of the wide-gap paper layout in lockstep, reproducible for a seed") {
  const LockstepConfig c = one_lap();
  std::string a_log, b_log;
  FlightLog flight;
  const TrialResult a = fly(c, 3, &a_log, &flight);
  const TrialResult b = fly(c, 3, &b_log);
  CHECK(a.completed);
  CHECK(!a.timed_out);
  CHECK(a.contact == Contact::kNone);  // no contact of any kind: pole, floor, walls, ceiling
  CHECK(a.laps_done == 1);
  CHECK(a.passes >= 2);
  CHECK(a.time_s < 10.0);
  CHECK(a.total_cost == b.total_cost);
  CHECK(a_log == b_log);  // the whole log, bit for bit
  CHECK(a_log.rfind("t_s,true_px", 0) == 0);

  // The true path, from the CSV's true_* columns at every control step (the flight log lacks the
  // last one, where the lap completes), checked against the task file's geometry by hand
  // (tests/apps/data/wide_gates.yaml): walls +-2.5 m, ceiling 2.5 m, floor 0, vehicle radius 0.05 m,
  // poles of radius 0.1 m at (0.36, -1.92), (0.36, -0.48), (1.61, 0.23); waypoints w0 (-1.6, -1.2),
  // w1 (1.6, -1.2), w2 (0, 1.6), all at 1 m.
  std::vector<std::array<double, 3>> path;
  {
    std::istringstream rows(a_log);
    std::string row;
    std::getline(rows, row);  // header
    while (std::getline(rows, row)) {
      std::istringstream f(row);
      std::string cell;
      std::array<double, 3> p{};
      std::getline(f, cell, ',');  // t_s
      for (double& v : p) {
        std::getline(f, cell, ',');
        v = std::stod(cell);
      }
      // The contact column (the last but one; the last is the commander's mode).
      const std::string head = row.substr(0, row.rfind(','));
      CHECK(head.substr(head.rfind(',') + 1) == "none");
      path.push_back(p);
    }
  }
  REQUIRE(path.size() > 100);
  const double pole[3][2] = {{0.36, -1.92}, {0.36, -0.48}, {1.61, 0.23}};
  const double wp[3][3] = {{-1.6, -1.2, 1.0}, {1.6, -1.2, 1.0}, {0.0, 1.6, 1.0}};
  double clearance = 1e9;  // closest approach of the vehicle's surface to a pole's
  for (const auto& x : path) {
    CHECK(x[2] > 0.05);
    CHECK(x[2] < 2.5);
    CHECK(std::abs(x[0]) < 2.5);
    CHECK(std::abs(x[1]) < 2.5);
    for (const auto& p : pole)
      clearance = std::min(clearance, std::hypot(x[0] - p[0], x[1] - p[1]) - 0.15);
  }
  MESSAGE("closest pole clearance " << clearance << " m");
  CHECK(clearance > 0.0);

  // The waypoints are reached in order w1, w2, w0: the goal switches when the estimate is within
  // the 0.25 m switch radius, and the estimate is within ~1 mm of the truth (estimator tests), so
  // the truth comes within 0.26 m of each, in that order; the last row is the lap's end.
  std::size_t i = 0;
  for (const int w : {1, 2, 0}) {
    CAPTURE(w);
    while (i < path.size() &&
           std::hypot(path[i][0] - wp[w][0], path[i][1] - wp[w][1], path[i][2] - wp[w][2]) > 0.26) {
      ++i;
    }
    CHECK(i < path.size());
  }
  // The truth is within 0.26 m of w0 in the last row, or already one row (20 ms) before, when the
  // estimate was still outside the 0.25 m switch radius.
  CHECK(i + 2 >= path.size());
  CHECK(std::abs(0.02 * static_cast<double>(path.size() - 1) - a.time_s) < 1e-9);

  // The task threads the two gaps: leg w0 -> w1 crosses the segment between poles 0 and 1, leg
  // w1 -> w2 the segment between poles 1 and 2.
  bool gap01 = false, gap12 = false;
  for (std::size_t k = 0; k + 1 < path.size(); ++k) {
    gap01 = gap01 || crosses(path[k].data(), path[k + 1].data(), pole[0], pole[1]);
    gap12 = gap12 || crosses(path[k].data(), path[k + 1].data(), pole[1], pole[2]);
  }
  CHECK(gap01);
  CHECK(gap12);

  // The flight log holds the same true states at the same control steps.
  REQUIRE(flight.x.size() == path.size());
  for (std::size_t k = 0; k < flight.x.size(); ++k) {
    for (int ax = 0; ax < 3; ++ax) CHECK(std::abs(flight.x[k][ax] - path[k][ax]) < 1e-4);
  }

  // The commander holds at the start until its hand-back count of on-time plans has arrived: the
  // estimate is valid from the control step after min_frames frames have arrived (the 10th frame
  // is measured at 90 ms and arrives 6 ms later, so the step at 100 ms); plans are made at 100,
  // 120 and 140 ms, and the third takes effect compute_latency_ms later, at the first 2 ms runner
  // step at or after 145 ms. Hover before it: the steps at 0, 2, ..., 144 ms.
  const double arrived_ms =
      (c.estimator.min_frames - 1) * 1000.0 / c.mocap.rate_hz + c.mocap.latency_ms;  // 96
  const double first_valid_ms =
      c.control_period_ms * std::ceil(arrived_ms / c.control_period_ms);  // 100
  const double third_ms = first_valid_ms + (c.safety.handback_plans - 1) * c.control_period_ms;
  const double live_ms =
      c.sim_step_ms * std::ceil((third_ms + c.compute_latency_ms) / c.sim_step_ms);  // 146
  CHECK(a.hover_fallback_steps == std::lround(live_ms / c.sim_step_ms));
  // And no other switch: start, then the optimizer for the whole lap.
  CHECK(a.switches[static_cast<size_t>(Cause::kStart)] == 1);
  CHECK(a.switches[static_cast<size_t>(Cause::kRecovered)] == 1);
  CHECK(a.hover_engagements == 0);
  CHECK(a.plans_rejected == 0);
  CHECK(a.max_outside_fence_m == 0.0);
}

TEST_CASE("a mocap dropout makes the commander hover until the estimate is back") {
  // A blind spell shorter than the stale hold (0.5 s) is held blind in angle mode and handed back
  // to the optimizer once the estimate and three plans are back. Seeds 5 and 8 (8's first burst
  // comes 1.2 s in, which made the old open-loop fallback leave the arena) complete the lap.
  LockstepConfig c = one_lap();
  c.mocap.dropout_probability = 0.002;  // bursts of 30 frames: 300 ms blind, stale after 50 ms
  c.mocap.dropout_burst_frames = 30;
  for (std::uint64_t seed : {5, 8}) {
    CAPTURE(seed);
    const TrialResult r = fly(c, seed);
    CHECK(r.completed);
    CHECK(r.contact == Contact::kNone);
    // Start-up hold (73 steps, see the one-lap test) plus at least one burst: from 50 ms after
    // the last frame (stale) until the restarted filter has its 10 frames again, 300 - 50 + 96 ms,
    // i.e. ~173 runner steps of 2 ms; 150 allows for where the burst falls in the 20 ms period.
    CHECK(r.hover_fallback_steps >= 73 + 150);
    CHECK(r.switches[static_cast<size_t>(Cause::kMocapStale)] >= 1);
    CHECK(r.switches[static_cast<size_t>(Cause::kMocapLost)] == 0);  // no landing
  }
}

TEST_CASE("a compute latency longer than the horizon leaves only hover") {
  LockstepConfig c = one_lap();
  c.task.max_time_s = 3.0f;
  c.compute_latency_ms = 1100.0;  // every plan is late when it arrives: never flown
  // The supervisor's closed-loop hover holds the realistic vehicle (the old open-loop fallback
  // held only the ideal one); 3 s is inside the 5 s hold timeout, so it never lands.
  const TrialResult r = fly(c, 7);
  CHECK(r.timed_out);
  CHECK(r.contact == Contact::kNone);
  CHECK(r.final_mode == Mode::kHoverHold);
  CHECK(r.hover_fallback_steps == static_cast<long>(3.0 / 0.002));
  // The optimizer is busy 1.1 s per call: calls at 100, 1200 and 2300 ms, arriving at 1200, 2300
  // and (after the 3 s trial) 3400 ms: two plans seen, both late.
  CHECK(r.plans == 3);
  CHECK(r.plans_late == 2);
  CHECK(r.hover_engagements == 0);
}

TEST_CASE("a vehicle that makes no progress ends the trial as trapped, exactly trap_time_s in") {
  LockstepConfig c = one_lap();
  c.task.max_time_s = 30.0f;
  c.compute_latency_ms = 1100.0;  // only hover (as above): no progress towards waypoint 1
  c.truth = TruthSimConfig::ideal();
  c.safety.trap_time_s = 2.0;
  const TrialResult r = fly(c, 7);
  CHECK(r.trapped);
  CHECK_FALSE(r.completed);
  CHECK_FALSE(r.timed_out);
  CHECK(r.contact == Contact::kNone);
  // The commander's watch starts at its first step with a usable estimate: min_frames (10) mocap
  // frames at 100 Hz, the 10th captured at 90 ms and arriving 6 ms later (mocap latency), at
  // 96 ms, on the 2 ms simulation grid. It fires, and the trial ends, at the first commander step
  // (every sim step) 2 s after that.
  REQUIRE(c.estimator.min_frames == 10);
  REQUIRE(c.mocap.rate_hz == 100.0);
  REQUIRE(c.mocap.latency_ms == 6.0);
  CHECK(r.time_s == doctest::Approx(2.096).epsilon(1e-12));
  const auto trapped_events = std::count_if(r.events.begin(), r.events.end(), [](const auto& e) {
    return e.kind == EventKind::kTrapped;
  });
  CHECK(trapped_events == 1);
  CHECK(r.events.back().kind == EventKind::kTrapped);
  CHECK(ns_to_s(r.events.back().t_ns) == doctest::Approx(r.time_s).epsilon(1e-12));
}

TEST_CASE("a flight that keeps making progress is never trapped") {
  LockstepConfig c = one_lap();
  c.safety.trap_time_s = 3.0;  // a leg takes ~1.5 s, the start-up hover well under 1 s
  const TrialResult r = fly(c, 3);
  CHECK(r.completed);
  CHECK_FALSE(r.trapped);
}

TEST_CASE("mean_of_smallest") {
  CHECK(mean_of_smallest({5, 1, 3, 2}, 2) == doctest::Approx(1.5));
  CHECK(mean_of_smallest({4}, 8) == doctest::Approx(4.0));
  CHECK(mean_of_smallest({}, 8) == 0.0);
}

}  // namespace
}  // namespace pi2rh
