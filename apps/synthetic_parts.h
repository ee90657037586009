// In-process stand-ins for the mocap system and the radio, for `pi2rh bench pipeline`: the
// pipeline's own cost measured without sockets. SyntheticMocap hands out frames of a body held
// still at a pose, at a fixed rate, stamped like the Vicon receiver (arrival = now, measured =
// arrival - latency); InstantLink acknowledges every packet at once. Both are real-time safe
// (noexcept paths, no allocation) and belong to one thread each.
#pragma once

#include <time.h>

#include <atomic>

#include "drivers/link.h"
#include "drivers/mocap_source.h"
#include "rt/periodic_timer.h"

namespace pi2rh {

class SyntheticMocap final : public MocapSource {
 public:
  SyntheticMocap(double rate_hz, const double position_m[3], TimeNs latency_ns)
      : period_(static_cast<TimeNs>(1e9 / rate_hz)), latency_(latency_ns) {
    for (int i = 0; i < 3; ++i) p_[i] = position_m[i];
  }
  Status receive(MocapFrame& f, TimeNs timeout_ns) noexcept override {
    const TimeNs now = rt::monotonic_now_ns();
    if (next_ == 0 || next_ < now - period_) next_ = now;
    const TimeNs wake = next_ > now + timeout_ns ? now + timeout_ns : next_;
    const timespec ts{static_cast<time_t>(wake / kNsPerS), static_cast<long>(wake % kNsPerS)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
    }
    if (wake != next_) return Status::kTimeout;
    f = MocapFrame{};
    f.arrival_ns = rt::monotonic_now_ns();
    f.measured_ns = f.arrival_ns - latency_;
    f.frame_number = ++number_;
    for (int i = 0; i < 3; ++i) f.position_m[i] = p_[i];
    next_ += period_;
    stats_.datagrams = stats_.frames = number_;
    return Status::kOk;
  }
  MocapRxStats stats() const noexcept override { return stats_; }

 private:
  TimeNs period_, latency_;
  double p_[3];
  TimeNs next_ = 0;
  std::uint32_t number_ = 0;
  MocapRxStats stats_;
};

class InstantLink final : public Link {
 public:
  Status send(const CrtpPacket&, LinkResult& r, TimeNs now_ns) noexcept override {
    r = LinkResult{};
    r.acked = true;
    ++stats_.sent;
    ++stats_.acked;
    stats_.ack_rate = 1.0;
    stats_.rssi_dbm = -40.0;
    stats_.last_ack_ns = now_ns;
    return Status::kOk;
  }
  LinkStats stats() const override { return stats_; }

 private:
  LinkStats stats_;
};

}  // namespace pi2rh
