// The safety issue's "must show" items in lockstep, on the realistic truth simulator and the
// wide-gap paper layout: periodic optimizer stalls, a 3 s mocap dropout, link loss with the
// firmware's watchdogs, a waypoint outside the geofence, a gust out of it, an optimizer error with
// the fallback backend, and land requests. Expected times are derived in the comments from the
// configs (2 ms runner steps, 20 ms control period, 5 ms compute latency, 10 ms plan deadline,
// 100 Hz mocap with 6 ms latency).
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "apps/lockstep.h"
#include "control/cpu_optimizer.h"

namespace pi2rh {
namespace {

constexpr double kStepS = 0.002;

// The wide-gap layout of the paper task (tests/apps/data/wide_gates.yaml), as the other lockstep
// tests fly it: the re-laid configs/tasks/paper.yaml traps these quick paper-settings optimizers.
LockstepConfig paper(int laps, float max_time_s) {
  LockstepConfig c;
  c.task = load_task("tests/apps/data/wide_gates.yaml");
  c.task.laps = laps;
  c.task.max_time_s = max_time_s;
  return c;
}

std::unique_ptr<Optimizer> optimizer(const LockstepConfig& c, std::uint64_t seed) {
  OptimizerConfig o;
  o.rollouts = 256;  // a quarter of the paper's K: quick, and it flies the task
  o.seed = seed;
  std::string err;
  auto opt = make_cpu_optimizer(o, AnalyticModel{c.model_params}, planning_task(c), &err);
  REQUIRE(opt);
  return opt;
}

struct Flight {
  TrialResult r;
  std::string csv;
  std::string events;
};

Flight fly(const LockstepConfig& c, std::uint64_t seed, bool with_fallback = false) {
  auto opt = optimizer(c, seed);
  auto fb = with_fallback ? optimizer(c, seed + 1000) : nullptr;
  std::ostringstream csv, ev;
  Flight f;
  f.r = run_trial(c, *opt, 0, seed, &csv, nullptr, nullptr, fb.get(), &ev);
  f.csv = csv.str();
  f.events = ev.str();
  return f;
}

// The transitions of a flight, in order.
std::vector<CommanderEvent> switches(const TrialResult& r) {
  std::vector<CommanderEvent> s;
  for (const CommanderEvent& e : r.events)
    if (e.kind == EventKind::kTransition) s.push_back(e);
  return s;
}

long n(const TrialResult& r, Cause c) { return r.switches[static_cast<size_t>(c)]; }

struct Row {
  double t = 0, x = 0, y = 0, z = 0;
  std::string mode;
};

// (t, true position, mode) of each CSV row (columns by name, as the plot script reads them).
std::vector<Row> rows(const std::string& csv) {
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> hdr;
  {
    std::stringstream hs(line);
    for (std::string h; std::getline(hs, h, ',');) hdr.push_back(h);
  }
  auto col = [&](const std::string& name) {
    for (size_t i = 0; i < hdr.size(); ++i)
      if (hdr[i] == name) return i;
    FAIL("no column " << name);
    return size_t{0};
  };
  const size_t ct = col("t_s"), cx = col("true_px"), cy = col("true_py"), cz = col("true_pz"),
               cm = col("mode");
  std::vector<Row> out;
  while (std::getline(in, line)) {
    std::vector<std::string> v;
    std::stringstream ls(line);
    for (std::string x; std::getline(ls, x, ',');) v.push_back(x);
    REQUIRE(v.size() == hdr.size());
    out.push_back({std::stod(v[ct]), std::stod(v[cx]), std::stod(v[cy]), std::stod(v[cz]), v[cm]});
  }
  return out;
}

TEST_CASE("periodic 100 ms stalls: hover in the same cycle every time, then the optimizer") {
  LockstepConfig c = paper(4, 60.0f);
  c.faults.stall = {1.0, 100.0, 2.0};  // from 1 s, every 2 s, 100 ms
  const Flight f = fly(c, 3);
  const TrialResult& r = f.r;
  CHECK(r.completed);
  CHECK(r.contact == Contact::kNone);
  // A stall delays the first plan() call at or after each stall time: the control steps at
  // 1.00, 3.00, 5.00 ... s (multiples of 20 ms), every one of them before the task ends.
  const long expected = static_cast<long>(std::floor((r.time_s - 1.0) / 2.0)) + 1;
  REQUIRE(r.stalls == expected);
  for (long k = 0; k < r.stalls; ++k)
    CHECK(r.stall_call_s[static_cast<size_t>(k)] == doctest::Approx(1.0 + 2.0 * k));
  // Engagements = stalls: each stall gives exactly one switch to hover with cause deadline, and
  // nothing else engages hover on this flight.
  CHECK(n(r, Cause::kDeadline) == r.stalls);
  CHECK(r.hover_engagements == r.stalls);
  CHECK(n(r, Cause::kRecovered) == r.stalls + 1);  // + the hand-over after the start
  // Each one: the previous plan (measured at t - 20 ms) is on time while its age is at most the
  // period plus the deadline, 30 ms, i.e. up to t + 10 ms; the first 2 ms step past that is
  // t + 12 ms, inside the stalled plan's own 20 ms cycle. The stalled call ends at t + 105 ms (its
  // late plan is never flown); the calls at t + 120, 140, 160 ms arrive 5 ms later, and the third
  // on-time plan hands back at the first step at or after t + 165 ms: t + 166 ms.
  REQUIRE(r.holds.size() == static_cast<size_t>(r.stalls) + 1);  // + the start hold
  double worst = 0.0;
  for (long k = 0; k < r.stalls; ++k) {
    CAPTURE(k);
    const HoldRecord& h = r.holds[static_cast<size_t>(k) + 1];
    const double t = r.stall_call_s[static_cast<size_t>(k)];
    CHECK(h.cause == Cause::kDeadline);
    CHECK(h.t_start_s == doctest::Approx(t + 0.012).epsilon(1e-9));
    CHECK(h.t_start_s - t < 0.020);  // the same cycle
    CHECK(h.next == Mode::kFlying);
    CHECK(h.t_end_s == doctest::Approx(t + 0.166).epsilon(1e-9));
    // The vehicle stays within 0.1 m of the hold reference (the braking path from where it was,
    // at the speed it had, to its stop point) for the whole hold.
    CHECK(h.max_deviation_m < 0.1);
    worst = std::max(worst, h.max_deviation_m);
  }
  // The late plans were seen and refused: one per stall.
  CHECK(r.plans_late == r.stalls);
  MESSAGE(r.stalls << " stalls, " << r.hover_engagements << " engagements, worst deviation "
                   << worst << " m");
}

TEST_CASE("a 3 s mocap dropout: blind hold, then a landing, all in the log") {
  // Blind for 3 s the vehicle drifts on its onboard attitude (the truth's rate disturbance and
  // attitude bias): over seeds 1-12 of this test's seeding 10 touch down gently and 2 touch the
  // floor faster than 1 m/s (README). The sequence is the same every time; seed 3 lands.
  LockstepConfig c = paper(4, 60.0f);
  c.mocap.faults.dropout = {5.0, 3.0};
  const Flight f = fly(c, 3);
  const TrialResult& r = f.r;
  CHECK(r.landed);
  CHECK(r.contact == Contact::kNone);  // a touchdown, not a crash
  CHECK(r.touchdown_speed_m_s < c.touchdown_max_speed_m_s);
  const std::vector<CommanderEvent> s = switches(r);
  REQUIRE(s.size() == 5);
  CHECK(s[1].to == Mode::kFlying);
  // The last frame before the dropout is the one captured at 4.99 s; the estimate is valid while
  // it is at most stale_timeout_ms (50 ms) old, i.e. up to 5.040 s: blind from the step at 5.042.
  CHECK(s[2].from == Mode::kFlying);
  CHECK(s[2].to == Mode::kHoverHold);
  CHECK(s[2].cause == Cause::kMocapStale);
  CHECK(s[2].t_ns == s_to_ns(5.042));
  // Landing once the last good estimate (5.040 s) is more than mocap_stale_hold_s (0.5 s) old.
  CHECK(s[3].to == Mode::kLanding);
  CHECK(s[3].cause == Cause::kMocapLost);
  CHECK(s[3].t_ns == s_to_ns(5.542));
  CHECK(s[4].to == Mode::kLanded);
  CHECK(s[4].cause == Cause::kTouchdown);
  CHECK(r.blind_steps > 0);
  // The event log says the same, and the CSV's mode column runs flying, hover_hold, landing,
  // landed without going back.
  CHECK(f.events.find("5.042,transition,flying,hover_hold,mocap_stale") != std::string::npos);
  CHECK(f.events.find("5.542,transition,hover_hold,landing,mocap_lost") != std::string::npos);
  CHECK(f.events.find("transition,landing,landed,touchdown") != std::string::npos);
  const std::vector<Row> rs = rows(f.csv);
  const char* order[] = {"hover_hold", "flying", "hover_hold", "landing", "landed"};
  size_t stage = 0;
  for (const Row& row : rs) {
    if (row.mode == order[stage]) continue;
    REQUIRE(stage + 1 < 5);
    CHECK(row.mode == order[stage + 1]);
    ++stage;
  }
  CHECK(stage >= 3);  // the last row may come before the motors-off step is logged
  MESSAGE("touchdown at " << r.touchdown_speed_m_s << " m/s after " << r.time_s << " s");
}

TEST_CASE("link loss: reported by the station; the vehicle levels out, then locks") {
  // A vehicle that holds: every plan arrives late (1.1 s of compute), so the commander keeps its
  // hover-hold and the only setpoints are its small hover corrections.
  LockstepConfig c = paper(1, 6.0f);
  c.compute_latency_ms = 1100.0;
  SUBCASE("3 s: level-out after 500 ms, lock after 2 s, the vehicle falls") {
    c.faults.link_loss = {1.0, 3.0};
    const TrialResult r = fly(c, 2).r;
    // The last setpoint acknowledged is the one sent at 0.998 s; the station reports the loss
    // when the ack is more than link_timeout_ms (100 ms) old: at 1.100 s.
    int lost = 0;
    for (const CommanderEvent& e : r.events) {
      if (e.kind != EventKind::kLinkLost) continue;
      ++lost;
      CHECK(e.t_ns == s_to_ns(1.100));
    }
    CHECK(lost == 1);
    CHECK(r.link_losses == 1);
    // The firmware: level-out when its setpoint is older than 500 ms (first at 1.500 s, age
    // 0.502 s), motors off and locked when older than 2000 ms (3.000 s).
    CHECK(r.level_outs == 1);
    CHECK(r.level_out_at_s == doctest::Approx(1.500));
    CHECK(r.vehicle_locked);
    CHECK(r.locked_at_s == doctest::Approx(3.000));
    // Locked, it falls from ~1 m and hits the floor: the trial ends there.
    CHECK(r.contact == Contact::kFloor);
    CHECK(r.time_s > 3.0);
    CHECK(r.time_s < 3.6);  // 1 m of free fall takes 0.45 s
    // The station never acted on the loss: still holding.
    CHECK(r.final_mode == Mode::kHoverHold);
  }
  SUBCASE("0.8 s: level-out, the link comes back, the hold goes on") {
    c.faults.link_loss = {1.0, 0.8};
    const TrialResult r = fly(c, 2).r;
    CHECK(r.level_outs == 1);
    CHECK(!r.vehicle_locked);
    CHECK(r.contact == Contact::kNone);
    CHECK(r.timed_out);
    int restored = 0;
    for (const CommanderEvent& e : r.events) {
      if (e.kind != EventKind::kLinkRestored) continue;
      ++restored;
      // The setpoint sent at 1.800 s is the first acknowledged again; the commander, which runs
      // before each send, sees that ack in the next step.
      CHECK(e.t_ns == s_to_ns(1.802));
    }
    CHECK(restored == 1);
  }
}

TEST_CASE("a waypoint outside the fence: the vehicle never leaves the fence") {
  LockstepConfig c;
  c.task.arena = Arena{};  // walls at +-2.5, ceiling 2.5: the fence is +-2.0, z in [0.2, 2.0]
  c.task.n_waypoints = 2;
  const float wps[2][3] = {{-1.0f, 0.0f, 1.0f}, {2.3f, 0.5f, 1.0f}};  // 0.3 m beyond the fence
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) c.task.waypoints_m[i][j] = wps[i][j];
  c.task.laps = 1;
  c.task.max_time_s = 10.0f;
  c.safety.trap_time_s = 3.0;  // held at the fence, it makes no progress: trapped, well before 10 s
  REQUIRE(c.task.validate().empty());
  for (std::uint64_t seed : {1, 2, 3}) {
    CAPTURE(seed);
    const Flight f = fly(c, seed);
    const TrialResult& r = f.r;
    CHECK(!r.completed);
    CHECK(r.contact == Contact::kNone);
    CHECK(r.max_outside_fence_m == 0.0);
    // Checked again from the log: every row flown or held lies inside the fence box.
    for (const Row& row : rows(f.csv)) {
      if (row.mode != "flying" && row.mode != "hover_hold") continue;
      CHECK(std::abs(row.x) <= 2.0);
      CHECK(std::abs(row.y) <= 2.0);
      CHECK(row.z >= 0.2);
      CHECK(row.z <= 2.0);
    }
    CHECK(r.plans_rejected > 0);
    CHECK(n(r, Cause::kGeofencePlan) >= 1);
    CHECK(r.trapped);  // it never gets closer than the fence lets it
    CHECK(!r.timed_out);
  }
}

TEST_CASE("a gust out of the fence is recovered by hover-hold") {
  LockstepConfig c;
  c.task.arena = Arena{};
  c.task.n_waypoints = 2;
  // Two waypoints 0.5 m inside the +y fence (2.0): the vehicle flies along it.
  const float wps[2][3] = {{-1.0f, 1.5f, 1.0f}, {1.0f, 1.5f, 1.0f}};
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) c.task.waypoints_m[i][j] = wps[i][j];
  c.task.laps = 2;
  c.task.max_time_s = 20.0f;
  // 0.25 N towards +y for 0.3 s: 2.6 m/s of push on 29 g.
  c.truth.gust = {1.0, 0.3, {0.0, 0.25, 0.0}};
  const Flight f = fly(c, 1);
  const TrialResult& r = f.r;
  CHECK(r.completed);
  CHECK(r.contact == Contact::kNone);
  // Pushed out, but not as far as far_outside_m (0.3 m), which would have landed it.
  CHECK(r.max_outside_fence_m > 0.05);
  CHECK(r.max_outside_fence_m < c.safety.fence.far_outside_m);
  // Whenever it was outside, the hover-hold had it; the hold ended with the optimizer flying again.
  bool was_out = false;
  for (const Row& row : rows(f.csv)) {
    if (row.y > 2.0) {
      was_out = true;
      CHECK(row.mode == "hover_hold");
    }
  }
  CHECK(was_out);
  REQUIRE(r.holds.size() >= 2);
  const HoldRecord& h = r.holds[1];
  CHECK((h.cause == Cause::kGeofencePlan || h.cause == Cause::kGeofenceState));
  CHECK(h.t_start_s >= 1.0);
  CHECK(h.next == Mode::kFlying);
  MESSAGE("pushed " << r.max_outside_fence_m << " m out; held " << h.t_start_s << " .. "
                    << h.t_end_s << " s");
}

TEST_CASE("an optimizer error: hover at once, then the fallback backend flies") {
  LockstepConfig c = paper(1, 20.0f);
  c.faults.optimizer_error = {2.0, 100.0};  // the primary fails from 2 s on
  const TrialResult r = fly(c, 4, true).r;
  CHECK(r.completed);
  CHECK(r.fallback_used);
  CHECK(r.contact == Contact::kNone);
  CHECK(n(r, Cause::kOptimizerError) == 1);
  // The error is in the plan() call of the control step at 2.000 s, and the commander switches in
  // the same runner step. The fallback starts cold (its warm start is hover); its first plans, from
  // 2.020 s on, pass the geofence check over its 0.7 s horizon (none is refused on this flight), so
  // the three on-time accepted plans are those of 2.020, 2.040 and 2.060 s, and the hand-back
  // comes when the last takes effect, 5 ms later, on the 2 ms runner grid: at 2.066 s.
  const std::vector<CommanderEvent> s = switches(r);
  REQUIRE(s.size() >= 4);
  CHECK(s[2].cause == Cause::kOptimizerError);
  CHECK(s[2].t_ns == s_to_ns(2.000));
  CHECK(r.plans_rejected == 0);
  CHECK(s[3].cause == Cause::kRecovered);
  CHECK(s[3].t_ns == s_to_ns(2.066));
  int requests = 0;
  for (const CommanderEvent& e : r.events) requests += e.kind == EventKind::kFallbackRequested;
  CHECK(requests == 1);
}

TEST_CASE("a land request lands; a second stops the motors") {
  LockstepConfig c = paper(4, 60.0f);
  c.faults.land_request_s[0] = 3.0;
  const TrialResult one = fly(c, 5).r;
  CHECK(one.landed);
  CHECK(one.contact == Contact::kNone);
  const std::vector<CommanderEvent> s = switches(one);
  REQUIRE(s.size() == 4);
  CHECK(s[2].cause == Cause::kLandRequest);
  CHECK(s[2].t_ns == s_to_ns(3.0));
  CHECK(s[3].cause == Cause::kTouchdown);
  c.faults.land_request_s[1] = 3.5;
  const TrialResult two = fly(c, 5).r;
  CHECK(two.final_mode == Mode::kStopped);
  const std::vector<CommanderEvent> s2 = switches(two);
  REQUIRE(s2.size() == 4);
  CHECK(s2[3].cause == Cause::kStopRequest);
  CHECK(s2[3].t_ns == s_to_ns(3.5));
  CHECK(!two.landed);  // motors off half a second into the descent: it falls
}

TEST_CASE("frozen and garbage mocap: hold on a frozen tracker, land on a diverged estimator") {
  LockstepConfig c = paper(4, 60.0f);
  c.mocap.faults.freeze = {4.0, 1.0};
  const TrialResult fr = fly(c, 6).r;
  // freeze_frames (3) repeats of the frame captured at 3.99 s: those captured at 4.00, 4.01 and
  // 4.02 s, the third arriving at 4.026 s: blind from that step.
  std::vector<CommanderEvent> s = switches(fr);
  REQUIRE(s.size() >= 3);
  CHECK(s[2].cause == Cause::kMocapStale);
  CHECK(s[2].t_ns == s_to_ns(4.026));
  c = paper(4, 60.0f);
  c.mocap.faults.noise = {4.0, 1.0};
  c.mocap.faults.noise_position_m = 0.03;
  const TrialResult dv = fly(c, 6).r;
  // Five frames over the NIS gate: those captured at 4.00 .. 4.04 s (every one of them, at a 3 cm
  // std against a filter that expects 0.5 mm), the fifth arriving at 4.046 s. (The noisy
  // estimate may have had a plan refused by the geofence before that: a hold, then the landing.)
  const std::vector<CommanderEvent> dv_switches = switches(dv);  // land points into it
  const CommanderEvent* land = nullptr;
  for (const CommanderEvent& e : dv_switches) {
    if (e.to == Mode::kLanding && land == nullptr) land = &e;
  }
  REQUIRE(land != nullptr);
  CHECK(land->cause == Cause::kEstimatorDiverged);
  CHECK(land->t_ns == s_to_ns(4.046));
  CHECK(dv.landed);
}

}  // namespace
}  // namespace pi2rh
