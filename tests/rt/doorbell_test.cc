// Doorbell: a ring before the wait is not lost, a wait without a ring ends at its deadline and not
// before, and a producer/consumer pair hammering a ring + doorbell loses no wake-up.
#include "rt/doorbell.h"

#include <cstdint>
#include <thread>

#include <doctest/doctest.h>

#include "rt/periodic_timer.h"
#include "rt/spsc_ring.h"

using namespace pi2rh::rt;
using pi2rh::TimeNs;

TEST_CASE("a ring before the wait is seen at once; one ring is consumed once") {
  Doorbell bell;
  CHECK_FALSE(bell.wait_until(0));  // nothing rung, deadline long past: false without sleeping
  bell.ring();
  bell.ring();
  CHECK(bell.wait_until(0));  // both rings seen by one wait
  CHECK_FALSE(bell.wait_until(0));
  CHECK(bell.rings() == 2);
  CHECK(bell.wakes() == 0);  // nobody slept, so no FUTEX_WAKE was issued
}

TEST_CASE("a wait without a ring returns false, and only after its deadline") {
  Doorbell bell;
  for (TimeNs wait_ns : {TimeNs{1'000'000}, TimeNs{15'000'000}}) {
    const TimeNs deadline = monotonic_now_ns() + wait_ns;
    CHECK_FALSE(bell.wait_until(deadline));
    CHECK(monotonic_now_ns() >= deadline);
  }
}

TEST_CASE("a sleeping consumer is woken by a ring from another thread") {
  Doorbell bell;
  std::thread producer([&] {
    // Give the consumer time to go to sleep (if it has not, the ring is seen at once anyway).
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    bell.ring();
  });
  const TimeNs deadline = monotonic_now_ns() + 30 * pi2rh::kNsPerS;
  CHECK(bell.wait_until(deadline));
  producer.join();
}

TEST_CASE("stress: every item pushed is received and no wake-up is lost") {
  SpscRing<std::uint64_t, 64> ring;
  Doorbell bell;
  constexpr std::uint64_t kItems = 200'000;
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kItems; ++i) {
      while (!ring.push(i)) std::this_thread::yield();  // full: retry (this test needs all items)
      bell.ring();
    }
  });
  std::uint64_t next = 0, out_of_order = 0, timeouts = 0;
  while (next < kItems) {
    // A lost wake-up would leave items in the ring until this (generous) deadline passes.
    if (!bell.wait_until(monotonic_now_ns() + 10 * pi2rh::kNsPerS)) ++timeouts;
    std::uint64_t v = 0;
    while (ring.pop(v)) {
      if (v != next) ++out_of_order;
      next = v + 1;
    }
    if (timeouts > 0) break;
  }
  producer.join();
  CHECK(timeouts == 0);
  CHECK(out_of_order == 0);
  CHECK(next == kItems);
}
