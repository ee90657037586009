#include "rt/spsc_ring.h"

#include <atomic>
#include <cstdint>
#include <memory>
#include <thread>

#include <doctest/doctest.h>

using pi2rh::rt::SpscRing;

namespace {
// An item whose two words must agree: a torn copy shows as check != f(seq).
struct Item {
  std::uint64_t seq = 0;
  std::uint64_t check = 0;
};
constexpr std::uint64_t mix(std::uint64_t s) { return s * 0x9E3779B97F4A7C15ull ^ 0xABCDEFull; }
}  // namespace

TEST_CASE("SpscRing: capacity, counted drops, FIFO order, empty pop") {
  SpscRing<int, 4> ring;
  int out = -1;
  CHECK_FALSE(ring.pop(out));
  CHECK(out == -1);
  for (int i = 1; i <= 4; ++i) CHECK(ring.push(i));
  CHECK(ring.read_available() == 4);
  CHECK_FALSE(ring.push(5));  // full: refused and counted, never overwrites
  CHECK_FALSE(ring.push(6));
  CHECK(ring.pushed() == 4);
  CHECK(ring.dropped() == 2);
  for (int i = 1; i <= 4; ++i) {
    REQUIRE(ring.pop(out));
    CHECK(out == i);
  }
  CHECK_FALSE(ring.pop(out));
}

TEST_CASE("SpscRing: order survives many wrap-arounds") {
  SpscRing<int, 3> ring;
  int next_in = 0;
  int next_out = 0;
  for (int round = 0; round < 50; ++round) {
    const int n = 1 + round % 3;  // 1, 2 or 3 in flight: the indices wrap at every offset
    for (int k = 0; k < n; ++k) CHECK(ring.push(next_in++));
    int v = 0;
    while (ring.pop(v)) CHECK(v == next_out++);
  }
  CHECK(next_out == next_in);
  CHECK(ring.dropped() == 0);
}

// Stress: the producer pushes without waiting (drops allowed), the consumer drains. Every item
// arrives untorn and in order or is counted as dropped.
TEST_CASE("SpscRing stress: lossy producer, every item arrives in order or is counted dropped") {
  constexpr std::uint64_t kAttempts = 1'000'000;
  // On the heap, as channels are in flight: ThreadSanitizer at -O1 and up can miss races on a
  // stack object captured by reference (its instrumentation skips some local allocas).
  auto owner = std::make_unique<SpscRing<Item, 256>>();
  auto& ring = *owner;
  std::atomic<bool> done{false};
  // Relaxed: it paces the producer without adding happens-before edges (see latest_test.cc).
  std::atomic<std::uint64_t> popped{0};
  std::uint64_t torn = 0;
  std::uint64_t out_of_order = 0;
  std::uint64_t counter_went_back = 0;
  std::thread consumer([&] {
    std::uint64_t last = 0;
    std::uint64_t last_dropped = 0;
    Item it;
    for (;;) {
      // The producer's drop counter, read from this thread while it runs, only grows.
      const std::uint64_t d = ring.dropped();
      if (d < last_dropped) ++counter_went_back;
      last_dropped = d;
      // Read `done` before popping: once it is set, an empty pop means the ring is drained.
      const bool finished = done.load(std::memory_order_acquire);
      if (!ring.pop(it)) {
        if (finished) break;
        std::this_thread::yield();
        continue;
      }
      popped.store(popped.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      if (it.check != mix(it.seq)) ++torn;
      if (it.seq <= last) ++out_of_order;  // sequence numbers start at 1
      last = it.seq;
    }
  });
  std::uint64_t seen = 0;
  for (std::uint64_t s = 1; s <= kAttempts; ++s) {
    ring.push(Item{s, mix(s)});
    // Every 1024 attempts, wait until the consumer has taken something since the last wait, so
    // that the threads overlap however the machine schedules them (drops still happen).
    if (s % 1024 == 0) {
      while (popped.load(std::memory_order_relaxed) == seen) std::this_thread::yield();
      seen = popped.load(std::memory_order_relaxed);
    }
  }
  done.store(true, std::memory_order_release);
  consumer.join();
  CHECK(torn == 0);
  CHECK(out_of_order == 0);
  CHECK(counter_went_back == 0);
  CHECK(ring.pushed() + ring.dropped() == kAttempts);
  CHECK(popped.load() == ring.pushed());
  CHECK(popped.load() >= kAttempts / 1024);
}

// Stress: the producer retries until each push succeeds, so nothing may be lost: the consumer
// must see exactly 1, 2, ..., N.
TEST_CASE("SpscRing stress: lossless producer, consumer sees every sequence number once") {
  constexpr std::uint64_t kItems = 300'000;
  auto owner = std::make_unique<SpscRing<Item, 64>>();  // heap: see above
  auto& ring = *owner;
  std::uint64_t gaps = 0;
  std::uint64_t torn = 0;
  std::uint64_t received = 0;
  std::thread consumer([&] {
    Item it;
    while (received < kItems) {
      if (!ring.pop(it)) {
        std::this_thread::yield();
        continue;
      }
      if (it.seq != received + 1) ++gaps;
      if (it.check != mix(it.seq)) ++torn;
      received = it.seq;
    }
  });
  std::uint64_t refusals = 0;
  for (std::uint64_t s = 1; s <= kItems; ++s) {
    while (!ring.push(Item{s, mix(s)})) {
      ++refusals;
      std::this_thread::yield();
    }
  }
  consumer.join();
  CHECK(gaps == 0);
  CHECK(torn == 0);
  CHECK(received == kItems);
  CHECK(ring.pushed() == kItems);
  CHECK(ring.dropped() == refusals);  // every refused push was counted
}
