#include "rt/latency_histogram.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <thread>
#include <vector>

#include <doctest/doctest.h>

using pi2rh::TimeNs;
using pi2rh::rt::HistogramSnapshot;
using pi2rh::rt::LatencyHistogram;
namespace hist = pi2rh::rt::hist;

TEST_CASE("histogram bucket layout, worked by hand") {
  // 0..255: one bucket per ns.
  CHECK(hist::index_of(0) == 0);
  CHECK(hist::index_of(1) == 1);
  CHECK(hist::index_of(255) == 255);
  CHECK(hist::lowest_in(255) == 255);
  CHECK(hist::highest_in(255) == 255);
  // [256, 512): width 2. 256 and 257 share bucket 256; 258 is the next.
  CHECK(hist::index_of(256) == 256);
  CHECK(hist::index_of(257) == 256);
  CHECK(hist::index_of(258) == 257);
  CHECK(hist::lowest_in(256) == 256);
  CHECK(hist::highest_in(256) == 257);
  // 1000: bit width 10, width 4, 1000 >> 2 = 250 -> bucket 2 * 128 + 250 = 506 = [1000, 1003].
  CHECK(hist::index_of(1000) == 506);
  CHECK(hist::lowest_in(506) == 1000);
  CHECK(hist::highest_in(506) == 1003);
  CHECK(hist::index_of(1003) == 506);
  CHECK(hist::index_of(1004) == 507);
  // 10 s = 1e10 ns: bit width 34, width 2^26, 1e10 >> 26 = 149 -> bucket 26 * 128 + 149 = 3477.
  CHECK(hist::index_of(10'000'000'000) == 3477);
  CHECK(hist::kBuckets == 3478);
}

TEST_CASE("every bucket: contiguous, and no wider than 1/128 of its lowest value") {
  for (std::size_t i = 0; i + 1 < hist::kBuckets; ++i) {
    const TimeNs lo = hist::lowest_in(i);
    const TimeNs hi = hist::highest_in(i);
    REQUIRE(hist::index_of(lo) == i);
    REQUIRE(hist::index_of(hi) == i);
    REQUIRE(hist::lowest_in(i + 1) == hi + 1);
    if (i >= 256)
      REQUIRE((hi - lo + 1) * 128 <= lo);  // the documented relative error
    else
      REQUIRE(hi == lo);
  }
}

namespace {
// Nearest rank on the sorted samples, the definition the header states.
TimeNs sorted_percentile(const std::vector<TimeNs>& sorted, std::uint64_t ppm) {
  const std::uint64_t n = sorted.size();
  std::uint64_t rank = (ppm * n + 999'999) / 1'000'000;
  if (rank == 0) rank = 1;
  return sorted[rank - 1];
}
}  // namespace

TEST_CASE("percentiles match the sorted samples within the bucket error") {
  std::mt19937_64 rng(12345);
  // Log-uniform over 1 ns .. 10 s, so every bucket range is exercised.
  std::uniform_real_distribution<double> log10v(0.0, 10.0);
  std::vector<TimeNs> values(200'000);
  LatencyHistogram h;
  for (TimeNs& v : values) {
    v = static_cast<TimeNs>(std::pow(10.0, log10v(rng)));
    h.record(v);
  }
  std::sort(values.begin(), values.end());
  const HistogramSnapshot s = h.snapshot();
  CHECK(s.count == values.size());
  CHECK(s.min_ns == values.front());
  CHECK(s.max_ns == values.back());
  double sum = 0;
  for (TimeNs v : values) sum += static_cast<double>(v);
  CHECK(s.mean_ns == doctest::Approx(sum / static_cast<double>(values.size())).epsilon(1e-12));
  for (double p : {0.0, 1.0, 10.0, 50.0, 90.0, 99.0, 99.9, 99.99, 100.0}) {
    CAPTURE(p);
    const TimeNs truth =
        sorted_percentile(values, static_cast<std::uint64_t>(std::llround(p * 1e4)));
    const TimeNs got = s.percentile(p);
    CAPTURE(truth);
    CAPTURE(got);
    // The reported value is the highest of the true sample's bucket (capped at the exact max):
    // never below the sample, and below it by less than one bucket width <= truth / 128.
    CHECK(got >= truth);
    CHECK(static_cast<double>(got - truth) < static_cast<double>(truth) * hist::kRelativeError);
  }
  CHECK(s.percentile(100.0) == values.back());  // the cap makes the top percentile exact
}

TEST_CASE("percentiles of small hand-made samples") {
  LatencyHistogram h;
  CHECK(h.snapshot().count == 0);
  CHECK(h.snapshot().p50() == 0);                 // empty: 0
  for (TimeNs v : {10, 20, 30, 40}) h.record(v);  // exact buckets below 256
  const HistogramSnapshot s = h.snapshot();
  CHECK(s.p50() == 20);              // rank ceil(0.5 * 4) = 2
  CHECK(s.percentile(50.01) == 30);  // rank ceil(2.0004) = 3
  CHECK(s.p99() == 40);              // rank 4
  CHECK(s.percentile(0.0) == 10);    // rank 1 at least
  CHECK(s.mean_ns == 25.0);
}

TEST_CASE("p99.9 of 1000 samples is rank 999, not 1000") {
  // In binary, 99.9 / 100 * 1000 = 999.0000000000001, whose ceiling is 1000: a float rank would
  // report the maximum. The nearest rank is ceil(0.999 * 1000) = 999.
  LatencyHistogram h;
  for (int i = 0; i < 998; ++i) h.record(0);
  h.record(1);  // rank 999
  h.record(2);  // rank 1000
  const HistogramSnapshot s = h.snapshot();
  REQUIRE(s.count == 1000);
  CHECK(s.p999() == 1);
  CHECK(s.percentile(100.0) == 2);
}

TEST_CASE("out-of-range samples are clamped and counted; min and max stay exact") {
  LatencyHistogram h;
  h.record(-5);
  h.record(20'000'000'000);  // 20 s, above the 10 s range
  h.record(100);
  const HistogramSnapshot s = h.snapshot();
  CHECK(s.count == 3);
  CHECK(s.out_of_range == 2);
  CHECK(s.min_ns == -5);
  CHECK(s.max_ns == 20'000'000'000);
  CHECK(s.percentile(0.0) == 0);  // -5 recorded as 0
  CHECK(s.p50() == 100);
  CHECK(s.percentile(100.0) == hist::highest_in(hist::kBuckets - 1));  // 20 s in the top bucket
}

TEST_CASE("JSON export, written out by hand") {
  LatencyHistogram h;
  h.record(5);
  h.record(5);
  h.record(300);  // bucket [300, 301]
  // count 3; mean 310 / 3 = 103.3; p50 rank 2 -> 5; p99, p99.9 rank 3 -> 301 capped at max 300.
  CHECK(pi2rh::rt::to_json(h.snapshot(), "est\"q") ==
        "{\"name\":\"est\\\"q\",\"unit\":\"ns\",\"count\":3,\"min\":5,\"max\":300,\"mean\":103.3,"
        "\"p50\":5,\"p99\":300,\"p999\":300,\"out_of_range\":0,\"relative_error\":0.0078125,"
        "\"buckets\":[[5,5,2],[300,301,1]]}");
}

// A reader snapshots while the writer records (run under ThreadSanitizer in CI): counts only
// grow from one snapshot to the next, and what a snapshot counts lies within its [min, max].
TEST_CASE("histogram stress: snapshots while the writer records") {
  constexpr int kRecords = 1'000'000;
  // On the heap: ThreadSanitizer can miss races on a stack object captured by reference.
  auto owner = std::make_unique<LatencyHistogram>();
  LatencyHistogram& h = *owner;
  std::atomic<bool> done{false};
  int shrank = 0;
  int outside = 0;
  std::atomic<int> snapshots{0};  // relaxed: paces the writer (see latest_test.cc)
  std::thread reader([&] {
    HistogramSnapshot prev;
    HistogramSnapshot s;
    for (;;) {
      const bool finished = done.load(std::memory_order_acquire);
      h.snapshot(s);
      snapshots.store(snapshots.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      if (s.count < prev.count) ++shrank;
      for (std::size_t i = 0; i < hist::kBuckets; ++i) {
        if (s.counts[i] < prev.counts[i]) ++shrank;
      }
      if (s.count > 0 && (s.p50() < s.min_ns || s.p999() > s.max_ns)) ++outside;
      prev = s;
      if (finished) break;
      std::this_thread::yield();
    }
  });
  for (TimeNs i = 0; i < kRecords; ++i) {
    h.record(1 + (i * 7919) % 5'000'000);
    if (i % 10'000 == 0) {  // >= 100 snapshots overlap the recording
      const auto want = static_cast<int>(i / 10'000);
      while (snapshots.load(std::memory_order_relaxed) < want) std::this_thread::yield();
    }
  }
  done.store(true, std::memory_order_release);
  reader.join();
  CHECK(shrank == 0);
  CHECK(outside == 0);
  CHECK(snapshots.load() >= kRecords / 10'000);
  CHECK(h.snapshot().count == static_cast<std::uint64_t>(kRecords));
}
