// FrameClock: capture instants from frame numbers. Expected stamps come from the stream's own
// construction (frame k captured at c0 + k P, arriving L + d_k later), never from the clock.
#include "drivers/frame_clock.h"

#include <cstdint>
#include <random>
#include <vector>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

constexpr TimeNs kC0 = 5'000'000'000;  // capture of frame 0
constexpr TimeNs kLat = 6 * kNsPerMs;  // undelayed latency
constexpr TimeNs kP = 10 * kNsPerMs;   // 100 Hz

FrameClock clock_at(double rate_hz, double drift_ppm = 1000.0) {
  FrameClockConfig c;
  c.rate_hz = rate_hz;
  c.drift_ppm = drift_ppm;
  REQUIRE(c.validate().empty());
  return FrameClock(c);
}

}  // namespace

TEST_CASE("disabled (rate 0): the stamp is the arrival") {
  FrameClock clk = clock_at(0.0);
  CHECK_FALSE(clk.enabled());
  CHECK(clk.stamp(0, 123) == 123);
  CHECK(clk.stamp(7, 99) == 99);  // even out of any order: nothing is tracked
}

TEST_CASE("arrival jitter is removed: every frame gets its undelayed arrival exactly") {
  // Delays uniform in [0, 8 ms]; frame 0 and every 25th frame arrive undelayed. With no drift
  // allowance the base cannot rise, so each stamp is c0 + k P + L to the nanosecond.
  FrameClock clk = clock_at(100.0, 0.0);
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<TimeNs> delay(0, 8 * kNsPerMs);
  for (std::int64_t k = 0; k < 2000; ++k) {
    const TimeNs d = k % 25 == 0 ? 0 : delay(rng);
    const TimeNs arrival = kC0 + k * kP + kLat + d;
    REQUIRE(clk.stamp(k, arrival) == kC0 + k * kP + kLat);
  }
  CHECK(clk.reanchors() == 0);
  CHECK(clk.max_delay_ns() <= 8 * kNsPerMs);
  CHECK(clk.max_delay_ns() > 7 * kNsPerMs);  // 1900 draws: the largest is near 8 ms
}

TEST_CASE("a first frame that came late is corrected by the first undelayed one") {
  FrameClock clk = clock_at(100.0, 0.0);
  // Frame 0 delayed 4 ms: it anchors the clock, so its own stamp is its arrival.
  CHECK(clk.stamp(0, kC0 + kLat + 4 * kNsPerMs) == kC0 + kLat + 4 * kNsPerMs);
  // Frame 1 arrives undelayed: the base falls to it.
  CHECK(clk.stamp(1, kC0 + kP + kLat) == kC0 + kP + kLat);
  // Frame 2, 3 ms late: stamped by the corrected base.
  CHECK(clk.stamp(2, kC0 + 2 * kP + kLat + 3 * kNsPerMs) == kC0 + 2 * kP + kLat);
}

TEST_CASE("gaps: lost frames keep their slots on the clock") {
  FrameClock clk = clock_at(100.0, 0.0);
  CHECK(clk.stamp(0, kC0 + kLat) == kC0 + kLat);
  CHECK(clk.stamp(40, kC0 + 40 * kP + kLat + 2 * kNsPerMs) == kC0 + 40 * kP + kLat);
}

TEST_CASE("a delay burst (30 ms for 20 frames) is removed without re-anchoring") {
  FrameClock clk = clock_at(100.0);
  for (std::int64_t k = 0; k < 300; ++k) {
    const TimeNs d = (k >= 100 && k < 120) ? 30 * kNsPerMs : 0;
    const TimeNs s = clk.stamp(k, kC0 + k * kP + kLat + d);
    // Drift allowance: the base rises 10 us a frame while every frame is late, 200 us at most.
    REQUIRE(s >= kC0 + k * kP + kLat);
    REQUIRE(s <= kC0 + k * kP + kLat + 20 * 10'000);
  }
  CHECK(clk.reanchors() == 0);
}

TEST_CASE("a stream clock off by -300 or +300 ppm is followed") {
  for (const double ppm : {-300.0, 300.0}) {
    CAPTURE(ppm);
    FrameClock clk = clock_at(100.0);  // allowance 1000 ppm
    const double true_p = static_cast<double>(kP) * (1.0 + ppm * 1e-6);
    std::mt19937_64 rng(3);
    std::uniform_int_distribution<TimeNs> delay(0, 5 * kNsPerMs);
    double worst = 0.0;
    for (std::int64_t k = 0; k < 6000; ++k) {  // 60 s: 18 ms of accumulated clock error
      const auto capture = kC0 + static_cast<TimeNs>(static_cast<double>(k) * true_p);
      const TimeNs d = k % 10 == 0 ? 0 : delay(rng);
      const TimeNs s = clk.stamp(k, capture + kLat + d);
      if (k >= 10) worst = std::max(worst, std::abs(static_cast<double>(s - capture - kLat)));
    }
    // Between undelayed frames (10 apart) the error grows by at most 10 frames x 10 ms x
    // (300 + 1000) ppm = 130 us.
    CHECK(worst <= 130'000.0);
    CHECK(clk.reanchors() == 0);
  }
}

TEST_CASE("a configured rate the stream does not have re-anchors, and stamps stay sane") {
  // Configured 120 Hz, streaming 100 Hz: each frame arrives 1.67 ms later than the clock expects,
  // so the lag passes 100 ms after 60 frames and the clock re-anchors every ~65 frames.
  FrameClock clk = clock_at(120.0);
  for (std::int64_t k = 0; k < 1000; ++k) {
    const TimeNs arrival = kC0 + k * kP + kLat;
    const TimeNs s = clk.stamp(k, arrival);
    REQUIRE(s <= arrival);
    // At most max_lag (100 ms) plus the lag_frames (5) that grow it by 1.67 ms each first.
    REQUIRE(s >= arrival - 109 * kNsPerMs);
  }
  CHECK(clk.reanchors() >= 10);
  CHECK(clk.reanchors() <= 20);
}

TEST_CASE("reset: the next frame anchors again (a stream restart)") {
  FrameClock clk = clock_at(100.0, 0.0);
  CHECK(clk.stamp(0, kC0 + kLat) == kC0 + kLat);
  clk.reset();
  // Restarted counter at an unrelated time, delayed 2 ms: it anchors, stamped at its arrival.
  const TimeNs t = kC0 + 777 * kNsPerMs;
  CHECK(clk.stamp(0, t + 2 * kNsPerMs) == t + 2 * kNsPerMs);
  CHECK(clk.stamp(1, t + kP) == t + kP);
}

TEST_CASE("config validation names the bad key") {
  FrameClockConfig c;
  c.rate_hz = 5000.0;
  CHECK(c.validate().find("rate_hz") != std::string::npos);
  c = FrameClockConfig{};
  c.lag_frames = 0;
  CHECK(c.validate().find("lag_frames") != std::string::npos);
  c = FrameClockConfig{};
  c.max_lag_ms = -1.0;
  CHECK(c.validate().find("max_lag_ms") != std::string::npos);
  CHECK(FrameClockConfig{}.validate().empty());
}

}  // namespace pi2rh
