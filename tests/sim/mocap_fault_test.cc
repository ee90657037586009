// The simulated mocap's injected faults (MocapSimConfig::faults): which frames each window
// touches, by their capture times, and what it does to them.
#include <cmath>
#include <vector>

#include <doctest/doctest.h>

#include "sim/mocap_sim.h"

namespace pi2rh {
namespace {

std::vector<MocapFrame> run(const MocapSimConfig& c, double seconds, const State& truth = {}) {
  MocapSim m;
  REQUIRE(m.configure(c) == Status::kOk);
  m.reset(1);
  std::vector<MocapFrame> out;
  for (TimeNs now = 0; now < s_to_ns(seconds); now += kNsPerMs) {
    m.observe(now, truth);
    MocapFrame f;
    while (m.pop_arrived(now, &f)) out.push_back(f);
  }
  return out;
}

TEST_CASE("a dropout window loses exactly the frames captured in it") {
  MocapSimConfig c;
  c.faults.dropout = {0.2, 0.3};  // [0.2, 0.5)
  const std::vector<MocapFrame> f = run(c, 1.0);
  // 100 Hz for 1 s (the frame captured at 990 ms arrives at 996 ms, inside the run), less the 30
  // captured at 200, 210, ..., 490 ms.
  CHECK(f.size() == 100 - 30);
  for (const MocapFrame& x : f) {
    const double t = ns_to_s(x.measured_ns);
    CHECK((t < 0.2 - 1e-9 || t >= 0.5 - 1e-9));
  }
}

TEST_CASE("a frozen window repeats the last frame delivered before it, bit for bit") {
  MocapSimConfig c;
  c.faults.freeze = {0.3, 0.2};
  State truth;
  truth[kPx] = 1.0;
  // The truth moves during the freeze: the frames do not.
  MocapSim m;
  REQUIRE(m.configure(c) == Status::kOk);
  m.reset(1);
  std::vector<MocapFrame> f;
  for (TimeNs now = 0; now < s_to_ns(0.8); now += kNsPerMs) {
    truth[kPx] = 1.0 + ns_to_s(now);
    m.observe(now, truth);
    MocapFrame x;
    while (m.pop_arrived(now, &x)) f.push_back(x);
  }
  const MocapFrame* before = nullptr;
  int frozen = 0;
  for (const MocapFrame& x : f) {
    const double t = ns_to_s(x.measured_ns);
    if (t < 0.3 - 1e-9) before = &x;
    if (t >= 0.3 - 1e-9 && t < 0.5 - 1e-9) {
      REQUIRE(before != nullptr);
      for (int i = 0; i < 3; ++i) {
        CHECK(x.position_m[i] == before->position_m[i]);
        CHECK(x.attitude_rad[i] == before->attitude_rad[i]);
      }
      ++frozen;
    }
    if (t >= 0.5 - 1e-9) CHECK(std::abs(x.position_m[0] - (1.0 + t)) < 0.005);  // 10 sigma
  }
  CHECK(frozen == 20);
  CHECK(m.frames_frozen() == 20);
  // Frame numbers and stamps stay fresh.
  for (std::size_t i = 1; i < f.size(); ++i) CHECK(f[i].frame_number == f[i - 1].frame_number + 1);
}

TEST_CASE("a delay window holds frames back, and the ones after it wait in line") {
  MocapSimConfig c;
  c.faults.delay = {0.2, 0.1};
  c.faults.delay_ms = 50.0;
  const std::vector<MocapFrame> f = run(c, 1.0);
  REQUIRE(f.size() == 100);  // nothing is lost (1 s plus latency: the 990 ms frame is in)
  for (std::size_t i = 0; i < f.size(); ++i) {
    const double t = ns_to_s(f[i].measured_ns);
    const double lat_ms = ns_to_s(f[i].arrival_ns - f[i].measured_ns) * 1e3;
    if (t >= 0.2 - 1e-9 && t < 0.3 - 1e-9) {
      CHECK(lat_ms == doctest::Approx(56.0));  // 6 + 50
    } else if (t >= 0.3 - 1e-9) {
      // The frame captured at 290 ms arrives at 346 ms: later ones cannot overtake it.
      CHECK(ns_to_s(f[i].arrival_ns) * 1e3 >= 346.0 - 1e-6);
      if (t > 0.35) CHECK(lat_ms == doctest::Approx(6.0));
    } else {
      CHECK(lat_ms == doctest::Approx(6.0));
    }
    if (i > 0) CHECK(f[i].arrival_ns >= f[i - 1].arrival_ns);
  }
  // The queue must hold the frames in flight: 100 Hz x 56 ms + 2 > 6 is refused when too small.
  c.queue_capacity = 6;
  CHECK(!c.validate().empty());
}

TEST_CASE("a noise window adds position noise of its std") {
  MocapSimConfig c;
  c.position_noise_m = 0.0;
  c.faults.noise = {0.0, 100.0};
  c.faults.noise_position_m = 0.02;
  const std::vector<MocapFrame> f = run(c, 100.0);
  double s2 = 0.0;
  for (const MocapFrame& x : f) s2 += x.position_m[0] * x.position_m[0];
  const double sd = std::sqrt(s2 / static_cast<double>(f.size()));
  // ~10^4 frames: the sample std is within 5 standard errors (1/sqrt(2n) relative) of 0.02.
  CHECK(sd == doctest::Approx(0.02).epsilon(5.0 / std::sqrt(2.0 * static_cast<double>(f.size()))));
}

TEST_CASE("fault windows are validated") {
  MocapSimConfig c;
  c.faults.dropout.duration_s = -1.0;
  CHECK(c.validate().find("faults.dropout") != std::string::npos);
  c = MocapSimConfig{};
  c.faults.noise_position_m = 1.0;
  CHECK(c.validate().find("noise_position_m") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
