#include "sim/mocap_sim.h"

#include <cmath>
#include <vector>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

// doctest::Approx adds 1 to the scale of its tolerance, which makes it absolute for small values;
// this comparison is purely relative.
doctest::Approx rel(double v, double eps) { return doctest::Approx(v).epsilon(eps).scale(0.0); }

constexpr double kPi = 3.14159265358979323846;

MocapSim make(const MocapSimConfig& c, std::uint64_t seed = 1) {
  MocapSim m;
  REQUIRE(m.configure(c) == Status::kOk);
  m.reset(seed);
  return m;
}

// Runs the mocap at a 1 kHz sim rate for `seconds` on a fixed truth, popping as frames arrive.
std::vector<MocapFrame> run(MocapSim& m, const State& truth, double seconds,
                            TimeNs step_ns = kNsPerMs) {
  std::vector<MocapFrame> out;
  const TimeNs end = s_to_ns(seconds);
  for (TimeNs now = 0; now < end; now += step_ns) {
    m.observe(now, truth);
    MocapFrame f;
    while (m.pop_arrived(now, &f)) {
      CHECK(f.arrival_ns <= now);
      out.push_back(f);
    }
  }
  return out;
}

double wrap(double a) { return std::remainder(a, 2.0 * kPi); }

TEST_CASE("frame rate") {
  MocapSimConfig c;
  c.latency_ms = 0.0;
  MocapSim m = make(c);
  const std::vector<MocapFrame> f = run(m, State{}, 1.0);
  REQUIRE(f.size() == 100);
  for (std::size_t i = 1; i < f.size(); ++i) {
    CHECK(f[i].measured_ns - f[i - 1].measured_ns == 10 * kNsPerMs);
    CHECK(f[i].frame_number == f[i - 1].frame_number + 1);
  }

  c.rate_hz = 120.0;
  MocapSim m120 = make(c);
  const std::vector<MocapFrame> g = run(m120, State{}, 1.0);
  CHECK(g.size() == 120);
  for (std::size_t i = 1; i < g.size(); ++i) {
    const TimeNs d = g[i].measured_ns - g[i - 1].measured_ns;
    CHECK((d == 8 * kNsPerMs || d == 9 * kNsPerMs));  // 8.33 ms on a 1 ms sim grid
  }
}

TEST_CASE("latency and jitter") {
  MocapSimConfig c;
  MocapSim m = make(c);
  const std::vector<MocapFrame> f = run(m, State{}, 0.5);
  REQUIRE(!f.empty());
  for (const MocapFrame& x : f) CHECK(x.arrival_ns - x.measured_ns == s_to_ns(c.latency_ms * 1e-3));
  // The frame captured at 0 arrives at 6 ms, not before.
  MocapSim early = make(c);
  early.observe(0, State{});
  MocapFrame x;
  CHECK(!early.pop_arrived(5 * kNsPerMs, &x));
  CHECK(early.pop_arrived(6 * kNsPerMs, &x));
  CHECK(x.measured_ns == 0);

  c.jitter_ms = 2.0;
  MocapSim j = make(c);
  const std::vector<MocapFrame> g = run(j, State{}, 5.0, kNsPerMs / 4);
  double sum = 0.0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    const double lat_ms = ns_to_s(g[i].arrival_ns - g[i].measured_ns) * 1e3;
    CHECK(lat_ms >= c.latency_ms);
    CHECK(lat_ms <= c.latency_ms + c.jitter_ms + 1e-6);
    if (i > 0) CHECK(g[i].arrival_ns >= g[i - 1].arrival_ns);
    sum += lat_ms;
  }
  // Uniform jitter: mean latency + jitter / 2; std of the mean 2/sqrt(12)/sqrt(500) = 0.026 ms.
  CHECK(sum / static_cast<double>(g.size()) == rel(c.latency_ms + 1.0, 0.015));
}

TEST_CASE("noise statistics and angle wrapping") {
  MocapSimConfig c;
  MocapSim m = make(c, 5);
  State truth;
  truth[kPx] = 1.0;
  truth[kPy] = -2.0;
  truth[kPz] = 0.7;
  truth[kRoll] = 0.1;
  truth[kPitch] = -0.2;
  truth[kYaw] = kPi - 0.0005;  // noise pushes about a third of the frames across +pi
  const std::vector<MocapFrame> f = run(m, truth, 100.0);
  const auto n = static_cast<double>(f.size());
  REQUIRE(f.size() == 10000);
  double mean[6] = {}, sq[6] = {};
  int wrapped = 0;
  for (const MocapFrame& x : f) {
    for (int i = 0; i < 3; ++i) {
      const double dp = x.position_m[i] - truth[kPx + i];
      const double da = wrap(x.attitude_rad[i] - truth[kRoll + i]);
      mean[i] += dp;
      sq[i] += dp * dp;
      mean[3 + i] += da;
      sq[3 + i] += da * da;
      CHECK(x.attitude_rad[i] <= kPi);
      CHECK(x.attitude_rad[i] > -kPi);
    }
    wrapped += x.attitude_rad[2] < 0.0;
    CHECK(!x.occluded);
  }
  for (int i = 0; i < 6; ++i) {
    const double sigma = i < 3 ? c.position_noise_m : c.attitude_noise_rad;
    CHECK(std::abs(mean[i] / n) < 4.0 * sigma / std::sqrt(n));  // 4 standard errors
    // Std of a sample std: sigma / sqrt(2n) = 0.7 %; allow 4 of those.
    CHECK(std::sqrt(sq[i] / n) == rel(sigma, 0.03));
  }
  // P(noise > 0.5 sigma) = 0.31.
  CHECK(wrapped > 2800);
  CHECK(wrapped < 3400);

  MocapSimConfig quiet;
  quiet.position_noise_m = quiet.attitude_noise_rad = 0.0;
  MocapSim q = make(quiet);
  const std::vector<MocapFrame> e = run(q, truth, 0.1);
  REQUIRE(!e.empty());
  CHECK(e[0].position_m[1] == -2.0);
  CHECK(e[0].attitude_rad[2] == rel(kPi - 0.0005, 1e-9));
}

TEST_CASE("dropouts and occlusion") {
  MocapSimConfig c;
  c.dropout_probability = 0.1;
  MocapSim m = make(c, 3);
  const std::vector<MocapFrame> f = run(m, State{}, 100.0);
  // 10000 captures; Binomial(10000, ~0.1): std 30.
  CHECK(m.frames_captured() == 10000);
  CHECK(m.frames_dropped() + f.size() == 10000);
  CHECK(static_cast<double>(m.frames_dropped()) == rel(1000.0, 0.1));
  int gaps = 0;
  for (std::size_t i = 1; i < f.size(); ++i) gaps += f[i].frame_number != f[i - 1].frame_number + 1;
  CHECK(gaps > 700);

  c.dropout_probability = 0.02;
  c.dropout_burst_frames = 5;
  MocapSim b = make(c, 4);
  const std::vector<MocapFrame> g = run(b, State{}, 100.0);
  for (std::size_t i = 1; i < g.size(); ++i) {
    const std::uint32_t d = g[i].frame_number - g[i - 1].frame_number;
    CHECK((d == 1 || d >= 6));  // a loss is a whole burst of 5
  }
  CHECK(b.frames_dropped() % 5 == 0);
  CHECK(b.frames_dropped() > 500);

  MocapSimConfig o;
  o.occlusion_probability = 0.2;
  MocapSim occ = make(o, 6);
  const std::vector<MocapFrame> h = run(occ, State{}, 50.0);
  int n_occ = 0;
  for (const MocapFrame& x : h) n_occ += x.occluded;
  CHECK(h.size() == 5000);
  CHECK(static_cast<double>(n_occ) == rel(1000.0, 0.12));  // std 28
}

TEST_CASE("same seed, same frames; other seed, other noise") {
  State truth;
  truth[kPz] = 1.0;
  MocapSimConfig c;
  c.dropout_probability = 0.05;
  MocapSim a = make(c, 9), b = make(c, 9), d = make(c, 10);
  const std::vector<MocapFrame> fa = run(a, truth, 2.0), fb = run(b, truth, 2.0),
                                fd = run(d, truth, 2.0);
  REQUIRE(fa.size() == fb.size());
  for (std::size_t i = 0; i < fa.size(); ++i) {
    CHECK(fa[i].frame_number == fb[i].frame_number);
    CHECK(fa[i].position_m[2] == fb[i].position_m[2]);
  }
  CHECK(fa[0].position_m[2] != fd[0].position_m[2]);
}

TEST_CASE("a full queue drops the oldest frame and counts it") {
  MocapSimConfig c;
  c.queue_capacity = 4;
  MocapSim m = make(c);
  for (int k = 0; k < 10; ++k) m.observe(k * 10 * kNsPerMs, State{});
  CHECK(m.frames_in_flight() == 4);
  CHECK(m.frames_overflowed() == 6);
  MocapFrame f;
  REQUIRE(m.pop_arrived(kNsPerS, &f));
  CHECK(f.frame_number == 6);
}

TEST_CASE("observe() called slower than the frame rate skips slots") {
  MocapSimConfig c;
  c.latency_ms = 0.0;
  MocapSim m = make(c);
  const std::vector<MocapFrame> f = run(m, State{}, 1.0, 25 * kNsPerMs);
  CHECK(f.size() == 40);
  // Each frame carries the number of the slot it was captured for (the latest one due): calls at
  // 0, 25, 50, 75 ms take slots 0, 2, 5, 7: the numbers say how much time passed.
  for (const MocapFrame& x : f) {
    CHECK(static_cast<TimeNs>(x.frame_number) * 10 * kNsPerMs <= x.measured_ns);
    CHECK(x.measured_ns < static_cast<TimeNs>(x.frame_number + 1) * 10 * kNsPerMs);
  }
  REQUIRE(f.size() > 4);
  CHECK(f[1].frame_number == 2);
  CHECK(f[3].frame_number == 7);
}

TEST_CASE("next_due_ns: stepping there captures exactly on the schedule") {
  MocapSimConfig c;
  c.rate_hz = 120.0;
  MocapSim m = make(c);
  for (int k = 0; k < 50; ++k) {
    const TimeNs due = m.next_due_ns();
    CHECK(due == static_cast<TimeNs>(std::llround(k * 1e9 / 120.0)));
    m.observe(due, State{});
  }
  CHECK(m.frames_captured() == 50);
}

TEST_CASE("config validation") {
  CHECK(MocapSimConfig{}.validate().empty());
  MocapSimConfig c;
  c.rate_hz = 0.0;
  CHECK(!c.validate().empty());
  c = MocapSimConfig{};
  c.dropout_probability = 1.5;
  CHECK(!c.validate().empty());
  c = MocapSimConfig{};
  c.queue_capacity = 1;
  CHECK(!c.validate().empty());
  c = MocapSimConfig{};
  c.latency_ms = 100.0;  // 10 frames in flight, capacity 64: fine
  CHECK(c.validate().empty());
  c.latency_ms = 1000.0;  // 100 frames in flight > 64
  CHECK(!c.validate().empty());
  MocapSim m;
  CHECK(m.configure(c) == Status::kInvalidArgument);
}

// One representative out-of-range value per key (ranges and reasons in MocapSimConfig::validate());
// the queue is made large enough that only the key under test is wrong. Only validate() is called:
// a huge queue_capacity accepted by configure() would allocate it.
TEST_CASE("every config value is range-checked, and the message names the key") {
  struct Bad {
    const char* key;
    void (*set)(MocapSimConfig&);
  };
  const Bad bad[] = {
      {"rate_hz", [](MocapSimConfig& c) { c.rate_hz = 5000.0; }},
      {"rate_hz", [](MocapSimConfig& c) { c.rate_hz = 0.5; }},
      {"rate_hz", [](MocapSimConfig& c) { c.rate_hz = std::nan(""); }},
      {"position_noise_m", [](MocapSimConfig& c) { c.position_noise_m = 1.0; }},
      {"attitude_noise_rad", [](MocapSimConfig& c) { c.attitude_noise_rad = 2.0; }},
      {"latency_ms", [](MocapSimConfig& c) { c.latency_ms = 900.0; }},
      {"latency_ms", [](MocapSimConfig& c) { c.latency_ms = -1.0; }},
      {"jitter_ms", [](MocapSimConfig& c) { c.jitter_ms = 800.0; }},
      {"dropout_probability", [](MocapSimConfig& c) { c.dropout_probability = 1.5; }},
      {"dropout_burst_frames", [](MocapSimConfig& c) { c.dropout_burst_frames = 0; }},
      {"dropout_burst_frames", [](MocapSimConfig& c) { c.dropout_burst_frames = 10000000; }},
      {"occlusion_probability", [](MocapSimConfig& c) { c.occlusion_probability = -0.1; }},
      {"queue_capacity", [](MocapSimConfig& c) { c.queue_capacity = 100000000; }},
      {"queue_capacity", [](MocapSimConfig& c) { c.queue_capacity = 1; }},
  };
  for (const Bad& b : bad) {
    const std::string key = b.key;
    CAPTURE(key);
    MocapSimConfig c;
    c.queue_capacity = 4096;
    b.set(c);
    const std::string why = c.validate();
    CAPTURE(why);
    CHECK(why.find(b.key) != std::string::npos);
  }
  // The edges are accepted.
  MocapSimConfig c;
  c.rate_hz = 1000.0;
  c.latency_ms = 500.0;
  c.jitter_ms = 500.0;
  c.queue_capacity = 1002;  // 1000 frames in flight + 2
  c.position_noise_m = 0.05;
  c.attitude_noise_rad = 0.1;
  CHECK(c.validate() == "");
  c.rate_hz = 1.0;
  CHECK(c.validate() == "");
}

}  // namespace
}  // namespace pi2rh
