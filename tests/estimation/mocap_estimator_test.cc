#include "estimation/mocap_estimator.h"

#include <cmath>

#include <doctest/doctest.h>

#include "sim/excitation_flight.h"
#include "sim/mocap_sim.h"
#include "sim/truth_sim.h"
#include "tests/common/alloc_counter.h"

namespace pi2rh {
namespace {

// doctest::Approx adds 1 to the scale of its tolerance, which makes it absolute for small values;
// this comparison is purely relative.
doctest::Approx rel(double v, double eps) { return doctest::Approx(v).epsilon(eps).scale(0.0); }

constexpr double kPi = 3.14159265358979323846;
const QuadParams kParams;

double wrap(double a) { return std::remainder(a, 2.0 * kPi); }

// Lockstep at 1 kHz: truth, mocap, two estimators (with and without latency compensation) and,
// at 50 Hz, either the excitation controller on the true state or a fixed command.
struct Rig {
  TruthSim truth;
  MocapSim mocap;
  MocapEstimator est;
  MocapEstimator raw;  // compensate_latency = false
  ExcitationController ctrl;
  bool use_ctrl = true;
  bool send_commands = true;
  Control fixed{};
  Control u{};
  TimeNs now = 0;

  Rig(const TruthSimConfig& tc, const State& x0, std::uint64_t seed, const MocapSimConfig& mc = {},
      const MocapEstimatorConfig& ec = {})
      : ctrl(ExcitationFlightConfig{}, kParams, seed) {
    REQUIRE(truth.configure(tc, kParams, Arena{}) == Status::kOk);
    truth.reset(seed, x0);
    REQUIRE(mocap.configure(mc) == Status::kOk);
    mocap.reset(seed);
    REQUIRE(est.configure(ec, kParams) == Status::kOk);
    MocapEstimatorConfig rc = ec;
    rc.compensate_latency = false;
    REQUIRE(raw.configure(rc, kParams) == Status::kOk);
  }

  void step() {
    if (now % (20 * kNsPerMs) == 0) {
      u = use_ctrl ? ctrl.command(ns_to_s(now), truth.state()) : fixed;
      if (send_commands) {
        est.on_command(now, u);
        raw.on_command(now, u);
      }
    }
    mocap.observe(now, truth.state());
    MocapFrame f;
    while (mocap.pop_arrived(now, &f)) {
      est.on_frame(f);
      raw.on_frame(f);
    }
  }
  void advance() {
    truth.step(u, 1e-3);
    now += kNsPerMs;
  }
};

struct Rms {
  double s[kStateDim] = {};
  long n = 0;
  void add(const State& e, const State& t) {
    for (int i = 0; i < kStateDim; ++i) {
      const double d = i >= kRoll && i <= kYaw ? wrap(e[i] - t[i]) : e[i] - t[i];
      s[i] += d * d;
    }
    ++n;
  }
  double operator[](int i) const { return std::sqrt(s[i] / static_cast<double>(n)); }
};

State at_height(double z) {
  State x;
  x[kPz] = z;
  return x;
}

TEST_CASE("converges to the true velocity and body rates on a manoeuvre") {
  Rig rig(TruthSimConfig{}, at_height(1.2), 4);
  Rms rms;
  double max_speed = 0.0, max_rate = 0.0, max_tilt = 0.0;
  while (rig.now < 12 * kNsPerS) {
    rig.step();
    if (rig.now >= kNsPerS && rig.now % (2 * kNsPerMs) == 0) {
      State e;
      REQUIRE(rig.est.estimate(rig.now, &e));
      const State& t = rig.truth.state();
      rms.add(e, t);
      max_speed = std::max(max_speed, std::hypot(t[kVx], t[kVy], t[kVz]));
      max_rate =
          std::max({max_rate, std::abs(t[kRateP]), std::abs(t[kRateQ]), std::abs(t[kRateR])});
      max_tilt = std::max({max_tilt, std::abs(t[kRoll]), std::abs(t[kPitch])});
    }
    rig.advance();
  }
  REQUIRE(rig.truth.contact() == Contact::kNone);
  // A real manoeuvre: fast, tilted, rotating.
  CHECK(max_speed > 1.0);
  CHECK(max_rate > 1.5);
  CHECK(max_tilt > 0.2);
  MESSAGE("rms vel " << rms[kVx] << " " << rms[kVy] << " " << rms[kVz] << "  rates " << rms[kRateP]
                     << " " << rms[kRateQ] << " " << rms[kRateR]);
  for (int a = 0; a < 3; ++a) {
    // Must beat raw differencing of two frames 10 ms apart: sqrt(2) 0.5 mm / 10 ms = 0.07 m/s.
    CHECK(rms[kVx + a] < 0.05);
    // Same for rates: sqrt(2) 1 mrad / 10 ms = 0.14 rad/s.
    CHECK(rms[kRateP + a] < 0.12);
    // Position and attitude no worse than twice the noise of a single frame.
    CHECK(rms[kPx + a] < 2 * 0.0005);
    CHECK(rms[kRoll + a] < 2 * 0.001);
  }
  double acc[3];
  rig.est.acceleration_m_s2(acc);
  CHECK(std::isfinite(acc[0] + acc[1] + acc[2]));
}

TEST_CASE("latency compensation reduces the error") {
  Rig rig(TruthSimConfig{}, at_height(1.2), 5);
  Rms comp, none;
  while (rig.now < 10 * kNsPerS) {
    rig.step();
    if (rig.now >= 5 * kNsPerS) {  // excitation at full strength
      State e, r;
      REQUIRE(rig.est.estimate(rig.now, &e));
      REQUIRE(rig.raw.estimate(rig.now, &r));
      comp.add(e, rig.truth.state());
      none.add(r, rig.truth.state());
    }
    rig.advance();
  }
  MESSAGE("rms pos comp " << comp[kPx] << " none " << none[kPx] << "; roll comp " << comp[kRoll]
                          << " none " << none[kRoll]);
  for (int a = 0; a < 2; ++a) {
    // Uncompensated: speed x age (6-16 ms) ~ 1 cm at 1 m/s; compensated: ~ the 0.5 mm noise.
    CHECK(comp[kPx + a] < 0.3 * none[kPx + a]);
    // Attitude: rate x age ~ 5-10 mrad against ~1 mrad noise.
    CHECK(comp[kRoll + a] < 0.5 * none[kRoll + a]);
    CHECK(comp[kVx + a] < none[kVx + a]);
  }
}

TEST_CASE("without commands the prediction extrapolates the filter's motion") {
  State x0 = at_height(1.0);
  x0[kVx] = 1.0;
  Rig rig(TruthSimConfig::ideal(), x0, 6);
  rig.use_ctrl = false;
  rig.send_commands = false;
  rig.fixed[kThrust] = kParams.hover_thrust_n();
  Rms comp, none;
  while (rig.now < 2 * kNsPerS) {
    rig.step();
    if (rig.now >= kNsPerS) {
      State e, r;
      rig.est.estimate(rig.now, &e);
      rig.raw.estimate(rig.now, &r);
      comp.add(e, rig.truth.state());
      none.add(r, rig.truth.state());
    }
    rig.advance();
  }
  CHECK(none[kPx] > 0.005);  // 1 m/s x 6-16 ms
  CHECK(comp[kPx] < 0.001);
}

TEST_CASE("validity: enough frames, not stale; a long gap restarts") {
  MocapEstimatorConfig c;
  MocapEstimator est;
  REQUIRE(est.configure(c, kParams) == Status::kOk);
  State out;
  out[kPx] = 42.0;
  CHECK(!est.estimate(0, &out));
  CHECK(out[kPx] == 42.0);  // untouched before the first frame

  MocapFrame f;
  f.position_m[2] = 1.0;
  TimeNs t = 0;
  for (int i = 0; i < c.min_frames; ++i) {
    f.measured_ns = t;
    f.arrival_ns = t + 6 * kNsPerMs;
    est.on_frame(f);
    CHECK(est.valid(t) == (i + 1 >= c.min_frames));
    t += 10 * kNsPerMs;
  }
  const TimeNs last = est.last_measured_ns();
  CHECK(est.valid(last + 50 * kNsPerMs));
  CHECK(!est.valid(last + 51 * kNsPerMs));
  State at_limit, late;
  CHECK(est.estimate(last + 50 * kNsPerMs, &at_limit));
  CHECK(!est.estimate(last + 500 * kNsPerMs, &late));
  CHECK(late[kPz] == at_limit[kPz]);  // the prediction stops at stale_timeout_ms
  CHECK(late[kPz] == rel(1.0, 1e-6));

  // An old or duplicate frame is ignored; a frame after > restart_gap_ms restarts the filters.
  f.measured_ns = last;
  est.on_frame(f);
  CHECK(est.frames_rejected() == 1);
  f.occluded = true;
  f.measured_ns = last + 10 * kNsPerMs;
  est.on_frame(f);
  CHECK(est.frames_occluded() == 1);
  CHECK(est.last_measured_ns() == last);
  f.occluded = false;
  f.measured_ns = last + 300 * kNsPerMs;
  est.on_frame(f);
  CHECK(est.restarts() == 1);
  CHECK(!est.valid(f.measured_ns));
  f.position_m[0] = NAN;
  f.measured_ns += 10 * kNsPerMs;
  est.on_frame(f);
  CHECK(est.frames_rejected() == 2);
}

TEST_CASE("stale mocap in a running loop marks the estimate invalid") {
  Rig rig(TruthSimConfig::ideal(), at_height(1.0), 7);
  rig.use_ctrl = false;
  rig.fixed[kThrust] = kParams.hover_thrust_n();
  while (rig.now < kNsPerS) {
    rig.step();
    rig.advance();
  }
  State e;
  CHECK(rig.est.estimate(rig.now, &e));
  // Mocap stops; the clock goes on.
  const TimeNs stop = rig.now;
  bool went_invalid = false;
  TimeNs when = 0;
  for (; rig.now < stop + 200 * kNsPerMs; rig.now += kNsPerMs) {
    if (!rig.est.estimate(rig.now, &e) && !went_invalid) {
      went_invalid = true;
      when = rig.now;
    }
  }
  REQUIRE(went_invalid);
  // The last frame was measured 0-10 ms before the stop and must be older than 50 ms.
  CHECK(when - rig.est.last_measured_ns() == 51 * kNsPerMs);
}

TEST_CASE("yaw through +-pi: no jumps in the yaw or its rate") {
  Rig rig(TruthSimConfig::ideal(), at_height(1.0), 8);
  rig.use_ctrl = false;
  rig.fixed[kCmdR] = 2.0f;
  rig.fixed[kThrust] = kParams.hover_thrust_n();
  double max_yaw_err = 0.0, max_rate_err = 0.0;
  int crossings = 0;
  double prev_yaw = 0.0;
  while (rig.now < 5 * kNsPerS) {
    rig.step();
    if (rig.now >= kNsPerS) {
      State e;
      REQUIRE(rig.est.estimate(rig.now, &e));
      CHECK(e[kYaw] <= kPi);
      CHECK(e[kYaw] > -kPi);
      crossings += std::abs(e[kYaw] - prev_yaw) > kPi;
      prev_yaw = e[kYaw];
      max_yaw_err = std::max(max_yaw_err, std::abs(wrap(e[kYaw] - rig.truth.state()[kYaw])));
      max_rate_err = std::max(max_rate_err, std::abs(e[kRateR] - rig.truth.state()[kRateR]));
    }
    rig.advance();
  }
  CHECK(rig.truth.state()[kYaw] > 9.0);  // the truth's yaw is continuous: 2 rad/s for ~5 s
  CHECK(crossings >= 2);
  CHECK(max_yaw_err < 0.005);  // ~5 sigma of 1 mrad noise
  CHECK(max_rate_err < 0.3);   // a wrap glitch would be ~2 pi / 10 ms = 600 rad/s
}

TEST_CASE("on_frame, on_command and estimate do not allocate") {
  Rig rig(TruthSimConfig{}, at_height(1.2), 9);
  while (rig.now < 500 * kNsPerMs) {  // the controller's first calls happen here
    rig.step();
    rig.advance();
  }
  void* probe = ::operator new(16);  // the counter works
  ::operator delete(probe);
  REQUIRE(test::allocations() > 0);
  const long before = test::allocations();
  State e;
  while (rig.now < 2 * kNsPerS) {
    rig.step();
    rig.est.estimate(rig.now, &e);
    rig.raw.estimate(rig.now, &e);
    rig.advance();
  }
  CHECK(test::allocations() == before);
  CHECK(rig.est.frames_used() > 190);
}

TEST_CASE("command history: out-of-order commands are rejected") {
  MocapEstimator est;
  REQUIRE(est.configure({}, kParams) == Status::kOk);
  Control u;
  est.on_command(100, u);
  est.on_command(100, u);
  est.on_command(50, u);
  CHECK(est.commands_rejected() == 1);
  for (int i = 0; i < 3 * MocapEstimator::kCommandHistory; ++i) est.on_command(200 + i, u);
  CHECK(est.commands_rejected() == 1);
}

TEST_CASE("config validation") {
  CHECK(MocapEstimatorConfig{}.validate().empty());
  MocapEstimatorConfig c;
  c.position_noise_m = 0.0;
  CHECK(!c.validate().empty());
  c = MocapEstimatorConfig{};
  c.restart_gap_ms = 10.0;
  CHECK(!c.validate().empty());
  MocapEstimator est;
  CHECK(est.configure(c, kParams) == Status::kInvalidArgument);
}

}  // namespace
}  // namespace pi2rh
