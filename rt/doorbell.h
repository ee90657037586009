// A doorbell: wakes one consumer thread when a producer has put something into a channel (a ring
// next to it), with a bounded wait. The channels themselves never block (rt/spsc_ring.h,
// rt/latest.h); a consumer that would otherwise poll waits here instead, and its wait always has
// a deadline, so a silent producer costs it one timeout, never a hang.
//
// A 32-bit sequence counter and a Linux futex (futex(2)): ring() increments the counter and, only
// when the consumer sleeps, issues FUTEX_WAKE; wait_until() returns at once when the counter moved
// since the consumer's last return, else sleeps in FUTEX_WAIT_BITSET with an absolute
// CLOCK_MONOTONIC deadline (no drift when EINTR or spurious wake-ups restart it). No lost wake-up:
// the consumer publishes "sleeping" before its last look at the counter and the producer bumps the
// counter before it looks at "sleeping" (both seq_cst), so at least one of them sees the other;
// and the kernel re-checks the counter inside FUTEX_WAIT.
//
// Threads: ring() from any number of producers; wait_until() from one consumer.
// Real-time contract: ring() is wait-free apart from the one wake syscall when a consumer sleeps;
// wait_until() blocks at most until its deadline. Neither allocates nor takes a lock.
#pragma once

#include <atomic>
#include <cstdint>

#include "core/time.h"
#include "rt/cache_line.h"

namespace pi2rh::rt {

class Doorbell {
 public:
  Doorbell() = default;
  Doorbell(const Doorbell&) = delete;
  Doorbell& operator=(const Doorbell&) = delete;

  // Producers.
  void ring() noexcept;

  // The consumer: true as soon as ring() was called since this consumer's previous true return
  // (at once if that already happened), false when deadline_ns (CLOCK_MONOTONIC) passes first.
  bool wait_until(TimeNs deadline_ns) noexcept;

  std::uint64_t rings() const noexcept { return rings_.load(std::memory_order_relaxed); }
  std::uint64_t wakes() const noexcept { return wakes_.load(std::memory_order_relaxed); }

 private:
  static_assert(sizeof(std::atomic<std::uint32_t>) == sizeof(std::uint32_t));
  alignas(kCacheLine) std::atomic<std::uint32_t> seq_{0};
  std::atomic<std::uint32_t> sleeping_{0};
  std::atomic<std::uint64_t> rings_{0};         // ring() calls (diagnostics)
  std::atomic<std::uint64_t> wakes_{0};         // of which issued a FUTEX_WAKE
  alignas(kCacheLine) std::uint32_t seen_ = 0;  // consumer's
};

}  // namespace pi2rh::rt
