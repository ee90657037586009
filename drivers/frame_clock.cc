#include "drivers/frame_clock.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace pi2rh {

std::string FrameClockConfig::validate() const {
  std::ostringstream e;
  // Tracker streams at up to 2 kHz (mocap-udp.md §2.1).
  if (!(rate_hz == 0.0 || (rate_hz >= 1.0 && rate_hz <= 2000.0)))
    e << "rate_hz must be 0 (off) or in [1, 2000]; ";
  if (!(drift_ppm >= 0.0 && drift_ppm <= 1e5)) e << "drift_ppm must be in [0, 100000]; ";
  if (!(max_lag_ms > 0.0 && max_lag_ms <= 10000.0)) e << "max_lag_ms must be in (0, 10000]; ";
  if (!(lag_frames >= 1 && lag_frames <= 1000)) e << "lag_frames must be in [1, 1000]; ";
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

FrameClock::FrameClock(const FrameClockConfig& config) noexcept
    : config_(config), period_ns_(config.rate_hz > 0.0 ? 1e9 / config.rate_hz : 0.0) {}

void FrameClock::reset() noexcept {
  anchored_ = false;
  lagging_ = 0;
}

TimeNs FrameClock::stamp(std::int64_t index, TimeNs arrival_ns) noexcept {
  if (!enabled()) return arrival_ns;
  if (!anchored_ || index < last_index_) {
    anchored_ = true;
    anchor_index_ = last_index_ = index;
    anchor_ns_ = arrival_ns;
    base_ns_ = 0.0;
    lagging_ = 0;
    return arrival_ns;
  }
  const double k = static_cast<double>(index - anchor_index_) * period_ns_;
  const double rel = static_cast<double>(arrival_ns - anchor_ns_) - k;
  const double rise =
      config_.drift_ppm * 1e-6 * static_cast<double>(index - last_index_) * period_ns_;
  base_ns_ = std::min(rel, base_ns_ + rise);
  last_index_ = index;
  const double delay = rel - base_ns_;  // >= 0
  if (delay > config_.max_lag_ms * 1e6) {
    if (++lagging_ >= config_.lag_frames) {
      // The clock disagrees with the stream: start again from this frame.
      ++reanchors_;
      anchor_index_ = index;
      anchor_ns_ = arrival_ns;
      base_ns_ = 0.0;
      lagging_ = 0;
      return arrival_ns;
    }
  } else {
    lagging_ = 0;
  }
  const auto d = static_cast<TimeNs>(std::llround(delay));
  max_delay_ns_ = std::max(max_delay_ns_, d);
  return arrival_ns - d;
}

}  // namespace pi2rh
