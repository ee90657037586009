// Simulated motion capture: samples the truth at rate_hz, adds Gaussian noise to position and to
// each Euler angle, and delivers each frame latency (+ jitter) later. Frames can be lost (dropouts)
// or marked occluded. Angles come out wrapped to (-pi, pi], as a mocap system reports them.
//
// measured_ns is the capture instant (the sim sample at which the truth was taken), arrival_ns the
// instant the frame reaches the station. Arrival order equals capture order (a single LAN hop does
// not reorder): jitter never makes a frame overtake the previous one.
//
// Pure and allocation-free after configure(): a fixed-capacity FIFO holds frames in flight; when it
// is full the oldest is discarded and counted.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/mocap.h"
#include "core/status.h"
#include "core/time.h"
#include "core/types.h"
#include "sim/sim_random.h"

namespace pi2rh {

// A window of simulated time [start_s, start_s + duration_s) in which a fault acts on the frames
// captured; duration 0 (the default): never.
struct MocapFaultWindow {
  double start_s = 0.0;
  double duration_s = 0.0;
  bool contains(TimeNs t_ns) const {
    const double t = static_cast<double>(t_ns) * 1e-9;
    return duration_s > 0.0 && t >= start_s && t < start_s + duration_s;
  }
};

// Injected faults (the PX4 taxonomy, realtime.md §7: off, stuck, delayed, garbage), each on the
// frames captured inside its window:
//   dropout  the frames are lost (counted in frames_dropped())
//   freeze   the frames repeat the pose of the last frame delivered before the window exactly
//            (fresh frame numbers and stamps, no new noise): a stuck tracker
//   delay    the frames arrive delay_ms later than they otherwise would, still in capture order
//            (frames after the window wait behind them); their measured_ns is the true capture
//   noise    extra Gaussian position noise of std noise_position_m (a marker swap or reflections;
//            drawn from its own stream, so other draws do not shift)
struct MocapFaults {
  MocapFaultWindow dropout;
  MocapFaultWindow freeze;
  MocapFaultWindow delay;
  double delay_ms = 0.0;
  MocapFaultWindow noise;
  double noise_position_m = 0.0;
};

struct MocapSimConfig {
  double rate_hz = 100.0;  // Vicon/OptiTrack streams are typically 100-120 Hz (mocap-udp.md §2.1)
  // mocap-udp.md gives no accuracy figures; sub-millimetre and ~1 mrad are assumed.
  double position_noise_m = 0.0005;   // per-axis std
  double attitude_noise_rad = 0.001;  // per-angle std
  // Capture-to-station latency. The UDP stream carries no timestamp (mocap-udp.md §2.2); 6 ms is
  // assumed, below Crazyswarm's 8-23 ms mocap-to-onboard figure (crazyflie-protocol.md §10), which
  // also includes the radio.
  double latency_ms = 6.0;
  double jitter_ms = 0.0;              // extra latency, uniform on [0, jitter_ms]
  double dropout_probability = 0.0;    // chance that a captured frame starts a dropout
  int dropout_burst_frames = 1;        // frames lost per dropout (this one and the next ones)
  double occlusion_probability = 0.0;  // chance that a delivered frame has occluded = true
  int queue_capacity = 64;  // frames in flight; must exceed rate_hz x (latency + jitter + delay)
  MocapFaults faults;

  std::string validate() const;
};

class MocapSim {
 public:
  Status configure(const MocapSimConfig& config);

  // Clears the queue and counters; the first capture happens at the first observe() at or after
  // start_ns, then every 1/rate_hz on the ideal schedule start_ns + k / rate_hz.
  void reset(std::uint64_t seed, TimeNs start_ns = 0);

  // Call at the simulation rate (at least rate_hz) with the true state at now_ns. Captures a frame
  // when one is due; a capture instant is the first call at or after its scheduled time. Its frame
  // number is its slot on the schedule, so slots stepped over (a caller slower than rate_hz)
  // leave gaps in the numbers, as lost frames do in a real stream.
  void observe(TimeNs now_ns, const State& truth) noexcept;
  // The scheduled time of the next capture (a caller that can step its truth there captures
  // exactly on the schedule).
  TimeNs next_due_ns() const noexcept;

  // Oldest frame whose arrival_ns <= now_ns into *out; false when none has arrived.
  bool pop_arrived(TimeNs now_ns, MocapFrame* out) noexcept;

  std::uint64_t frames_captured() const { return captured_; }      // including lost ones
  std::uint64_t frames_dropped() const { return dropped_; }        // lost to dropouts
  std::uint64_t frames_frozen() const { return frozen_; }          // sent with a frozen pose
  std::uint64_t frames_delayed() const { return delayed_; }        // held back by a delay fault
  std::uint64_t frames_overflowed() const { return overflowed_; }  // discarded, queue full
  int frames_in_flight() const { return count_; }
  const MocapSimConfig& config() const { return cfg_; }

 private:
  MocapSimConfig cfg_;
  bool configured_ = false;
  std::vector<MocapFrame> ring_;
  int head_ = 0;
  int count_ = 0;
  TimeNs start_ns_ = 0;
  std::int64_t next_index_ = 0;
  TimeNs last_arrival_ns_ = 0;
  int burst_left_ = 0;
  std::uint64_t captured_ = 0;
  std::uint64_t dropped_ = 0;
  std::uint64_t overflowed_ = 0;
  std::uint64_t frozen_ = 0;
  std::uint64_t delayed_ = 0;
  bool have_last_ = false;  // the last frame delivered (a freeze repeats it)
  double frozen_pos_[3] = {};
  double frozen_att_[3] = {};
  SimRng rng_noise_;
  SimRng rng_events_;
  SimRng rng_fault_;
};

}  // namespace pi2rh
