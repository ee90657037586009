// Mocap -> full state, with latency compensation.
//
// Filtering: six independent constant-acceleration Kalman filters (white-jerk process noise), one
// per world position axis and one per Euler angle, updated at each frame's measured_ns. Angle
// innovations are wrapped to (-pi, pi], so yaw crossing +-pi is handled and the angle states stay
// continuous. Body rates come from the filtered Euler-angle rates through the inverse of the Z-Y-X
// kinematics (models/rigid_body.h euler_rates). Constant acceleration rather than constant
// velocity: on the excitation flights of sim/excitation_flight.h (100 Hz mocap, 0.5 mm / 1 mrad)
// each CV tuning tried gave >= 30 % more velocity error at no better rate error, and the
// acceleration states are a ready learning target.
//
// Latency compensation: estimate(now) starts from the filtered state at the last measurement and
// integrates the analytic model (QuadParams: r_dot = k (r_cmd - r), m a = R e3 F - m g e3; RK4 in
// double) to now under the commands recorded with on_command(), each holding from its applied_ns
// until the next. Where no command is known yet it extrapolates with the filter's own velocity,
// acceleration and rates.
//
// Health (the supervisor's estimator checks, realtime.md §3.6, PX4's "stuck" and "wrong" failure
// types, §7):
//   frozen     a frame whose pose is bit-identical to the previous one is a stuck tracker (real
//              mocap noise never repeats a double exactly); frozen() while the last freeze_frames
//              frames were all such repeats. The frames are still fused (valid() does not change:
//              a test that feeds noise-free frames is not a stuck tracker), so a caller that flies
//              on the estimate must check frozen() (the commander does).
//   diverged   each frame's normalized innovation squared nu^2 / (P_pred + R), the largest of the
//              three position filters, against innovation_gate; diverged() while at least
//              divergence_frames of the last 10 frames exceeded it. On five realistic paper-task
//              flights the position NIS has a median of 2.4 and never exceeds 45 (a 3 cm noise
//              burst gives ~10^3); the attitude filters are left out because fast rotations put
//              their NIS above 10^3 in healthy flight (the constant-acceleration model lags an
//              angular jerk). Frames over the gate are not fused, up to max_gated_run in a
//              row (an isolated late or corrupt frame); the next one over it is fused again, so
//              that the filter gets back onto a vehicle that really moved. Gated frames count
//              towards diverged() like fused outliers.
//
// Output frame and units: State of core/types.h; yaw wrapped to (-pi, pi].
// Real-time: on_frame(), on_command(), estimate() and valid() are noexcept, bounded and never
// allocate (no allocation at all after construction). Not thread-safe: one owner thread.
#pragma once

#include <bit>
#include <cstdint>
#include <string>

#include "core/mocap.h"
#include "core/status.h"
#include "core/time.h"
#include "core/types.h"
#include "models/quad_params.h"

namespace pi2rh {

struct MocapEstimatorConfig {
  double position_noise_m = 0.0005;   // mocap position std per axis (sim/mocap_sim.h default)
  double attitude_noise_rad = 0.001;  // mocap Euler-angle std
  // White-jerk spectral densities of the CA filters, tuned (minimum RMS error) on excitation
  // flights of the default TruthSim seen by the default MocapSim: ~0.02 m/s, ~0.08 rad/s RMS.
  double position_jerk_psd = 20.0;   // (m/s^3)^2 / Hz
  double attitude_jerk_psd = 300.0;  // (rad/s^3)^2 / Hz
  int min_frames = 10;               // frames since (re)start before the estimate is valid
  double stale_timeout_ms = 50.0;    // invalid when the last measurement is older than this
  double restart_gap_ms = 200.0;     // a frame after a longer gap restarts the filters
  bool compensate_latency = true;    // false: estimate() returns the state at the last measurement
  double prediction_step_ms = 1.0;   // RK4 step of the forward prediction
  int freeze_frames = 3;             // repeated frames in a row that make frozen() true
  // Position NIS gate: 10^2, a 10-sigma innovation, twice the largest seen in healthy flight
  // (above).
  double innovation_gate = 100.0;
  int divergence_frames = 5;  // of the last 10 frames over the gate: diverged()
  // Up to this many frames in a row over the gate are not fused (frames_gated()): a single late or
  // corrupt frame (a 15 ms scheduling hiccup of the sender at 4 m/s is a 6 cm jump, seen on this
  // project's VM in the real-time shell) does not pull the filter, and the good frames after it do
  // not look like outliers against a pulled filter. A longer run is fused again, so the filter
  // follows a vehicle that really moved (and diverged() judges the run). 0: fuse every frame.
  int max_gated_run = 2;

  std::string validate() const;
};

class MocapEstimator {
 public:
  static constexpr int kCommandHistory = 64;    // at 50-500 Hz commands: 128-1280 ms of history
  static constexpr int kDivergenceWindow = 10;  // frames the divergence check looks back over

  Status configure(const MocapEstimatorConfig& config, const QuadParams& params);
  // Forgets frames and commands; counters to zero.
  void reset() noexcept;

  // Occluded, non-finite and not-newer-than-the-last frames are counted and ignored.
  void on_frame(const MocapFrame& frame) noexcept;
  // applied_ns: when the command takes effect on the vehicle. Must be non-decreasing (an older one
  // is counted and ignored; an equal one replaces the last).
  void on_command(TimeNs applied_ns, const Control& cmd) noexcept;

  // Writes the state at now_ns into *out whenever the filters are running (at most
  // stale_timeout_ms past the last measurement: beyond that the prediction stops there) and returns
  // valid(now_ns). Leaves *out untouched and returns false before the first frame.
  bool estimate(TimeNs now_ns, State* out) const noexcept;
  // The states at n instants (any order, n <= kMaxInstants) in one forward pass: each as
  // estimate() gives it, except that the RK4 steps restart at every earlier instant (a step split
  // in two: differences far below the model's own error). False (nothing written) before the
  // first frame, like estimate().
  static constexpr int kMaxInstants = 8;
  bool estimate_at(const TimeNs* times_ns, int n, State* out) const noexcept;
  // Enough frames since the (re)start and the last measurement no older than stale_timeout_ms.
  bool valid(TimeNs now_ns) const noexcept;

  bool running() const { return running_; }
  TimeNs last_measured_ns() const { return last_ns_; }
  // Filtered world acceleration at the last measurement (m/s^2), e.g. as a learning target.
  void acceleration_m_s2(double out[3]) const noexcept;

  std::uint64_t frames_used() const { return frames_used_; }
  std::uint64_t frames_occluded() const { return frames_occluded_; }
  std::uint64_t frames_rejected() const { return frames_rejected_; }  // old or non-finite
  std::uint64_t restarts() const { return restarts_; }
  std::uint64_t commands_rejected() const { return commands_rejected_; }
  std::uint64_t frames_frozen() const { return frames_frozen_; }    // exact repeats
  std::uint64_t frames_outlier() const { return frames_outlier_; }  // NIS over the gate
  std::uint64_t frames_gated() const { return frames_gated_; }      // ... and not fused for it
  bool frozen() const noexcept { return repeats_ >= cfg_.freeze_frames; }
  bool diverged() const noexcept {
    return std::popcount(static_cast<unsigned>(outlier_bits_)) >= cfg_.divergence_frames;
  }
  double last_nis() const noexcept { return last_nis_; }  // largest NIS of the last frame judged

 private:
  struct Axis {  // constant-acceleration Kalman filter: value, rate, acceleration
    double x[3] = {};
    double p[3][3] = {};
  };
  struct Command {
    TimeNs applied_ns = 0;
    Control u;
  };

  void start(const MocapFrame& f) noexcept;
  void filtered_state(State* s) const noexcept;
  void predict(TimeNs from_ns, TimeNs to_ns, State* s) const noexcept;
  const Command& command(int i) const { return cmds_[(cmd_head_ + i) % kCommandHistory]; }

  MocapEstimatorConfig cfg_;
  QuadParams params_;
  bool configured_ = false;

  bool running_ = false;
  TimeNs last_ns_ = 0;
  int frames_since_start_ = 0;
  Axis pos_[3] = {};
  Axis att_[3] = {};

  Command cmds_[kCommandHistory] = {};
  int cmd_head_ = 0;  // oldest
  int cmd_count_ = 0;

  std::uint64_t frames_used_ = 0;
  std::uint64_t frames_occluded_ = 0;
  std::uint64_t frames_rejected_ = 0;
  std::uint64_t restarts_ = 0;
  std::uint64_t commands_rejected_ = 0;
  std::uint64_t frames_frozen_ = 0;
  std::uint64_t frames_outlier_ = 0;
  std::uint64_t frames_gated_ = 0;
  int gated_run_ = 0;  // frames in a row not fused for the gate
  int repeats_ = 0;
  std::uint16_t outlier_bits_ = 0;  // bit k: the frame k frames ago was over the gate
  double last_nis_ = 0.0;
  double last_pose_[6] = {};
};

}  // namespace pi2rh
