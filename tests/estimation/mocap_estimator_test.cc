#include "estimation/mocap_estimator.h"

#include <algorithm>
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

// The model the latency compensation integrates (mocap_estimator.h), written out here on its own:
// p' = v, m v' = R e3 F - m g e3, Z-Y-X Euler kinematics, w' = k (w_cmd - w).
void model_derivative(const double x[kStateDim], const Control& u, double d[kStateDim]) {
  const double m = kParams.mass_kg, g = kParams.gravity_m_s2, k = kParams.rate_gain_per_s;
  const double f = u[kThrust];
  const double sf = std::sin(x[kRoll]), cf = std::cos(x[kRoll]);
  const double st = std::sin(x[kPitch]), ct = std::cos(x[kPitch]);
  const double ss = std::sin(x[kYaw]), cs = std::cos(x[kYaw]);
  const double p = x[kRateP], q = x[kRateQ], r = x[kRateR];
  for (int i = 0; i < 3; ++i) d[kPx + i] = x[kVx + i];
  d[kVx] = f / m * (cs * st * cf + ss * sf);
  d[kVy] = f / m * (ss * st * cf - cs * sf);
  d[kVz] = f / m * ct * cf - g;
  d[kRoll] = p + (q * sf + r * cf) * st / ct;
  d[kPitch] = q * cf - r * sf;
  d[kYaw] = (q * sf + r * cf) / ct;
  for (int i = 0; i < 3; ++i) d[kRateP + i] = k * (u[i] - x[kRateP + i]);
}

// Classic RK4 with steps of at most 1 us over [0, duration_s] under a held command: its own
// truncation error (~(k h)^5 per step) is below double rounding.
void integrate_fine(State* x, const Control& u, double duration_s) {
  const int n = static_cast<int>(std::ceil(duration_s / 1e-6));
  const double h = duration_s / n;
  for (int s = 0; s < n; ++s) {
    double k1[kStateDim], k2[kStateDim], k3[kStateDim], k4[kStateDim], t[kStateDim];
    model_derivative(x->v, u, k1);
    for (int i = 0; i < kStateDim; ++i) t[i] = x->v[i] + 0.5 * h * k1[i];
    model_derivative(t, u, k2);
    for (int i = 0; i < kStateDim; ++i) t[i] = x->v[i] + 0.5 * h * k2[i];
    model_derivative(t, u, k3);
    for (int i = 0; i < kStateDim; ++i) t[i] = x->v[i] + h * k3[i];
    model_derivative(t, u, k4);
    for (int i = 0; i < kStateDim; ++i) x->v[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  }
}

Control command(double p, double q, double r, double f) {
  Control u;
  u[kCmdP] = static_cast<float>(p);
  u[kCmdQ] = static_cast<float>(q);
  u[kCmdR] = static_cast<float>(r);
  u[kThrust] = static_cast<float>(f);
  return u;
}

TEST_CASE("latency compensation across several command changes matches exact integration") {
  // A vehicle at rest seen by 11 identical frames 10 ms apart: the filters then hold exactly the
  // measured pose with zero rates (every innovation is 0), so the prediction's start is known.
  const double p0[3] = {0.3, -0.2, 1.1}, a0[3] = {0.1, -0.05, 0.3};
  const TimeNs t0 = 100 * kNsPerMs;  // the last frame
  auto feed = [&](MocapEstimator& est) {
    MocapFrame f;
    for (int i = 0; i < 3; ++i) {
      f.position_m[i] = p0[i];
      f.attitude_rad[i] = a0[i];
    }
    for (TimeNs t = 0; t <= t0; t += 10 * kNsPerMs) {
      f.measured_ns = t;
      f.arrival_ns = t;
      est.on_frame(f);
    }
  };
  // Commands (rad/s, N), each held from its time until the next: one older than the last frame
  // (it holds at the start), three changes inside the 45 ms prediction, one sub-millisecond
  // boundary, and one after `now` that must not matter.
  const Control u_old = command(3.0, 3.0, 3.0, 0.2);
  const Control u[4] = {command(0.8, -0.5, 0.3, 0.30), command(-1.2, 0.9, -0.4, 0.26),
                        command(0.5, 1.5, 0.8, 0.33), command(2.0, -1.0, 0.0, 0.28)};
  const TimeNs at[4] = {t0 - 5 * kNsPerMs, t0 + 7 * kNsPerMs, t0 + 19'500'000, t0 + 33 * kNsPerMs};
  const TimeNs now = t0 + 45 * kNsPerMs;

  State start;
  for (int i = 0; i < 3; ++i) {
    start[kPx + i] = p0[i];
    start[kRoll + i] = a0[i];
  }
  auto expected = [&](int first, TimeNs from) {
    State x = start;
    for (int s = first; s < 4; ++s) {
      const TimeNs seg_start = std::max(from, at[s]);
      const TimeNs seg_end = s + 1 < 4 ? at[s + 1] : now;
      integrate_fine(&x, u[s], ns_to_s(seg_end - seg_start));
    }
    return x;
  };
  // The rates have a closed form: w(t) = w_cmd + (w0 - w_cmd) exp(-k (t - t_s)) per segment.
  auto closed_form_rates = [&](int first, TimeNs from, double out[3]) {
    const double k = kParams.rate_gain_per_s;
    for (int a = 0; a < 3; ++a) {
      double w = 0.0;
      for (int s = first; s < 4; ++s) {
        const TimeNs seg_end = s + 1 < 4 ? at[s + 1] : now;
        const double dt = ns_to_s(seg_end - std::max(from, at[s]));
        w = u[s][a] + (w - u[s][a]) * std::exp(-k * dt);
      }
      out[a] = w;
    }
  };

  // The estimator's RK4 at 1 ms: k h = 0.025 on the 25 /s rate pole, a relative error ~(k h)^5/120
  // ~ 1e-10 per step, ~1e-9 over 45 steps; 1e-8 leaves a factor 10 and is 1e5 below the effect of
  // one command applied 1 ms off (~k 1 ms x 1 rad/s on the rates).
  const double tol = 1e-8;
  SUBCASE("a command already in effect at the last frame") {
    MocapEstimator est;
    REQUIRE(est.configure({}, kParams) == Status::kOk);
    est.on_command(20 * kNsPerMs, u_old);
    for (int s = 0; s < 4; ++s) est.on_command(at[s], u[s]);
    est.on_command(now + 5 * kNsPerMs, u_old);
    feed(est);
    State e;
    REQUIRE(est.estimate(now, &e));
    const State x = expected(0, t0);
    double w[3];
    closed_form_rates(0, t0, w);
    for (int i = 0; i < kStateDim; ++i) {
      CAPTURE(i);
      CHECK(std::abs(e[i] - x[i]) < tol);
    }
    for (int a = 0; a < 3; ++a) CHECK(std::abs(e[kRateP + a] - w[a]) < tol);
    // The manoeuvre is not trivial: it moved the attitude and the rates by a lot more than tol.
    CHECK(std::abs(e[kRoll] - a0[0]) > 1e-3);
    CHECK(std::abs(e[kRateQ]) > 0.1);
  }
  SUBCASE("no command before the first change: the pose holds until then") {
    MocapEstimator est;
    REQUIRE(est.configure({}, kParams) == Status::kOk);
    feed(est);
    for (int s = 1; s < 4; ++s) est.on_command(at[s], u[s]);
    State e;
    REQUIRE(est.estimate(now, &e));
    const State x = expected(1, t0);
    double w[3];
    closed_form_rates(1, t0, w);
    for (int i = 0; i < kStateDim; ++i) {
      CAPTURE(i);
      CHECK(std::abs(e[i] - x[i]) < tol);
    }
    for (int a = 0; a < 3; ++a) CHECK(std::abs(e[kRateP + a] - w[a]) < tol);
  }
  SUBCASE("estimate_at: several instants in one pass, each as estimate() gives it") {
    MocapEstimator est;
    REQUIRE(est.configure({}, kParams) == Status::kOk);
    est.on_command(20 * kNsPerMs, u_old);
    for (int s = 0; s < 4; ++s) est.on_command(at[s], u[s]);
    feed(est);
    // Unordered; one before the last frame (the filtered state), two inside command segments,
    // one past the 50 ms staleness horizon (held there, as estimate() holds it).
    const TimeNs ts[5] = {now, t0 + 20 * kNsPerMs, t0 - 3 * kNsPerMs, t0 + 33'500'000,
                          t0 + 80 * kNsPerMs};
    State many[5];
    REQUIRE(est.estimate_at(ts, 5, many));
    for (int k = 0; k < 5; ++k) {
      CAPTURE(k);
      State one;
      est.estimate(ts[k], &one);
      // The pass splits RK4 steps at the earlier instants: a 1 ms step cut in two changes the
      // result by ~1e-10 (the local error above), far inside tol.
      for (int i = 0; i < kStateDim; ++i) CHECK(std::abs(many[k][i] - one[i]) < tol);
    }
    // Not the same state everywhere: the instants really differ.
    CHECK(std::abs(many[0][kRoll] - many[2][kRoll]) > 1e-3);
    CHECK(std::abs(many[0][kRateQ] - many[1][kRateQ]) > 0.01);
    State none[1];
    MocapEstimator fresh;
    REQUIRE(fresh.configure({}, kParams) == Status::kOk);
    CHECK_FALSE(fresh.estimate_at(ts, 1, none));  // before the first frame
  }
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

// One representative out-of-range value per key (ranges and reasons in
// MocapEstimatorConfig::validate()); each is rejected with a message naming the key.
TEST_CASE("every config value is range-checked, and the message names the key") {
  struct Bad {
    const char* key;
    void (*set)(MocapEstimatorConfig&);
  };
  const Bad bad[] = {
      {"position_noise_m", [](MocapEstimatorConfig& c) { c.position_noise_m = 1.0; }},
      {"position_noise_m", [](MocapEstimatorConfig& c) { c.position_noise_m = 0.0; }},
      {"attitude_noise_rad", [](MocapEstimatorConfig& c) { c.attitude_noise_rad = 1.0; }},
      {"position_jerk_psd", [](MocapEstimatorConfig& c) { c.position_jerk_psd = 1e9; }},
      {"attitude_jerk_psd", [](MocapEstimatorConfig& c) { c.attitude_jerk_psd = 1e12; }},
      {"attitude_jerk_psd", [](MocapEstimatorConfig& c) { c.attitude_jerk_psd = -1.0; }},
      {"min_frames", [](MocapEstimatorConfig& c) { c.min_frames = 100000; }},
      {"min_frames", [](MocapEstimatorConfig& c) { c.min_frames = 0; }},
      {"stale_timeout_ms",
       [](MocapEstimatorConfig& c) {
         c.stale_timeout_ms = 5000.0;
         c.restart_gap_ms = 8000.0;
       }},
      {"restart_gap_ms", [](MocapEstimatorConfig& c) { c.restart_gap_ms = 1e6; }},
      {"restart_gap_ms", [](MocapEstimatorConfig& c) { c.restart_gap_ms = 10.0; }},
      {"prediction_step_ms", [](MocapEstimatorConfig& c) { c.prediction_step_ms = 1e-4; }},
      {"prediction_step_ms", [](MocapEstimatorConfig& c) { c.prediction_step_ms = 20.0; }},
  };
  for (const Bad& b : bad) {
    const std::string key = b.key;
    CAPTURE(key);
    MocapEstimatorConfig c;
    b.set(c);
    const std::string why = c.validate();
    CAPTURE(why);
    CHECK(why.find(b.key) != std::string::npos);
    MocapEstimator est;
    CHECK(est.configure(c, kParams) == Status::kInvalidArgument);
  }
  // The edges are accepted.
  MocapEstimatorConfig c;
  c.stale_timeout_ms = 500.0;
  c.restart_gap_ms = 10000.0;
  c.prediction_step_ms = 0.5;  // 1000 steps over the 500 ms horizon
  c.min_frames = 1000;
  CHECK(c.validate() == "");
}

}  // namespace
}  // namespace pi2rh
