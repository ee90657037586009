#include "rt/deadline.h"

#include <vector>

#include <doctest/doctest.h>

using pi2rh::Status;
using pi2rh::TimeNs;
using pi2rh::rt::DeadlineMonitor;
using pi2rh::rt::PlanBudget;
using pi2rh::rt::PlanDeadline;
using pi2rh::rt::PlanStamp;
using pi2rh::rt::PlanTimeliness;
using pi2rh::rt::StageBudget;

TEST_CASE("DeadlineMonitor: configure rejects bad stage lists") {
  DeadlineMonitor m;
  const std::vector<StageBudget> ok{{"estimate", 1000}, {"plan", 20000}};
  CHECK(m.configure(ok) == Status::kOk);
  CHECK(m.stages() == 2);
  const std::vector<StageBudget> zero{{"estimate", 0}};
  CHECK(m.configure(zero) == Status::kInvalidArgument);
  const std::vector<StageBudget> dup{{"plan", 1}, {"plan", 2}};
  CHECK(m.configure(dup) == Status::kInvalidArgument);
  const std::vector<StageBudget> unnamed{{"", 1}};
  CHECK(m.configure(unnamed) == Status::kInvalidArgument);
  const std::vector<StageBudget> long_name{{"a-stage-name-longer-than-31-chars", 1}};
  CHECK(m.configure(long_name) == Status::kInvalidArgument);
  std::vector<StageBudget> many(DeadlineMonitor::kMaxStages + 1, StageBudget{"x", 1});
  CHECK(m.configure(many) == Status::kInvalidArgument);
}

TEST_CASE("DeadlineMonitor: misses counted per stage, budget inclusive") {
  DeadlineMonitor m;
  const std::vector<StageBudget> stages{{"estimate", 100}, {"plan", 1000}};
  REQUIRE(m.configure(stages) == Status::kOk);
  CHECK(m.record(0, 0, 100));         // exactly on budget: on time
  CHECK_FALSE(m.record(0, 10, 111));  // 101 > 100: miss
  CHECK(m.record(1, 0, 999));
  CHECK_FALSE(m.record(1, 0, 5000));
  CHECK_FALSE(m.record(1, 0, 1001));
  CHECK_FALSE(m.record(2, 0, 1));  // unknown stage: ignored
  const auto e = m.counts(0);
  CHECK(e.name == "estimate");
  CHECK(e.budget_ns == 100);
  CHECK(e.completions == 2);
  CHECK(e.misses == 1);
  CHECK(e.worst_ns == 101);
  const auto p = m.counts(1);
  CHECK(p.name == "plan");
  CHECK(p.completions == 3);
  CHECK(p.misses == 2);
  CHECK(p.worst_ns == 5000);
  CHECK(m.counts(5).completions == 0);
}

TEST_CASE("plan_timeliness: each outcome and its boundary") {
  const PlanBudget b{30, 50};
  CHECK(pi2rh::rt::plan_timeliness(nullptr, b, 0) == PlanTimeliness::kNoPlan);
  const PlanStamp p{100, 120};
  CHECK(pi2rh::rt::plan_timeliness(&p, b, 120) == PlanTimeliness::kOnTime);
  CHECK(pi2rh::rt::plan_timeliness(&p, b, 150) == PlanTimeliness::kOnTime);  // age 50 = max
  CHECK(pi2rh::rt::plan_timeliness(&p, b, 151) == PlanTimeliness::kStale);
  CHECK(pi2rh::rt::plan_timeliness(&p, b, 119) == PlanTimeliness::kBadStamp);  // before produced
  const PlanStamp on_budget{100, 130};
  CHECK(pi2rh::rt::plan_timeliness(&on_budget, b, 130) == PlanTimeliness::kOnTime);
  const PlanStamp late{100, 131};
  CHECK(pi2rh::rt::plan_timeliness(&late, b, 131) == PlanTimeliness::kLate);
  const PlanStamp backwards{100, 90};
  CHECK(pi2rh::rt::plan_timeliness(&backwards, b, 200) == PlanTimeliness::kBadStamp);
}

TEST_CASE("validate(PlanBudget)") {
  CHECK(pi2rh::rt::validate(PlanBudget{30, 50}).empty());
  CHECK(pi2rh::rt::validate(PlanBudget{30, 30}).empty());
  CHECK_FALSE(pi2rh::rt::validate(PlanBudget{0, 50}).empty());
  CHECK_FALSE(pi2rh::rt::validate(PlanBudget{30, 29}).empty());
}

// A commander's view over time, transition by transition (compute budget 30, max age 50).
TEST_CASE("PlanDeadline: transitions and counters") {
  PlanDeadline d(PlanBudget{30, 50});
  CHECK(d.check(0) == PlanTimeliness::kNoPlan);
  CHECK_FALSE(d.on_time(0));
  CHECK(d.lapses() == 0);  // never on time yet: nothing lapsed

  d.on_plan(PlanStamp{100, 120});  // plan A, 20 to compute
  CHECK(d.plans() == 1);
  CHECK(d.late_plans() == 0);
  CHECK(d.check(120) == PlanTimeliness::kOnTime);
  CHECK(d.check(150) == PlanTimeliness::kOnTime);  // age 50, the limit
  CHECK(d.lapses() == 0);
  CHECK(d.check(151) == PlanTimeliness::kStale);  // A too old: first lapse
  CHECK(d.lapses() == 1);
  CHECK(d.check(160) == PlanTimeliness::kStale);  // still off time: the same lapse
  CHECK(d.lapses() == 1);

  d.on_plan(PlanStamp{140, 175});  // plan B took 35 > 30: born late, counted once
  CHECK(d.late_plans() == 1);
  CHECK(d.check(176) == PlanTimeliness::kLate);
  CHECK(d.lapses() == 1);  // it was already off time

  d.on_plan(PlanStamp{170, 190});  // plan C on time again
  CHECK(d.check(190) == PlanTimeliness::kOnTime);
  CHECK(d.on_time(220));        // age 50
  CHECK_FALSE(d.on_time(221));  // on_time() does not count ...
  CHECK(d.lapses() == 1);
  CHECK(d.check(221) == PlanTimeliness::kStale);  // ... check() does
  CHECK(d.lapses() == 2);

  d.on_plan(PlanStamp{230, 240});
  CHECK(d.check(240) == PlanTimeliness::kOnTime);
  d.on_plan(PlanStamp{250, 245});  // produced before measured: bad stamps
  CHECK(d.late_plans() == 2);
  CHECK(d.check(260) == PlanTimeliness::kBadStamp);
  CHECK(d.lapses() == 3);
  CHECK(d.plans() == 5);
}
