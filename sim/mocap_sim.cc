#include "sim/mocap_sim.h"

#include <cmath>
#include <cstdio>
#include <utility>

#include "core/range_check.h"

namespace pi2rh {
namespace {

constexpr std::uint64_t kStreamNoise = 11;
constexpr std::uint64_t kStreamEvents = 12;
constexpr std::uint64_t kStreamFault = 13;

std::string window_error(const char* key, const MocapFaultWindow& w) {
  // Any time of a trial (the longest task runs 120 s); a fault of up to 100 s.
  if (std::string e = in_range(key, w.start_s, 0.0, 10000.0, "s (start)"); !e.empty()) return e;
  return in_range(key, w.duration_s, 0.0, 100.0, "s (duration)");
}
constexpr double kPi = 3.14159265358979323846;

double wrap_pi(double a) {
  a = std::remainder(a, 2.0 * kPi);  // [-pi, pi]
  return a <= -kPi ? a + 2.0 * kPi : a;
}

}  // namespace

std::string MocapSimConfig::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // 100-300 Hz is what deployments report (mocap-udp.md §2.1); 1 kHz is the firmware's main loop
  // and above any of them; below 1 Hz it is no longer a stream.
  check(in_range("rate_hz", rate_hz, 1.0, 1000.0, "Hz"));
  // 100x the assumed 0.5 mm / 1 mrad: worse than that is not motion capture.
  check(in_range("position_noise_m", position_noise_m, 0.0, 0.05, "m"));
  check(in_range("attitude_noise_rad", attitude_noise_rad, 0.0, 0.1, "rad"));
  // 500 ms: the worst client-side queueing reported (mocap-udp.md §2.2).
  check(in_range("latency_ms", latency_ms, 0.0, 500.0, "ms"));
  check(in_range("jitter_ms", jitter_ms, 0.0, 500.0, "ms"));
  check(in_range("dropout_probability", dropout_probability, 0.0, 1.0, ""));
  // A burst of up to 100 s at the highest rate.
  check(in_range("dropout_burst_frames", dropout_burst_frames, 1, 100000, "frames"));
  check(in_range("occlusion_probability", occlusion_probability, 0.0, 1.0, ""));
  // configure() allocates the queue: at most 64 Ki frames (a few MB). It must also hold every
  // frame in flight, rate_hz x (latency_ms + jitter_ms) / 1000, plus 2.
  check(in_range("queue_capacity", queue_capacity, 2, 65536, "frames"));
  check(window_error("faults.dropout", faults.dropout));
  check(window_error("faults.freeze", faults.freeze));
  check(window_error("faults.delay", faults.delay));
  check(window_error("faults.noise", faults.noise));
  // A delay of up to 2 s (4x the worst queueing of mocap-udp.md §2.2); noise up to 0.5 m.
  check(in_range("faults.delay_ms", faults.delay_ms, 0.0, 2000.0, "ms"));
  check(in_range("faults.noise_position_m", faults.noise_position_m, 0.0, 0.5, "m"));
  const double delay_ms = faults.delay.duration_s > 0.0 ? faults.delay_ms : 0.0;
  if (e.empty() && queue_capacity < rate_hz * (latency_ms + jitter_ms + delay_ms) * 1e-3 + 2.0) {
    e = "queue_capacity must be >= rate_hz x (latency_ms + jitter_ms + faults.delay_ms) / 1000 + 2 "
        "(the frames in flight)";
  }
  return e;
}

Status MocapSim::configure(const MocapSimConfig& config) {
  configured_ = false;
  if (!config.validate().empty()) return Status::kInvalidArgument;
  cfg_ = config;
  ring_.assign(static_cast<std::size_t>(cfg_.queue_capacity), MocapFrame{});
  configured_ = true;
  reset(0, 0);
  return Status::kOk;
}

void MocapSim::reset(std::uint64_t seed, TimeNs start_ns) {
  head_ = 0;
  count_ = 0;
  start_ns_ = start_ns;
  next_index_ = 0;
  last_arrival_ns_ = start_ns;
  burst_left_ = 0;
  captured_ = dropped_ = overflowed_ = frozen_ = delayed_ = 0;
  have_last_ = false;
  rng_noise_.seed(seed, kStreamNoise);
  rng_events_.seed(seed, kStreamEvents);
  rng_fault_.seed(seed, kStreamFault);
}

TimeNs MocapSim::next_due_ns() const noexcept {
  return start_ns_ +
         static_cast<TimeNs>(std::llround(static_cast<double>(next_index_) * 1e9 / cfg_.rate_hz));
}

void MocapSim::observe(TimeNs now_ns, const State& truth) noexcept {
  if (!configured_) return;
  const double period_ns = 1e9 / cfg_.rate_hz;
  const TimeNs due =
      start_ns_ + static_cast<TimeNs>(std::llround(static_cast<double>(next_index_) * period_ns));
  if (now_ns < due) return;
  // Skip schedule slots that the caller stepped over (called slower than rate_hz).
  const auto slot =
      static_cast<std::int64_t>(std::floor(static_cast<double>(now_ns - start_ns_) / period_ns));
  const std::int64_t taken = slot >= next_index_ ? slot : next_index_;
  next_index_ = taken + 1;

  ++captured_;
  // The frame number is the slot's, as the cameras count frames: a skipped slot is a gap.
  const auto number = static_cast<std::uint32_t>(taken);
  // Event draws happen for every frame, so noise draws do not depend on the dropout settings.
  const double u_drop = rng_events_.uniform();
  const double u_occl = rng_events_.uniform();
  const double u_jit = rng_events_.uniform();
  if (burst_left_ == 0 && u_drop < cfg_.dropout_probability)
    burst_left_ = cfg_.dropout_burst_frames;
  double noise[6];
  for (double& n : noise) n = rng_noise_.normal();
  const MocapFaults& fl = cfg_.faults;
  const bool frozen = fl.freeze.contains(now_ns) && have_last_;
  double extra[3] = {0.0, 0.0, 0.0};
  if (fl.noise.contains(now_ns)) {
    for (double& x : extra) x = fl.noise_position_m * rng_fault_.normal();
  }
  if (burst_left_ > 0) {
    --burst_left_;
    ++dropped_;
    return;
  }
  if (fl.dropout.contains(now_ns)) {
    ++dropped_;
    return;
  }

  MocapFrame f;
  f.measured_ns = now_ns;
  double lat_ms = cfg_.latency_ms + cfg_.jitter_ms * u_jit;
  if (fl.delay.contains(now_ns)) {
    lat_ms += fl.delay_ms;
    ++delayed_;
  }
  f.arrival_ns = now_ns + static_cast<TimeNs>(std::llround(lat_ms * 1e6));
  if (f.arrival_ns < last_arrival_ns_) f.arrival_ns = last_arrival_ns_;
  last_arrival_ns_ = f.arrival_ns;
  f.frame_number = number;
  f.occluded = u_occl < cfg_.occlusion_probability;
  if (frozen) {
    // A stuck tracker repeats its last output exactly: no noise.
    ++frozen_;
    f.occluded = false;
    for (int i = 0; i < 3; ++i) {
      f.position_m[i] = frozen_pos_[i];
      f.attitude_rad[i] = frozen_att_[i];
    }
  } else if (!f.occluded) {
    for (int i = 0; i < 3; ++i) {
      f.position_m[i] = truth[kPx + i] + cfg_.position_noise_m * noise[i] + extra[i];
      f.attitude_rad[i] = wrap_pi(truth[kRoll + i] + cfg_.attitude_noise_rad * noise[3 + i]);
    }
    for (int i = 0; i < 3; ++i) {
      frozen_pos_[i] = f.position_m[i];
      frozen_att_[i] = f.attitude_rad[i];
    }
    have_last_ = true;
  }

  if (count_ == cfg_.queue_capacity) {
    head_ = (head_ + 1) % cfg_.queue_capacity;
    --count_;
    ++overflowed_;
  }
  ring_[static_cast<std::size_t>((head_ + count_) % cfg_.queue_capacity)] = f;
  ++count_;
}

bool MocapSim::pop_arrived(TimeNs now_ns, MocapFrame* out) noexcept {
  if (count_ == 0 || out == nullptr) return false;
  const MocapFrame& f = ring_[static_cast<std::size_t>(head_)];
  if (f.arrival_ns > now_ns) return false;
  *out = f;
  head_ = (head_ + 1) % cfg_.queue_capacity;
  --count_;
  return true;
}

}  // namespace pi2rh
