// A periodic wake-up on CLOCK_MONOTONIC with absolute deadlines, and its skip-not-catch-up policy.
//
// Deadlines lie on the grid start + k * period, k >= 1 (rttest and cyclictest compute wake-ups
// from the start, so there is no drift; realtime.md §1.5). wait() sleeps with
// clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME), not std::this_thread::sleep_until, which
// libstdc++ turns into a relative nanosleep (realtime.md §1.5, this_thread_sleep.h).
//
// Overruns: when wait() is called after the pending deadline has passed, that is one overrun, and
// every grid deadline at or before now is skipped: the next wake-up is the first grid deadline
// strictly after now, as ros2_control's control_loop.cpp does (realtime.md §1.5). Missed periods
// are counted, never run in a catch-up burst. The policy is PeriodicSchedule, a pure class with
// time passed in; PeriodicTimer adds the clock.
//
// Real-time contract: next_deadline() and PeriodicSchedule are pure, noexcept, O(1), and do not
// allocate. PeriodicTimer::wait() blocks until its deadline (that is its job) and nothing else: no
// allocation, no lock. One owner thread; the counters are read by that thread (copy them out to
// report them elsewhere).
#pragma once

#include <cstdint>

#include "core/time.h"

namespace pi2rh::rt {

// The smallest start + k * period (k >= 1) strictly greater than now. period > 0.
// Range: |now - start| and the result must fit in int64 (about 292 years of ns).
constexpr TimeNs next_deadline(TimeNs start, TimeNs period, TimeNs now) noexcept {
  if (now < start) return start + period;
  return start + ((now - start) / period + 1) * period;
}

class PeriodicSchedule {
 public:
  // period_ns > 0; the first deadline is start_ns + period_ns.
  PeriodicSchedule(TimeNs start_ns, TimeNs period_ns) noexcept
      : start_(start_ns), period_(period_ns), pending_(start_ns + period_ns) {}

  // The caller is about to wait at `now`: returns the deadline to sleep until and advances. When
  // now <= the pending deadline that deadline is returned; else one overrun is counted, the grid
  // deadlines up to now are skipped and counted, and next_deadline(start, period, now) returned.
  TimeNs next_wake(TimeNs now) noexcept {
    TimeNs wake = pending_;
    if (now > pending_) {
      wake = next_deadline(start_, period_, now);
      ++overruns_;
      skipped_ += static_cast<std::uint64_t>((wake - pending_) / period_);
    }
    pending_ = wake + period_;
    ++cycles_;
    return wake;
  }

  TimeNs start_ns() const noexcept { return start_; }
  TimeNs period_ns() const noexcept { return period_; }
  TimeNs pending_deadline_ns() const noexcept { return pending_; }
  std::uint64_t cycles() const noexcept { return cycles_; }      // wake-ups handed out
  std::uint64_t overruns() const noexcept { return overruns_; }  // calls that came late
  std::uint64_t skipped() const noexcept { return skipped_; }    // grid deadlines not woken for

 private:
  TimeNs start_;
  TimeNs period_;
  TimeNs pending_;
  std::uint64_t cycles_ = 0;
  std::uint64_t overruns_ = 0;
  std::uint64_t skipped_ = 0;
};

// CLOCK_MONOTONIC now, in ns.
TimeNs monotonic_now_ns() noexcept;

class PeriodicTimer {
 public:
  // Starts now: the first deadline is one period from the construction.
  explicit PeriodicTimer(TimeNs period_ns) noexcept;
  PeriodicTimer(TimeNs start_ns, TimeNs period_ns) noexcept;

  struct Wake {
    TimeNs deadline_ns;  // the grid deadline slept until
    TimeNs woke_ns;      // CLOCK_MONOTONIC after waking; woke - deadline = wake-up latency
  };
  // Sleeps until the deadline PeriodicSchedule::next_wake() picks for the current time: the
  // pending one, or after an overrun the first grid deadline after now. EINTR is retried with
  // the same absolute deadline.
  Wake wait() noexcept;

  const PeriodicSchedule& schedule() const noexcept { return schedule_; }

 private:
  PeriodicSchedule schedule_;
};

}  // namespace pi2rh::rt
