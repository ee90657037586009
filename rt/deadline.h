// Per-stage deadlines and the "is the newest plan on time" query.
//
// DeadlineMonitor: each pipeline stage (mocap rx, estimator, optimizer, commander, radio, ...)
// has a budget; the stage's own thread reports each completion as (begin_ns, end_ns) and a
// completion with end - begin > budget is a miss, counted per stage. Counting misses explicitly
// is what keeps a histogram of the on-time cycles from hiding stalls (coordinated omission,
// realtime.md §6.2; ros2_control counts overruns, AsyncFunctionHandler missed cycles, §3.1).
//
// PlanDeadline: the hook the safety supervisor uses (realtime.md §3.6: "take the latest valid
// plan ... fresh (age <= k * period)"). A plan carries measured_ns (when the state it was planned
// from was measured) and produced_ns (when plan() finished). At time now it is
//   kNoPlan    no plan seen yet;
//   kBadStamp  produced_ns < measured_ns, or now < produced_ns (a stamp from another clock or
//              a caller that read its clock before taking the plan: read the plan, then the
//              clock);
//   kLate      produced_ns - measured_ns > compute budget (the plan was born late);
//   kStale     now - measured_ns > max age (the plan is too old to act on);
//   kOnTime    otherwise. Boundaries are inclusive: exactly on budget is on time.
// A lapse is a check() that finds the plan not on time after a check() that found it on time.
//
// All of it is pure bookkeeping with time passed in: no clock is read here.
//
// Threads: DeadlineMonitor::record(stage) from that stage's thread (one writer per stage);
// counts() from any thread (relaxed atomics: each count is one its writer held). PlanDeadline
// belongs to the commander thread; its counters may be read from any thread.
// Real-time contract: record(), on_plan(), check(), on_time() and plan_timeliness() are
// noexcept, O(1) and never allocate. configure() is set-up.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "core/status.h"
#include "core/time.h"
#include "rt/cache_line.h"

namespace pi2rh::rt {

struct StageBudget {
  std::string_view name;  // at most kMaxStageName characters
  TimeNs budget_ns;       // > 0
};

struct StageCounts {
  std::string_view name;
  TimeNs budget_ns = 0;
  std::uint64_t completions = 0;
  std::uint64_t misses = 0;
  TimeNs worst_ns = 0;  // longest completion seen
};

class DeadlineMonitor {
 public:
  static constexpr std::size_t kMaxStages = 8;
  static constexpr std::size_t kMaxStageName = 31;

  // kInvalidArgument for more than kMaxStages stages, an empty or too long or repeated name, or
  // a budget <= 0. Set-up only: not while stages record.
  Status configure(std::span<const StageBudget> stages);

  std::size_t stages() const noexcept { return n_; }

  // The stage's thread. True when on time (end - begin <= budget). An unknown stage index is
  // ignored and returns false.
  bool record(std::size_t stage, TimeNs begin_ns, TimeNs end_ns) noexcept;

  // Any thread. Zero counts for an unknown stage.
  StageCounts counts(std::size_t stage) const noexcept;

 private:
  struct alignas(kCacheLine) Stage {
    std::array<char, kMaxStageName + 1> name{};
    TimeNs budget_ns = 0;
    std::atomic<std::uint64_t> completions{0};
    std::atomic<std::uint64_t> misses{0};
    std::atomic<TimeNs> worst_ns{0};
  };
  std::array<Stage, kMaxStages> stages_{};
  std::size_t n_ = 0;
};

struct PlanStamp {
  TimeNs measured_ns = 0;  // the measurement the plan's initial state came from
  TimeNs produced_ns = 0;  // plan() finished and the plan was published
};

struct PlanBudget {
  TimeNs compute_ns = 0;  // allowed produced_ns - measured_ns (> 0)
  TimeNs max_age_ns = 0;  // allowed now - measured_ns (>= compute_ns)
};

enum class PlanTimeliness : std::uint8_t { kOnTime, kNoPlan, kBadStamp, kLate, kStale };

std::string_view to_string(PlanTimeliness t);

// The rule of the header comment, for one plan (nullptr: none yet).
constexpr PlanTimeliness plan_timeliness(const PlanStamp* plan, const PlanBudget& budget,
                                         TimeNs now) noexcept {
  if (plan == nullptr) return PlanTimeliness::kNoPlan;
  if (plan->produced_ns < plan->measured_ns || now < plan->produced_ns) {
    return PlanTimeliness::kBadStamp;
  }
  if (plan->produced_ns - plan->measured_ns > budget.compute_ns) return PlanTimeliness::kLate;
  if (now - plan->measured_ns > budget.max_age_ns) return PlanTimeliness::kStale;
  return PlanTimeliness::kOnTime;
}

// Empty when usable, else one line.
std::string validate(const PlanBudget& b);

class PlanDeadline {
 public:
  explicit PlanDeadline(const PlanBudget& budget) noexcept : budget_(budget) {}

  // The newest plan (commander thread, when the latest-plan slot says it is new). Counts it, and
  // counts it as late when it was born over the compute budget or with inconsistent stamps.
  void on_plan(const PlanStamp& plan) noexcept;

  // Evaluates the newest plan at `now` and counts a lapse on an on-time -> not-on-time change.
  PlanTimeliness check(TimeNs now) noexcept;

  // The same rule as check(), without counting.
  bool on_time(TimeNs now) const noexcept {
    return plan_timeliness(has_plan_ ? &plan_ : nullptr, budget_, now) == PlanTimeliness::kOnTime;
  }

  const PlanBudget& budget() const noexcept { return budget_; }
  std::uint64_t plans() const noexcept { return plans_.load(std::memory_order_relaxed); }
  std::uint64_t late_plans() const noexcept { return late_.load(std::memory_order_relaxed); }
  std::uint64_t lapses() const noexcept { return lapses_.load(std::memory_order_relaxed); }

 private:
  PlanBudget budget_;
  PlanStamp plan_{};
  bool has_plan_ = false;
  bool was_on_time_ = false;
  std::atomic<std::uint64_t> plans_{0};
  std::atomic<std::uint64_t> late_{0};
  std::atomic<std::uint64_t> lapses_{0};
};

}  // namespace pi2rh::rt
