// The estimator's health checks (estimation/mocap_estimator.h): frozen frames ignored and
// reported, divergence on the position NIS over a window of frames, and no false alarms on the
// realistic excitation flights the filter was tuned on.
#include <cmath>

#include <doctest/doctest.h>

#include "estimation/mocap_estimator.h"
#include "sim/excitation_flight.h"
#include "sim/mocap_sim.h"
#include "sim/truth_sim.h"

namespace pi2rh {
namespace {

const QuadParams kParams;

MocapFrame frame(TimeNs t, double x) {
  MocapFrame f;
  f.measured_ns = t;
  f.arrival_ns = t;
  f.position_m[0] = x;
  f.position_m[2] = 1.0;
  return f;
}

MocapEstimator make(const MocapEstimatorConfig& c = {}) {
  MocapEstimator e;
  REQUIRE(e.configure(c, kParams) == Status::kOk);
  return e;
}

TEST_CASE("repeated frames are counted; freeze_frames of them in a row is frozen()") {
  MocapEstimator e = make();
  const TimeNs p = 10 * kNsPerMs;
  // Still, with sub-mm noise: every frame differs in its last bits.
  for (int k = 0; k < 20; ++k) e.on_frame(frame(k * p, 1e-4 * std::sin(k)));
  CHECK(e.valid(19 * p));
  CHECK(!e.frozen());
  // The tracker sticks: the same pose again and again.
  const MocapFrame stuck = frame(19 * p, 1e-4 * std::sin(19));
  for (int k = 20; k < 20 + 3; ++k) {
    MocapFrame f = stuck;
    f.measured_ns = f.arrival_ns = k * p;
    e.on_frame(f);
    CHECK(e.frozen() == (k - 19 >= 3));  // the third repeat makes it frozen (freeze_frames 3)
  }
  CHECK(e.frames_frozen() == 3);
  // Still fused (the estimator cannot tell a still vehicle seen without noise from a stuck
  // tracker; the commander refuses a frozen estimate).
  CHECK(e.last_measured_ns() == 22 * p);
  CHECK(e.valid(22 * p));
  // A fresh frame ends it.
  e.on_frame(frame(23 * p, 2e-4));
  CHECK(!e.frozen());
}

TEST_CASE("divergence: divergence_frames of the last 10 frames beyond the NIS gate") {
  MocapEstimator e = make();
  const TimeNs p = 10 * kNsPerMs;
  for (int k = 0; k < 50; ++k) e.on_frame(frame(k * p, 1e-4 * std::sin(k)));
  CHECK(!e.diverged());
  CHECK(e.last_nis() < 100.0);
  // 3 cm jumps back and forth: each innovation is ~60x the filter's std (R alone is 0.5 mm), a
  // NIS of thousands.
  int k = 50;
  for (int j = 0; j < 4; ++j, ++k) {
    e.on_frame(frame(k * p, (j % 2 ? -0.03 : 0.03)));
    CHECK(e.last_nis() > 100.0);
    CHECK(!e.diverged());  // 4 of 10 so far
  }
  e.on_frame(frame(k * p, 0.03));
  ++k;
  CHECK(e.diverged());  // the fifth
  CHECK(e.frames_outlier() == 5);
  // Consistent frames again: it clears once fewer than 5 of the last 10 frames are over the gate.
  // The first outlier leaves the window with the 6th frame after the 5th outlier, so at least 6
  // clean frames are needed; the filter, whose velocity and acceleration states the jumps excited,
  // may take a few more to predict the frames again.
  int clean = 0;
  while (e.diverged() && clean < 100) {
    e.on_frame(frame(k * p, 0.0));
    ++k;
    ++clean;
  }
  CHECK(!e.diverged());
  MESSAGE("divergence cleared after " << clean << " clean frames");
  CHECK(clean >= 6);
  CHECK(clean <= 20);
}

// A vehicle at constant velocity 2 m/s along x, sampled at 100 Hz without noise: the filter's
// prediction is exact once converged, so a frame's innovation is its own displacement.
MocapFrame moving(int k, double displaced_m = 0.0) {
  const TimeNs p = 10 * kNsPerMs;
  return frame(k * p, 2.0 * 0.01 * k + displaced_m);
}

TEST_CASE(
    "the innovation gate: an isolated bad frame is not fused and leaves the estimate as if it "
    "never came") {
  MocapEstimator with_bad = make(), without = make();
  for (int k = 0; k < 100; ++k) {
    with_bad.on_frame(moving(k));
    without.on_frame(moving(k));
  }
  // A 6 cm jump: what a 30 ms late frame of a vehicle at 2 m/s looks like (the filter's std here
  // is well under a millimetre: a NIS in the thousands).
  with_bad.on_frame(moving(100, 0.06));
  CHECK(with_bad.last_nis() > 1000.0);
  CHECK(with_bad.frames_gated() == 1);
  CHECK(with_bad.frames_outlier() == 1);
  CHECK(with_bad.last_measured_ns() == 99 * 10 * kNsPerMs);  // not fused
  for (int k = 101; k < 130; ++k) {
    with_bad.on_frame(moving(k));
    without.on_frame(moving(k));  // frame 100 never arrived here
    CHECK(!with_bad.diverged());
  }
  State a, b;
  REQUIRE(with_bad.estimate(130 * 10 * kNsPerMs, &a));
  REQUIRE(without.estimate(130 * 10 * kNsPerMs, &b));
  for (int i = 0; i < kStateDim; ++i) CHECK(a[i] == b[i]);  // bit for bit: the frame left no trace
  CHECK(with_bad.frames_gated() == 1);
  CHECK(with_bad.frames_used() == without.frames_used());
}

TEST_CASE("the innovation gate: a real jump is fused after max_gated_run frames, and followed") {
  MocapEstimatorConfig c;
  c.max_gated_run = 2;
  MocapEstimator e = make(c);
  for (int k = 0; k < 100; ++k) e.on_frame(moving(k));
  // The vehicle really is 10 cm further from frame 100 on (a mocap re-acquisition, a knock).
  e.on_frame(moving(100, 0.1));
  e.on_frame(moving(101, 0.1));
  CHECK(e.frames_gated() == 2);
  CHECK(e.last_measured_ns() == 99 * 10 * kNsPerMs);
  e.on_frame(moving(102, 0.1));  // the third in a row: fused
  CHECK(e.frames_gated() == 2);
  CHECK(e.last_measured_ns() == 102 * 10 * kNsPerMs);
  for (int k = 103; k < 200; ++k) e.on_frame(moving(k, 0.1));
  State s;
  REQUIRE(e.estimate(199 * 10 * kNsPerMs, &s));
  CHECK(s[kPx] == doctest::Approx(2.0 * 1.99 + 0.1).epsilon(1e-3));
  CHECK(s[kVx] == doctest::Approx(2.0).epsilon(1e-2));
  CHECK(!e.diverged());
  // With max_gated_run 0 every frame is fused, as before the gate existed.
  c.max_gated_run = 0;
  MocapEstimator f = make(c);
  for (int k = 0; k < 100; ++k) f.on_frame(moving(k));
  f.on_frame(moving(100, 0.06));
  CHECK(f.frames_gated() == 0);
  CHECK(f.last_measured_ns() == 100 * 10 * kNsPerMs);
}

TEST_CASE("no false divergence or freeze on the excitation flights") {
  // The realistic truth simulator seen by the default mocap, flown by the excitation controller
  // (sim/excitation_flight.h) for 20 s per seed: the flights the filter was tuned on.
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    CAPTURE(seed);
    TruthSim truth;
    REQUIRE(truth.configure(TruthSimConfig{}, kParams, Arena{}) == Status::kOk);
    State x0;
    x0[kPz] = 1.0;
    truth.reset(seed, x0);
    MocapSim mocap;
    REQUIRE(mocap.configure(MocapSimConfig{}) == Status::kOk);
    mocap.reset(seed);
    MocapEstimator e = make();
    ExcitationController ctrl(ExcitationFlightConfig{}, kParams, seed);
    Control u;
    double max_nis = 0.0;
    bool diverged = false, frozen = false;
    for (TimeNs now = 0; now < 20 * kNsPerS; now += kNsPerMs) {
      if (now % (20 * kNsPerMs) == 0) {
        u = ctrl.command(ns_to_s(now), truth.state());
        e.on_command(now, u);
      }
      mocap.observe(now, truth.state());
      MocapFrame f;
      while (mocap.pop_arrived(now, &f)) {
        e.on_frame(f);
        max_nis = std::max(max_nis, e.last_nis());
        diverged = diverged || e.diverged();
        frozen = frozen || e.frozen();
      }
      truth.step(u, 1e-3);
    }
    CHECK(!diverged);
    CHECK(!frozen);
    CHECK(e.frames_frozen() == 0);
    MESSAGE("seed " << seed << ": largest position NIS " << max_nis);
    CHECK(max_nis < 100.0);
  }
}

TEST_CASE("health config ranges") {
  MocapEstimatorConfig c;
  c.divergence_frames = 11;  // more than the 10-frame window
  CHECK(c.validate().find("divergence_frames") != std::string::npos);
  c = MocapEstimatorConfig{};
  c.innovation_gate = 5.0;
  CHECK(c.validate().find("innovation_gate") != std::string::npos);
  c = MocapEstimatorConfig{};
  c.max_gated_run = -1;
  CHECK(c.validate().find("max_gated_run") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
