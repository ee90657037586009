// Latency histogram in fixed memory, log-linear buckets in the manner of HdrHistogram
// (realtime.md §6.2: constant footprint, "no allocation operations involved in recording").
//
// Layout (HdrHistogram with lowest value 1 ns and 2 significant digits: 2 * 10^2 = 200 rounds up
// to 256 sub-buckets): values 0..255 ns have a bucket each (exact); above that, each power-of-two
// range [128 * 2^b, 256 * 2^b), b >= 1, is split into 128 buckets of width 2^b. A bucket's width
// is at most 1/128 of its lowest value, so a reported value (the bucket's highest value, at most
// the exact maximum) lies in [v, v * (1 + 1/128)) for the true sample v: kRelativeError = 1/128
// = 0.78 %, better than the 1 % two significant digits promise. Values above kHighestNs (10 s)
// and below 0 are counted in out_of_range and recorded as the nearest trackable value; min and
// max are exact, unclamped. 3478 uint64 counters: 27.8 KB.
//
// Percentiles use the nearest-rank rule: the p-th percentile of n samples is the smallest sample
// with at least ceil(p/100 * n) samples at or below it.
//
// Threads: record() from one writer thread; snapshot() from any number of other threads while
// the writer runs. The writer stores min/max/sum (relaxed) and then the bucket count (release);
// the reader loads each bucket count (acquire) and then min/max/sum, so every sample a snapshot
// counts has a value in [min, max] of that snapshot. The copy is not an instant: buckets read
// early may miss samples that later buckets include, so a snapshot taken while the writer runs
// is a slightly stale mix of consecutive states (each count one the writer held during the
// copy); its percentiles are those of the samples it counts. The sum (mean) may include a few
// samples more than the buckets.
//
// Real-time contract: record() is wait-free (a handful of loads and stores, no read-modify-write,
// no CAS loop), noexcept, never allocates. snapshot() and to_json() are for non-real-time threads
// (to_json allocates).
#pragma once

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>

#include "core/time.h"

namespace pi2rh::rt {

namespace hist {
inline constexpr int kSubBucketBits = 8;                          // 256 sub-buckets: 2 sig. digits
inline constexpr std::int64_t kHalf = 1 << (kSubBucketBits - 1);  // 128
inline constexpr TimeNs kHighestNs = 10 * kNsPerS;
inline constexpr double kRelativeError = 1.0 / kHalf;

// Bucket of a value in [0, kHighestNs].
constexpr std::size_t index_of(TimeNs v) noexcept {
  const auto u = static_cast<std::uint64_t>(v);
  const int b = std::max(0, static_cast<int>(std::bit_width(u)) - kSubBucketBits);
  return (static_cast<std::size_t>(b) << (kSubBucketBits - 1)) + static_cast<std::size_t>(u >> b);
}
// Smallest and largest value that land in bucket i.
constexpr TimeNs lowest_in(std::size_t i) noexcept {
  const int b = std::max(0, static_cast<int>(i >> (kSubBucketBits - 1)) - 1);
  return static_cast<TimeNs>(i - (static_cast<std::size_t>(b) << (kSubBucketBits - 1))) << b;
}
constexpr TimeNs highest_in(std::size_t i) noexcept {
  const int b = std::max(0, static_cast<int>(i >> (kSubBucketBits - 1)) - 1);
  return lowest_in(i) + (TimeNs{1} << b) - 1;
}
inline constexpr std::size_t kBuckets = index_of(kHighestNs) + 1;
}  // namespace hist

// A reader's copy of a histogram. Plain data; the queries are pure.
struct HistogramSnapshot {
  std::array<std::uint64_t, hist::kBuckets> counts{};
  std::uint64_t count = 0;         // sum of counts
  std::uint64_t out_of_range = 0;  // samples clamped into [0, kHighestNs]
  TimeNs min_ns = 0;               // exact; 0 when empty
  TimeNs max_ns = 0;               // exact; 0 when empty
  double mean_ns = 0.0;

  // Nearest-rank percentile, p in [0, 100]; the bucket's highest value, capped at max_ns. 0 when
  // empty.
  TimeNs percentile(double p) const noexcept;
  TimeNs p50() const noexcept { return percentile(50.0); }
  TimeNs p99() const noexcept { return percentile(99.0); }
  TimeNs p999() const noexcept { return percentile(99.9); }
};

class LatencyHistogram {
 public:
  LatencyHistogram() = default;
  LatencyHistogram(const LatencyHistogram&) = delete;
  LatencyHistogram& operator=(const LatencyHistogram&) = delete;

  // Writer thread only.
  void record(TimeNs v) noexcept {
    if (v < min_.load(std::memory_order_relaxed)) min_.store(v, std::memory_order_relaxed);
    if (v > max_.load(std::memory_order_relaxed)) max_.store(v, std::memory_order_relaxed);
    TimeNs c = v;
    if (v < 0 || v > hist::kHighestNs) {
      c = v < 0 ? 0 : hist::kHighestNs;
      out_of_range_.store(out_of_range_.load(std::memory_order_relaxed) + 1,
                          std::memory_order_relaxed);
    }
    sum_.store(sum_.load(std::memory_order_relaxed) + static_cast<std::uint64_t>(c),
               std::memory_order_relaxed);
    std::atomic<std::uint64_t>& n = counts_[hist::index_of(c)];
    n.store(n.load(std::memory_order_relaxed) + 1, std::memory_order_release);
  }

  // Any thread, also while the writer records (see the header comment).
  void snapshot(HistogramSnapshot& out) const noexcept;
  HistogramSnapshot snapshot() const noexcept {
    HistogramSnapshot s;
    snapshot(s);
    return s;
  }

 private:
  std::array<std::atomic<std::uint64_t>, hist::kBuckets> counts_{};
  std::atomic<std::uint64_t> out_of_range_{0};
  std::atomic<std::uint64_t> sum_{0};
  std::atomic<TimeNs> min_{std::numeric_limits<TimeNs>::max()};
  std::atomic<TimeNs> max_{std::numeric_limits<TimeNs>::min()};
};

// {"name", "unit": "ns", "count", "min", "max", "mean", "p50", "p99", "p999", "out_of_range",
//  "relative_error", "buckets": [[lowest, highest, count], ...] (non-empty buckets only)}
std::string to_json(const HistogramSnapshot& s, std::string_view name);

}  // namespace pi2rh::rt
