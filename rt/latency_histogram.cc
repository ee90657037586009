#include "rt/latency_histogram.h"

#include <cmath>
#include <cstdio>

namespace pi2rh::rt {

void LatencyHistogram::snapshot(HistogramSnapshot& out) const noexcept {
  out.count = 0;
  for (std::size_t i = 0; i < hist::kBuckets; ++i) {
    out.counts[i] = counts_[i].load(std::memory_order_acquire);
    out.count += out.counts[i];
  }
  out.out_of_range = out_of_range_.load(std::memory_order_relaxed);
  if (out.count == 0) {
    out.min_ns = out.max_ns = 0;
    out.mean_ns = 0.0;
    return;
  }
  out.min_ns = min_.load(std::memory_order_relaxed);
  out.max_ns = max_.load(std::memory_order_relaxed);
  out.mean_ns =
      static_cast<double>(sum_.load(std::memory_order_relaxed)) / static_cast<double>(out.count);
}

TimeNs HistogramSnapshot::percentile(double p) const noexcept {
  if (count == 0) return 0;
  // Rank in parts per million, so that e.g. 99.9 % of 1000 samples is rank 999 exactly rather
  // than whatever 0.999 * 1000 rounds to in binary.
  const double clamped = std::fmin(100.0, std::fmax(0.0, p));
  const auto ppm = static_cast<unsigned __int128>(std::llround(clamped * 1e4));
  auto rank = static_cast<std::uint64_t>((ppm * count + 999'999) / 1'000'000);
  if (rank == 0) rank = 1;
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < hist::kBuckets; ++i) {
    seen += counts[i];
    if (seen >= rank) return std::min(hist::highest_in(i), max_ns);
  }
  return max_ns;
}

namespace {

void append_escaped(std::string& out, std::string_view s) {
  for (char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += ch;
    }
  }
}

}  // namespace

std::string to_json(const HistogramSnapshot& s, std::string_view name) {
  std::string out = "{\"name\":\"";
  append_escaped(out, name);
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "\",\"unit\":\"ns\",\"count\":%llu,\"min\":%lld,\"max\":%lld,\"mean\":%.1f,"
                "\"p50\":%lld,\"p99\":%lld,\"p999\":%lld,\"out_of_range\":%llu,"
                "\"relative_error\":%.7f,\"buckets\":[",
                static_cast<unsigned long long>(s.count), static_cast<long long>(s.min_ns),
                static_cast<long long>(s.max_ns), s.mean_ns, static_cast<long long>(s.p50()),
                static_cast<long long>(s.p99()), static_cast<long long>(s.p999()),
                static_cast<unsigned long long>(s.out_of_range), hist::kRelativeError);
  out += buf;
  bool first = true;
  for (std::size_t i = 0; i < hist::kBuckets; ++i) {
    if (s.counts[i] == 0) continue;
    std::snprintf(buf, sizeof buf, "%s[%lld,%lld,%llu]", first ? "" : ",",
                  static_cast<long long>(hist::lowest_in(i)),
                  static_cast<long long>(hist::highest_in(i)),
                  static_cast<unsigned long long>(s.counts[i]));
    out += buf;
    first = false;
  }
  out += "]}";
  return out;
}

}  // namespace pi2rh::rt
