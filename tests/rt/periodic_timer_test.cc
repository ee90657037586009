#include "rt/periodic_timer.h"

#include <time.h>

#include <vector>

#include <doctest/doctest.h>

using pi2rh::TimeNs;
using pi2rh::rt::next_deadline;
using pi2rh::rt::PeriodicSchedule;
using pi2rh::rt::PeriodicTimer;

// Expected values below are worked by hand on the grid start + k * period, k >= 1.
TEST_CASE("next_deadline is the first grid point strictly after now") {
  CHECK(next_deadline(1000, 100, 0) == 1100);  // before the start: the first deadline
  CHECK(next_deadline(1000, 100, 999) == 1100);
  CHECK(next_deadline(1000, 100, 1000) == 1100);  // at the start
  CHECK(next_deadline(1000, 100, 1099) == 1100);
  CHECK(next_deadline(1000, 100, 1100) == 1200);  // exactly on a deadline: the next one
  CHECK(next_deadline(1000, 100, 1101) == 1200);
  CHECK(next_deadline(1000, 100, 1350) == 1400);
  CHECK(next_deadline(-250, 100, -1) == 50);  // grid -150, -50, 50: negative times too
  CHECK(next_deadline(0, 3, 10) == 12);
}

TEST_CASE("PeriodicSchedule wakes on the grid and skips missed periods") {
  PeriodicSchedule s(0, 10);
  CHECK(s.pending_deadline_ns() == 10);

  CHECK(s.next_wake(3) == 10);  // early: sleep to the pending deadline
  CHECK(s.overruns() == 0);
  CHECK(s.skipped() == 0);

  CHECK(s.next_wake(20) == 20);  // exactly at the deadline is on time (sleep returns at once)
  CHECK(s.overruns() == 0);

  CHECK(s.next_wake(31) == 40);  // 1 past 30: deadline 30 skipped, next future one is 40
  CHECK(s.overruns() == 1);
  CHECK(s.skipped() == 1);

  CHECK(s.next_wake(75) == 80);  // pending 50; 50, 60, 70 lie at or before 75: three skipped
  CHECK(s.overruns() == 2);
  CHECK(s.skipped() == 4);

  CHECK(s.next_wake(80) == 90);  // back on time: pending 90 is ahead of 80
  CHECK(s.overruns() == 2);
  CHECK(s.skipped() == 4);
  CHECK(s.cycles() == 5);
  // Every grid deadline up to the last wake was either woken for or counted as skipped.
  CHECK(s.cycles() + s.skipped() == 90 / 10);
}

TEST_CASE("PeriodicSchedule never catches up in a burst after a long stall") {
  PeriodicSchedule s(0, 10);
  CHECK(s.next_wake(0) == 10);
  CHECK(s.next_wake(1005) == 1010);  // a 1 s stall: 99 deadlines (20..1000) skipped at once
  CHECK(s.skipped() == 99);
  CHECK(s.overruns() == 1);
  // The call right after the late wake-up waits a whole period; no backlog is run.
  CHECK(s.next_wake(1010) == 1020);
  CHECK(s.overruns() == 1);
}

namespace {
void sleep_ns(TimeNs ns) {
  timespec ts{static_cast<time_t>(ns / pi2rh::kNsPerS), static_cast<long>(ns % pi2rh::kNsPerS)};
  while (nanosleep(&ts, &ts) != 0) {
  }
}
}  // namespace

// On the real clock only orderings the API guarantees are checked (no timing assertions):
// clock_nanosleep never returns before an absolute deadline, and a cycle that sleeps 3.5 periods
// is certainly late for at least 3 deadlines.
TEST_CASE("PeriodicTimer on the monotonic clock: grid, ordering and counted skips") {
  constexpr TimeNs kPeriod = 2 * pi2rh::kNsPerMs;
  const TimeNs start = pi2rh::rt::monotonic_now_ns();
  PeriodicTimer timer(start, kPeriod);
  std::vector<PeriodicTimer::Wake> wakes;
  for (int i = 0; i < 10; ++i) wakes.push_back(timer.wait());
  const std::uint64_t skipped_before_stall = timer.schedule().skipped();
  sleep_ns(kPeriod * 7 / 2);
  const TimeNs stall_end = pi2rh::rt::monotonic_now_ns();
  for (int i = 0; i < 3; ++i) wakes.push_back(timer.wait());

  for (std::size_t i = 0; i < wakes.size(); ++i) {
    CHECK((wakes[i].deadline_ns - start) % kPeriod == 0);
    CHECK(wakes[i].woke_ns >= wakes[i].deadline_ns);
    if (i > 0) CHECK(wakes[i].deadline_ns > wakes[i - 1].deadline_ns);
  }
  CHECK(wakes[10].deadline_ns > stall_end);  // skipped forward, not run late
  CHECK(timer.schedule().overruns() >= 1);
  CHECK(timer.schedule().skipped() >= skipped_before_stall + 3);
  CHECK(timer.schedule().cycles() == 13);
  CHECK(timer.schedule().cycles() + timer.schedule().skipped() ==
        static_cast<std::uint64_t>((wakes.back().deadline_ns - start) / kPeriod));
}
