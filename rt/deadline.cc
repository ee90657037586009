#include "rt/deadline.h"

#include <algorithm>

namespace pi2rh::rt {
namespace {

void bump(std::atomic<std::uint64_t>& c) {
  c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
}

}  // namespace

Status DeadlineMonitor::configure(std::span<const StageBudget> stages) {
  if (stages.size() > kMaxStages) return Status::kInvalidArgument;
  for (std::size_t i = 0; i < stages.size(); ++i) {
    const StageBudget& s = stages[i];
    if (s.name.empty() || s.name.size() > kMaxStageName || s.budget_ns <= 0) {
      return Status::kInvalidArgument;
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (stages[j].name == s.name) return Status::kInvalidArgument;
    }
  }
  n_ = stages.size();
  for (std::size_t i = 0; i < kMaxStages; ++i) {
    Stage& st = stages_[i];
    st.name.fill('\0');
    st.budget_ns = 0;
    if (i < n_) {
      std::copy(stages[i].name.begin(), stages[i].name.end(), st.name.begin());
      st.budget_ns = stages[i].budget_ns;
    }
    st.completions.store(0, std::memory_order_relaxed);
    st.misses.store(0, std::memory_order_relaxed);
    st.worst_ns.store(0, std::memory_order_relaxed);
  }
  return Status::kOk;
}

bool DeadlineMonitor::record(std::size_t stage, TimeNs begin_ns, TimeNs end_ns) noexcept {
  if (stage >= n_) return false;
  Stage& s = stages_[stage];
  const TimeNs took = end_ns - begin_ns;
  if (took > s.worst_ns.load(std::memory_order_relaxed)) {
    s.worst_ns.store(took, std::memory_order_relaxed);
  }
  bump(s.completions);
  const bool on_time = took <= s.budget_ns;
  if (!on_time) bump(s.misses);
  return on_time;
}

StageCounts DeadlineMonitor::counts(std::size_t stage) const noexcept {
  if (stage >= n_) return {};
  const Stage& s = stages_[stage];
  return StageCounts{
      std::string_view(s.name.data()), s.budget_ns, s.completions.load(std::memory_order_relaxed),
      s.misses.load(std::memory_order_relaxed), s.worst_ns.load(std::memory_order_relaxed)};
}

std::string_view to_string(PlanTimeliness t) {
  switch (t) {
    case PlanTimeliness::kOnTime: return "on time";
    case PlanTimeliness::kNoPlan: return "no plan";
    case PlanTimeliness::kBadStamp: return "bad stamp";
    case PlanTimeliness::kLate: return "late";
    case PlanTimeliness::kStale: return "stale";
  }
  return "unknown";
}

std::string validate(const PlanBudget& b) {
  if (b.compute_ns <= 0) return "plan compute budget must be > 0 ns";
  if (b.max_age_ns < b.compute_ns) return "plan max age must be >= its compute budget";
  return {};
}

void PlanDeadline::on_plan(const PlanStamp& plan) noexcept {
  plan_ = plan;
  has_plan_ = true;
  bump(plans_);
  if (plan.produced_ns < plan.measured_ns ||
      plan.produced_ns - plan.measured_ns > budget_.compute_ns) {
    bump(late_);
  }
}

PlanTimeliness PlanDeadline::check(TimeNs now) noexcept {
  const PlanTimeliness t = plan_timeliness(has_plan_ ? &plan_ : nullptr, budget_, now);
  const bool on = t == PlanTimeliness::kOnTime;
  if (was_on_time_ && !on) bump(lapses_);
  was_on_time_ = on;
  return t;
}

}  // namespace pi2rh::rt
