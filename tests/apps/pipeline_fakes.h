// In-process stand-ins for the pipeline's parts (apps/pipeline.h), allocation-free so that the
// real-time tests can count the pipeline's own allocations: a mocap source that synthesizes frames
// of a body moving at constant velocity, a link that records (and decodes) every packet, a trivial
// encoder, an optimizer that returns a constant plan, and a sink that counts records.
#pragma once

#include <time.h>

#include <atomic>
#include <cstring>
#include <vector>

#include "apps/pipeline.h"
#include "rt/periodic_timer.h"

namespace pi2rh::test {

inline void sleep_until(TimeNs t) {
  const timespec ts{static_cast<time_t>(t / kNsPerS), static_cast<long>(t % kNsPerS)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
  }
}

// Frames at rate_hz of a body at p0 + v (measured - first measured), level, yaw 0. measured_ns =
// arrival - latency. pause(true) stops the stream (a dropout): receive() then times out.
class FakeMocap final : public MocapSource {
 public:
  FakeMocap(double rate_hz, const double p0[3], const double v[3], TimeNs latency_ns)
      : period_(static_cast<TimeNs>(1e9 / rate_hz)), latency_(latency_ns) {
    for (int i = 0; i < 3; ++i) {
      p0_[i] = p0[i];
      v_[i] = v[i];
    }
  }
  Status receive(MocapFrame& f, TimeNs timeout_ns) override {
    const TimeNs now = rt::monotonic_now_ns();
    if (paused_.load()) {
      sleep_until(now + std::min<TimeNs>(timeout_ns, 5 * kNsPerMs));
      next_ = 0;
      return Status::kTimeout;
    }
    if (next_ == 0 || next_ < now - period_) next_ = now;  // start, or resync after a pause
    if (next_ > now + timeout_ns) {
      sleep_until(now + timeout_ns);
      return Status::kTimeout;
    }
    sleep_until(next_);
    f = MocapFrame{};
    f.arrival_ns = rt::monotonic_now_ns();
    f.measured_ns = f.arrival_ns - latency_;
    if (t_base_ == 0) t_base_ = f.measured_ns;
    f.frame_number = ++number_;
    const double dt = static_cast<double>(f.measured_ns - t_base_) * 1e-9;
    for (int i = 0; i < 3; ++i) f.position_m[i] = p0_[i] + v_[i] * dt;
    next_ += period_;
    delivered_.fetch_add(1);
    return Status::kOk;
  }
  MocapRxStats stats() const override {
    MocapRxStats s;
    s.frames = delivered_.load();
    s.datagrams = s.frames;
    return s;
  }
  void pause(bool p) { paused_.store(p); }
  // The body's position at time t (valid once the first frame is out).
  double position(int axis, TimeNs t) const {
    return p0_[axis] + v_[axis] * static_cast<double>(t - t_base_) * 1e-9;
  }
  std::uint64_t delivered() const { return delivered_.load(); }

 private:
  TimeNs period_, latency_;
  double p0_[3], v_[3];
  TimeNs next_ = 0, t_base_ = 0;
  std::uint32_t number_ = 0;
  std::atomic<bool> paused_{false};
  std::atomic<std::uint64_t> delivered_{0};
};

// Packet layout of TestEncoder: data[0] kind, data[1..8] seq, data[9..24] four floats.
class TestEncoder final : public flight::CommandEncoder {
 public:
  bool encode(const flight::CommandMsg& c, CrtpPacket* out) noexcept override {
    out->header = 0x70;
    out->size = 25;
    out->data[0] = static_cast<std::uint8_t>(c.kind);
    std::memcpy(out->data + 1, &c.seq, 8);
    std::memcpy(out->data + 9, c.u.v, 16);
    return true;
  }
};

struct SentPacket {
  TimeNs t_ns = 0;
  flight::CommandKind kind = flight::CommandKind::kSetpoint;
  std::uint64_t seq = 0;
  Control u;
};

// Records every packet (up to kMax), acks each at once.
class RecordingLink final : public Link {
 public:
  static constexpr std::size_t kMax = 1 << 16;
  RecordingLink() : packets_(kMax) {}
  Status send(const CrtpPacket& p, LinkResult& r, TimeNs now_ns) override {
    const std::uint64_t i = n_.load(std::memory_order_relaxed);
    if (i < kMax) {
      SentPacket& s = packets_[i];
      s.t_ns = now_ns;
      s.kind = static_cast<flight::CommandKind>(p.data[0]);
      std::memcpy(&s.seq, p.data + 1, 8);
      std::memcpy(s.u.v, p.data + 9, 16);
    }
    n_.store(i + 1, std::memory_order_release);
    r = LinkResult{};
    r.acked = true;
    stats_.sent = i + 1;
    stats_.acked = i + 1;
    stats_.ack_rate = 1.0;
    stats_.last_ack_ns = now_ns;
    return Status::kOk;
  }
  LinkStats stats() const override { return stats_; }
  std::size_t count() const {
    return std::min<std::size_t>(n_.load(std::memory_order_acquire), kMax);
  }
  const SentPacket& packet(std::size_t i) const { return packets_[i]; }

 private:
  std::vector<SentPacket> packets_;
  std::atomic<std::uint64_t> n_{0};
  LinkStats stats_;
};

// A plan of constant u from the state's stamp; records the states it was given (up to kMax).
// stall(ns) makes each later plan() call sleep that long first (an optimizer stall).
class ConstantOptimizer final : public Optimizer {
 public:
  static constexpr std::size_t kMax = 1 << 14;
  explicit ConstantOptimizer(const Control& u) : u_(u), states_(kMax) {}
  void reset() noexcept override {}
  Status plan(const Stamped<State>& s, const Goal&, Stamped<Plan>* out) noexcept override {
    if (const TimeNs st = stall_.load(); st > 0) sleep_until(rt::monotonic_now_ns() + st);
    const std::uint64_t i = n_.load(std::memory_order_relaxed);
    if (i < kMax) states_[i] = s;
    n_.store(i + 1, std::memory_order_release);
    out->value.t0_ns = s.measured_ns;
    out->value.dt_ns = 20 * kNsPerMs;
    out->value.steps = 50;
    for (int t = 0; t < 50; ++t) out->value.u[t] = u_;
    out->measured_ns = s.measured_ns;
    ++stats_.plans;
    return Status::kOk;
  }
  const OptimizerStats& stats() const noexcept override { return stats_; }
  const char* backend_name() const noexcept override { return "constant"; }
  void stall(TimeNs ns) { stall_.store(ns); }
  std::size_t count() const {
    return std::min<std::size_t>(n_.load(std::memory_order_acquire), kMax);
  }
  const Stamped<State>& state(std::size_t i) const { return states_[i]; }

 private:
  Control u_;
  std::vector<Stamped<State>> states_;
  std::atomic<std::uint64_t> n_{0};
  std::atomic<TimeNs> stall_{0};
  OptimizerStats stats_;
};

// Keeps every record (the logger thread is not real-time, so this one may allocate).
class CollectingSink final : public flight::LogSink {
 public:
  void on_rx(const flight::RxRecord& r) override {
    while (block_rx_.load()) sleep_until(rt::monotonic_now_ns() + kNsPerMs);
    rx.push_back(r);
  }
  void on_estimate(const flight::EstimateRecord& r) override { estimates.push_back(r); }
  void on_plan(const flight::PlanRecord& r) override { plans.push_back(r); }
  void on_command(const flight::CommandRecord& r) override { commands.push_back(r); }
  void on_radio(const flight::RadioRecord& r) override { radio.push_back(r); }
  void block_rx(bool b) { block_rx_.store(b); }
  std::vector<flight::RxRecord> rx;
  std::vector<flight::EstimateRecord> estimates;
  std::vector<flight::PlanRecord> plans;
  std::vector<flight::CommandRecord> commands;
  std::vector<flight::RadioRecord> radio;

 private:
  std::atomic<bool> block_rx_{false};
};

}  // namespace pi2rh::test
