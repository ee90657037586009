// A bounded single-producer / single-consumer ring for streams where every item matters (mocap
// frames, commands, log records): DESIGN.md's "ring" channel.
//
// Storage is boost::lockfree::spsc_queue with a compile-time capacity, so the Capacity items live
// inside this object and nothing is allocated, ever (Boost.Lockfree: "pushing and popping is
// wait-free"; realtime.md §4.1). A full ring refuses the push and counts it as a drop: the
// producer never blocks and never overwrites (realtime_tools' drop-oldest bounded_push breaks SPSC
// semantics, realtime.md §1.6; uORB counts #LOST the same way, §3.3). An empty ring's pop returns
// false at once.
//
// Threads: push() from exactly one producer thread, pop() / read_available() from exactly one
// consumer thread. pushed() and dropped() may be read from any thread (relaxed atomics written
// only by the producer: each value read is one the producer held, possibly slightly old).
//
// Real-time contract: push() and pop() are wait-free (bounded, no CAS loop), noexcept and never
// allocate; T is trivially copyable so that copying an item cannot allocate either.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include <boost/lockfree/spsc_queue.hpp>

#include "rt/cache_line.h"

namespace pi2rh::rt {

template <typename T, std::size_t Capacity>
class SpscRing {
  static_assert(std::is_trivially_copyable_v<T>, "ring items are copied on real-time threads");
  static_assert(std::is_default_constructible_v<T>, "pop() needs a T to copy into");
  static_assert(Capacity >= 1);

 public:
  static constexpr std::size_t kCapacity = Capacity;

  SpscRing() = default;
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  // Producer thread. False (and one more drop counted) when the ring is full.
  bool push(const T& item) noexcept {
    if (queue_.push(item)) {
      pushed_.store(pushed_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      return true;
    }
    dropped_.store(dropped_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    return false;
  }

  // Consumer thread. False when empty; otherwise the oldest item is moved into `out`.
  bool pop(T& out) noexcept { return queue_.pop(out); }

  // Consumer thread: items ready to pop.
  std::size_t read_available() const noexcept { return queue_.read_available(); }

  // Any thread.
  std::uint64_t pushed() const noexcept { return pushed_.load(std::memory_order_relaxed); }
  std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }

 private:
  boost::lockfree::spsc_queue<T, boost::lockfree::capacity<Capacity>> queue_;
  // Producer-written counters on their own line, away from the queue's indices.
  alignas(kCacheLine) std::atomic<std::uint64_t> pushed_{0};
  std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace pi2rh::rt
