#include "rt/latest.h"

#include <atomic>
#include <cstdint>
#include <memory>
#include <thread>

#include <doctest/doctest.h>

using pi2rh::rt::Latest;

TEST_CASE("Latest: empty, then newest value, then not new") {
  Latest<int> slot;
  bool is_new = true;
  CHECK(slot.read(&is_new) == 0);  // T{} before the first publish
  CHECK_FALSE(is_new);
  CHECK_FALSE(slot.has_value());

  slot.publish(7);
  CHECK(slot.read(&is_new) == 7);
  CHECK(is_new);
  CHECK(slot.has_value());
  CHECK(slot.read(&is_new) == 7);
  CHECK_FALSE(is_new);

  slot.publish(8);
  slot.publish(9);  // 8 is overwritten before the reader comes: only the newest is delivered
  CHECK(slot.read(&is_new) == 9);
  CHECK(is_new);
  CHECK(slot.read() == 9);
}

// Every interleaving pattern of 0..3 publishes between reads walks the three slot indices
// through all their rotations; the reader must always get the last published value.
TEST_CASE("Latest: newest value through every slot rotation") {
  Latest<int> slot;
  int last = 0;
  int v = 0;
  for (int round = 0; round < 60; ++round) {
    const int publishes = (round * 7 + round / 4) % 4;
    for (int k = 0; k < publishes; ++k) slot.publish(last = ++v);
    bool is_new = false;
    const int got = slot.read(&is_new);
    CHECK(got == last);
    CHECK(is_new == (publishes > 0));
  }
}

namespace {
// Self-consistent payload: every word equals the sequence number, so a torn read (words from two
// publishes) shows as unequal words. 64 bytes: a cache line, copied in several stores.
struct Payload {
  std::uint64_t w[8] = {};
};
}  // namespace

TEST_CASE("Latest stress: no torn reads, sequence monotonic, newest seen at the end") {
  constexpr std::uint64_t kPublishes = 1'000'000;
  // On the heap, as channels are in flight: ThreadSanitizer at -O1 and up can miss races on a
  // stack object captured by reference (its instrumentation skips some local allocas).
  auto owner = std::make_unique<Latest<Payload>>();
  Latest<Payload>& slot = *owner;
  std::atomic<bool> done{false};
  std::uint64_t torn = 0;
  std::uint64_t went_back = 0;
  std::uint64_t repeated_as_new = 0;
  // Relaxed on purpose: the pacing below must not add happens-before edges that would hide a
  // missing acquire/release in Latest from ThreadSanitizer.
  std::atomic<std::uint64_t> fresh_reads{0};
  std::uint64_t final_seq = 0;
  std::thread reader([&] {
    std::uint64_t last = 0;
    for (;;) {
      const bool finished = done.load(std::memory_order_acquire);
      bool is_new = false;
      const Payload& p = slot.read(&is_new);
      const std::uint64_t seq = p.w[0];
      for (std::uint64_t x : p.w) {
        if (x != seq) ++torn;
      }
      if (seq < last) ++went_back;
      if (is_new) {
        fresh_reads.store(fresh_reads.load(std::memory_order_relaxed) + 1,
                          std::memory_order_relaxed);
        if (seq == last) ++repeated_as_new;  // a "new" value must be a later publish
      }
      last = seq;
      if (finished) break;  // this read started after the last publish: it must see it
      if (!is_new) std::this_thread::yield();
    }
    final_seq = last;
  });
  Payload p;
  for (std::uint64_t s = 1; s <= kPublishes; ++s) {
    for (std::uint64_t& x : p.w) x = s;
    slot.publish(p);
    // Every 100 publishes, wait for the reader to take at least one more: the two threads really
    // overlap (>= 10^4 fresh reads) even when a loaded machine starves one of them.
    if (s % 100 == 0) {
      while (fresh_reads.load(std::memory_order_relaxed) < s / 100) std::this_thread::yield();
    }
  }
  done.store(true, std::memory_order_release);
  reader.join();
  CHECK(torn == 0);
  CHECK(went_back == 0);
  CHECK(repeated_as_new == 0);
  CHECK(fresh_reads.load() >= kPublishes / 100);
  CHECK(final_seq == kPublishes);
}
