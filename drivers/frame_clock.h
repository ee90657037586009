// Capture instants of a mocap stream from its frame numbers, free of the arrival jitter.
//
// The Vicon UDP object stream carries a frame number and no time (mocap-udp.md §2.2): receivers
// stamp a frame when it arrives, and "the frame period comes from the configured Tracker rate".
// Frames are captured on the cameras' clock, one period apart, while their arrival carries every
// scheduling and network delay on the way. Stamped at arrival, a frame that sat 5 ms in a queue
// looks 5 ms younger than it is; at 3 m/s that is 15 mm of apparent jump, 30 times the mocap
// noise, and an estimator that checks its innovations (estimation/mocap_estimator.h) reads a run
// of them as divergence. Seen on this project's VM in `pi2rh fly`: arrival intervals of 6-15.5 ms
// for a 10 ms stream during a busy second, and the estimator's divergence check landing a vehicle
// that flew fine.
//
// The clock: frame k (counted from the stream's start, gaps included) was captured at
// c0 + k P. Its arrival a_k = c0 + k P + L + d_k with L the undelayed latency and d_k >= 0 the
// delay on top. So a_k - k P = (c0 + L) + d_k, and the least of these over recent frames is the
// undelayed base c0 + L. stamp(k) = base + k P is the arrival an undelayed frame k would have had;
// subtracting the latency L gives its capture instant.
// Tracking the least value: base_k = min(a_k - k P, base_{k-1} + drift (k - k_prev) P). The drift
// allowance lets the base rise slowly, so a stream whose true period is a little longer than P
// (crystal error: tens of ppm) is followed, and so is a latency that grows; a shorter true period
// makes a_k - k P fall, which the min follows at once.
// A frame that arrives more than max_lag_ms after its stamp is either really late (a delay burst:
// the stamp is right, and the estimator sees how old the frame is) or the clock is wrong (the
// configured rate is too high, or the latency jumped). lag_frames such frames in a row re-anchor
// the clock at the newest frame (counted: a stream whose rate disagrees with the config
// re-anchors again and again, which the station reports).
//
// Pure: no clocks, sockets or threads; noexcept and allocation-free. One owner.
#pragma once

#include <cstdint>
#include <string>

#include "core/time.h"

namespace pi2rh {

struct FrameClockConfig {
  double rate_hz = 0.0;  // the stream's frame rate (Tracker's requested frame rate); 0: off
  // How fast the base may rise: 1000 ppm = 1 ms a second, ten times a quartz crystal's error.
  double drift_ppm = 1000.0;
  // A frame this much later than its stamp counts as lagging; lag_frames of them in a row
  // re-anchor. 100 ms is twice the estimator's staleness limit: a delay that long has already
  // made the estimate stale, so the supervisor acts on it whatever the stamps say.
  double max_lag_ms = 100.0;
  int lag_frames = 5;

  std::string validate() const;  // empty when valid
};

class FrameClock {
 public:
  explicit FrameClock(const FrameClockConfig& config = {}) noexcept;

  bool enabled() const noexcept { return period_ns_ > 0.0; }
  // Forgets the stream (its start, a restart): the next frame anchors the clock.
  void reset() noexcept;
  // Frame `index` (frames since the stream's start, gaps counted, non-decreasing) arrived at
  // arrival_ns: the arrival it would have had without delay (<= arrival_ns). Disabled: arrival_ns.
  TimeNs stamp(std::int64_t index, TimeNs arrival_ns) noexcept;

  std::uint64_t reanchors() const noexcept { return reanchors_; }
  // Largest delay seen (arrival - stamp), in ns; like reanchors(), kept across reset().
  TimeNs max_delay_ns() const noexcept { return max_delay_ns_; }

 private:
  FrameClockConfig config_;
  double period_ns_ = 0.0;
  bool anchored_ = false;
  std::int64_t anchor_index_ = 0;  // index of the anchoring frame: k counts from here
  TimeNs anchor_ns_ = 0;           // its arrival: base values are kept relative to it
  double base_ns_ = 0.0;           // the undelayed base, relative to anchor_ns_
  std::int64_t last_index_ = 0;
  int lagging_ = 0;
  std::uint64_t reanchors_ = 0;
  TimeNs max_delay_ns_ = 0;
};

}  // namespace pi2rh
