// A test bench for the commander (safety/commander.h): steps it every 2 ms (the lockstep runner's
// step) with an estimate and plans the test sets, and keeps every event. Plans are level hover
// plans (a predicted path that stays where the vehicle is) with a distinctive roll rate, so a
// setpoint taken from a plan is told apart from the hover controller's.
#pragma once

#include <vector>

#include <doctest/doctest.h>

#include "safety/commander.h"

namespace pi2rh::test {

inline constexpr TimeNs kStep = 2 * kNsPerMs;
inline constexpr float kPlanRollRate = 0.01f;  // rad/s: 0.01 rad of tilt over a 1 s plan

struct Bench {
  QuadParams params;
  CommanderConfig cfg;
  Commander c;
  CommanderInput in;
  CommanderOutput out;
  Stamped<Plan> plan;
  std::vector<CommanderEvent> events;
  TimeNs t = 0;

  explicit Bench(const CommanderConfig& config = {}, bool airborne = true, double z = 1.0)
      : cfg(config) {
    events.reserve(4096);  // the allocation test counts every allocation of the process
    REQUIRE(c.configure(cfg, params, Arena{}) == Status::kOk);
    State x0;
    x0[kPz] = z;
    in.estimate = x0;
    in.estimate_valid = true;
    c.reset(0, airborne ? Commander::Start::kAirborne : Commander::Start::kOnGround, &x0);
  }

  // One commander step at t, then t advances by one runner step.
  void step() {
    in.now_ns = t;
    c.step(in, &out);
    for (int i = 0; i < out.n_events; ++i) events.push_back(out.events[static_cast<size_t>(i)]);
    t += kStep;
  }
  void run_for(TimeNs d) {
    const TimeNs end = t + d;
    while (t < end) step();
  }

  // A new plan measured and produced now, on time.
  void new_plan(float roll_rate = kPlanRollRate) {
    plan.value.t0_ns = t;
    plan.value.dt_ns = 20 * kNsPerMs;
    plan.value.steps = 50;
    for (int i = 0; i < 50; ++i) {
      plan.value.u[i] = Control{};
      plan.value.u[i][kCmdP] = roll_rate;
      plan.value.u[i][kThrust] = params.hover_thrust_n();
    }
    plan.measured_ns = t;
    plan.produced_ns = t;
    in.plan = &plan;
    in.plan_on_time = true;
  }

  // Plans every 20 ms (10 steps) until the commander flies them; false if it never does.
  bool fly() {
    for (int k = 0; k < 500; ++k) {
      if (k % 10 == 0) new_plan();
      step();
      if (out.mode == Mode::kFlying) return true;
    }
    return false;
  }

  // The last mode switch.
  const CommanderEvent* last_switch() const {
    for (auto it = events.rbegin(); it != events.rend(); ++it) {
      if (it->kind == EventKind::kTransition) return &*it;
    }
    return nullptr;
  }
  int count(EventKind k) const {
    int n = 0;
    for (const CommanderEvent& e : events) n += e.kind == k ? 1 : 0;
    return n;
  }
};

}  // namespace pi2rh::test
