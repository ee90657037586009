#include "rt/doorbell.h"

#include <linux/futex.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>

#include "rt/periodic_timer.h"

namespace pi2rh::rt {
namespace {

std::uint32_t* word(std::atomic<std::uint32_t>& a) { return reinterpret_cast<std::uint32_t*>(&a); }

}  // namespace

void Doorbell::ring() noexcept {
  seq_.fetch_add(1, std::memory_order_seq_cst);
  rings_.fetch_add(1, std::memory_order_relaxed);
  if (sleeping_.load(std::memory_order_seq_cst) != 0) {
    wakes_.fetch_add(1, std::memory_order_relaxed);
    syscall(SYS_futex, word(seq_), FUTEX_WAKE | FUTEX_PRIVATE_FLAG, 1, nullptr, nullptr, 0);
  }
}

bool Doorbell::wait_until(TimeNs deadline_ns) noexcept {
  const timespec ts{static_cast<time_t>(deadline_ns / kNsPerS),
                    static_cast<long>(deadline_ns % kNsPerS)};
  for (;;) {
    std::uint32_t now_seq = seq_.load(std::memory_order_acquire);
    if (now_seq != seen_) {
      seen_ = now_seq;
      return true;
    }
    sleeping_.store(1, std::memory_order_seq_cst);
    now_seq = seq_.load(std::memory_order_seq_cst);
    if (now_seq != seen_) {
      sleeping_.store(0, std::memory_order_relaxed);
      seen_ = now_seq;
      return true;
    }
    // FUTEX_WAIT_BITSET takes an absolute timeout on CLOCK_MONOTONIC (futex(2)); it returns at
    // once (EAGAIN) when the counter already moved.
    const long rc = syscall(SYS_futex, word(seq_), FUTEX_WAIT_BITSET | FUTEX_PRIVATE_FLAG, seen_,
                            &ts, nullptr, FUTEX_BITSET_MATCH_ANY);
    const int err = rc == 0 ? 0 : errno;
    sleeping_.store(0, std::memory_order_relaxed);
    if (err == ETIMEDOUT || (err != 0 && err != EAGAIN && err != EINTR)) {
      // A last look, so a ring() that raced the timeout is not reported as a timeout.
      now_seq = seq_.load(std::memory_order_acquire);
      if (now_seq != seen_) {
        seen_ = now_seq;
        return true;
      }
      if (err == ETIMEDOUT || monotonic_now_ns() >= deadline_ns) return false;
    }
  }
}

}  // namespace pi2rh::rt
