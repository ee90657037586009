#include "rt/periodic_timer.h"

#include <time.h>

#include <cerrno>

namespace pi2rh::rt {
namespace {

timespec to_timespec(TimeNs t) {
  return timespec{static_cast<time_t>(t / kNsPerS), static_cast<long>(t % kNsPerS)};
}

}  // namespace

TimeNs monotonic_now_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

PeriodicTimer::PeriodicTimer(TimeNs period_ns) noexcept
    : schedule_(monotonic_now_ns(), period_ns) {}

PeriodicTimer::PeriodicTimer(TimeNs start_ns, TimeNs period_ns) noexcept
    : schedule_(start_ns, period_ns) {}

PeriodicTimer::Wake PeriodicTimer::wait() noexcept {
  const TimeNs deadline = schedule_.next_wake(monotonic_now_ns());
  const timespec ts = to_timespec(deadline);
  // clock_nanosleep returns the error number itself (not via errno); with TIMER_ABSTIME a
  // deadline in the past returns at once (clock_nanosleep(2), realtime.md §1.5).
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
  return Wake{deadline, monotonic_now_ns()};
}

}  // namespace pi2rh::rt
