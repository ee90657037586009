// A wait-free latest-value slot (triple buffer) for state where only the newest value matters
// (estimate, plan): DESIGN.md's "latest" channel, realtime.md §4.3 ("the best fit for SPSC latest
// pose / latest plan, with no retry and bounded time on both sides"; HadrienG2/triple-buffer).
//
// Three slots. The writer owns one (back), the reader owns one (front), and the third is parked
// in `middle_` together with a "new" bit. publish() copies the value into back, then swaps back
// with the middle slot, setting the bit; read() swaps front with the middle slot when the bit is
// set. The exchanges are acq_rel: the release half hands the slot's contents (or, for the reader,
// the end of its reads) to the other side, the acquire half takes them over. Neither side waits
// for the other, retries or sees a slot the other is writing, so a read is never torn (unlike a
// seqlock, which races formally, realtime.md §4.3). Values overwritten before the reader came
// are lost by design; use SpscRing where every value matters.
//
// Threads: publish() from one writer thread, read() / has_value() from one reader thread.
// Real-time contract: both are wait-free (one atomic exchange plus one copy of T), noexcept, and
// never allocate. T is trivially copyable (static_assert), so the copy cannot allocate or throw.
#pragma once

#include <atomic>
#include <cstdint>
#include <type_traits>

#include "rt/cache_line.h"

namespace pi2rh::rt {

template <typename T>
class Latest {
  static_assert(std::is_trivially_copyable_v<T>, "latest values are copied on real-time threads");
  static_assert(std::is_default_constructible_v<T>);

 public:
  Latest() = default;
  Latest(const Latest&) = delete;
  Latest& operator=(const Latest&) = delete;

  // Writer thread.
  void publish(const T& value) noexcept {
    slots_[back_].value = value;
    const std::uint8_t prev = middle_.exchange(back_ | kNew, std::memory_order_acq_rel);
    back_ = prev & kIndex;
  }

  // Reader thread: the newest completely published value (T{} before the first publish).
  // *is_new (when given) says whether it was published after the previous read(). The reference
  // stays valid and unchanged until this reader's next read().
  const T& read(bool* is_new = nullptr) noexcept {
    bool fresh = false;
    // A relaxed peek first: when nothing is new the reader's slot stays its own, no exchange.
    if (middle_.load(std::memory_order_relaxed) & kNew) {
      const std::uint8_t prev = middle_.exchange(front_, std::memory_order_acq_rel);
      front_ = prev & kIndex;
      fresh = true;
      has_value_ = true;
    }
    if (is_new != nullptr) *is_new = fresh;
    return slots_[front_].value;
  }

  // Reader thread: whether any read() so far returned a published value.
  bool has_value() const noexcept { return has_value_; }

 private:
  static constexpr std::uint8_t kIndex = 0x3;
  static constexpr std::uint8_t kNew = 0x4;
  static_assert(std::atomic<std::uint8_t>::is_always_lock_free);

  struct alignas(kCacheLine) Slot {
    T value{};
  };
  Slot slots_[3];
  alignas(kCacheLine) std::atomic<std::uint8_t> middle_{1};  // slot 1, nothing new
  alignas(kCacheLine) std::uint8_t back_ = 0;                // writer's
  alignas(kCacheLine) std::uint8_t front_ = 2;               // reader's
  bool has_value_ = false;                                   // reader's
};

}  // namespace pi2rh::rt
