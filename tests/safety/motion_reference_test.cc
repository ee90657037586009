// The hover controller's references (safety/motion_reference.h): the stop point by hand from the
// header's formula, the bounds the reference must keep (acceleration, jerk), rest at the target,
// the fence clamp, and the landing and take-off speed profiles.
#include "safety/motion_reference.h"

#include <algorithm>
#include <cmath>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

constexpr double kDt = 0.002;  // the lockstep runner's step

struct Run {
  double max_accel = 0.0;
  double max_jerk = 0.0;    // per step, as m/s^3
  double max_along = -1e9;  // furthest x reached
};

Run run(MotionReference& r, double seconds) {
  Run out;
  double a_prev[3] = {r.ref().a[0], r.ref().a[1], r.ref().a[2]};
  for (int k = 0; k < static_cast<int>(seconds / kDt); ++k) {
    r.step(kDt);
    const HoverReference& h = r.ref();
    out.max_accel = std::max(out.max_accel, std::hypot(h.a[0], h.a[1], h.a[2]));
    for (int i = 0; i < 3; ++i) {
      out.max_jerk = std::max(out.max_jerk, std::abs(h.a[i] - a_prev[i]) / kDt);
      a_prev[i] = h.a[i];
    }
    out.max_along = std::max(out.max_along, h.p[0]);
  }
  return out;
}

const double kZero[3] = {0.0, 0.0, 0.0};

TEST_CASE("a hold from rest stays put") {
  MotionReference r;
  r.configure(ReferenceConfig{});
  const double p[3] = {0.5, -0.2, 1.0};
  r.start(ReferenceKind::kHold, p, kZero, kZero, 0.3, nullptr, 0.05, 1.0);
  CHECK(r.target()[0] == 0.5);
  run(r, 2.0);
  for (int i = 0; i < 3; ++i) {
    CHECK(r.ref().p[i] == doctest::Approx(p[i]).epsilon(1e-12));
    CHECK(r.ref().v[i] == 0.0);
  }
  CHECK(r.ref().yaw == 0.3);
}

TEST_CASE("a hold at 2 m/s brakes to the stop point within the bounds") {
  const ReferenceConfig c;
  MotionReference r;
  r.configure(c);
  const double v[3] = {2.0, 0.0, 0.0};
  r.start(ReferenceKind::kHold, kZero, v, kZero, 0.0, nullptr, 0.05, 1.0);
  // safety/geofence.h stop_distance by hand: 0.08 s of lag at 2 m/s (0.16 m), the turn from 0
  // to -4 m/s^2 at 50 m/s^3 (T = 0.08 s: 2 T - 50 T^3 / 6 = 0.155733 m, leaving 2 - 25 T^2 =
  // 1.84 m/s), then 1.84^2 / 8 = 0.4232 m: 0.738933 m.
  const double stop = 0.16 + (0.16 - 50.0 * 0.08 * 0.08 * 0.08 / 6.0) + 1.84 * 1.84 / 8.0;
  CHECK(stop == doctest::Approx(0.738933).epsilon(1e-6));
  CHECK(r.target()[0] == doctest::Approx(stop).epsilon(1e-9));
  CHECK(r.target()[1] == 0.0);
  const Run k = run(r, 4.0);
  CHECK(k.max_accel <= c.max_accel_m_s2 + 1e-9);
  CHECK(k.max_jerk <= c.max_jerk_m_s3 + 1e-6);
  // It stops at the target: the soft end (v / 0.15 s) runs over by at most v^2/(2 a_b) at the
  // switch speed, a few cm, and the approach then brings it back.
  CHECK(k.max_along < stop + 0.05);
  CHECK(r.ref().p[0] == doctest::Approx(stop).epsilon(1e-3));
  CHECK(std::abs(r.ref().v[0]) < 1e-3);
}

TEST_CASE("the reference starts with the vehicle's acceleration, bounded") {
  const ReferenceConfig c;
  MotionReference r;
  r.configure(c);
  const double a[3] = {0.0, 20.0, 0.0};  // more than max_accel
  r.start(ReferenceKind::kHold, kZero, kZero, a, 0.0, nullptr, 0.05, 1.0);
  CHECK(r.ref().a[1] == doctest::Approx(c.max_accel_m_s2));
  // One step later it has changed by at most the jerk bound.
  r.step(kDt);
  CHECK(r.ref().a[1] >= c.max_accel_m_s2 - c.max_jerk_m_s3 * kDt - 1e-9);
}

TEST_CASE("a stop point beyond the hold box moves to its nearest point") {
  GeofenceConfig gc;
  Geofence f;
  REQUIRE(f.configure(gc, Arena{}) == Status::kOk);  // x in [-2, 2]; holds 0.15 m inside: 1.85
  MotionReference r;
  r.configure(ReferenceConfig{});
  const double p[3] = {1.5, 0.0, 1.0};
  const double v[3] = {3.0, 0.0, 0.0};  // stop point 1.5 + 1.125 + 3 x 0.12 = 2.985
  r.start(ReferenceKind::kHold, p, v, kZero, 0.0, &f, 0.05, 1.0);
  CHECK(r.target()[0] == doctest::Approx(1.85));
  run(r, 5.0);
  CHECK(r.ref().p[0] == doctest::Approx(1.85).epsilon(1e-3));
  // Outside already (a gust): the target is the projection onto the hold box.
  const double out[3] = {2.3, -2.4, 1.0};
  r.start(ReferenceKind::kHold, out, kZero, kZero, 0.0, &f, 0.05, 1.0);
  CHECK(r.target()[0] == doctest::Approx(1.85));
  CHECK(r.target()[1] == doctest::Approx(-1.85));
  run(r, 5.0);
  CHECK(r.ref().p[0] == doctest::Approx(1.85).epsilon(1e-3));
  CHECK(r.ref().p[1] == doctest::Approx(-1.85).epsilon(1e-3));
}

TEST_CASE("landing: land speed, then the final speed, on through the floor") {
  const ReferenceConfig c;
  MotionReference r;
  r.configure(c);
  const double p[3] = {0.0, 0.0, 1.0};
  const double td = 0.05;
  r.start(ReferenceKind::kLand, p, kZero, kZero, 0.0, nullptr, td, 1.0);
  CHECK(r.target()[2] == td);
  double vz_high = 0.0, vz_low = 0.0;
  for (int k = 0; k < 4000 && r.ref().p[2] > td - 0.05; ++k) {
    r.step(kDt);
    if (std::abs(r.ref().p[2] - (td + 0.5)) < 0.002) vz_high = r.ref().v[2];
    if (std::abs(r.ref().p[2] - td) < 0.001) vz_low = r.ref().v[2];
  }
  // The descent loop (6 /s) has settled on the land speed long before 0.5 m; below the slow
  // height it approaches the final speed as 0.3 exp(-6 t) (plus the acceleration's lag, which
  // over- and undershoots a little), and the ~0.6 s the last 0.2 m take leave 0.3 e^-3.6 =
  // 0.008 m/s: within 5 % of the final speed at the touchdown height.
  CHECK(vz_high == doctest::Approx(-c.land_speed_m_s).epsilon(0.01));
  CHECK(vz_low == doctest::Approx(-c.land_final_speed_m_s).epsilon(0.05));
  CHECK(r.ref().p[2] < td);  // it does not stop at the floor: touchdown ends a landing
  CHECK(std::abs(r.ref().p[0]) < 1e-12);
}

TEST_CASE("take-off: straight up at no more than the climb speed") {
  const ReferenceConfig c;
  MotionReference r;
  r.configure(c);
  const double p[3] = {0.3, 0.4, 0.05};
  r.start(ReferenceKind::kTakeoff, p, kZero, kZero, 0.0, nullptr, 0.05, 1.0);
  double vmax = 0.0;
  bool reached = false;
  for (int k = 0; k < 5000; ++k) {  // 10 s
    r.step(kDt);
    vmax = std::max(vmax, r.ref().v[2]);
    reached = reached || r.takeoff_reached();
  }
  // The velocity loop overshoots its limited setpoint by the lag of the acceleration: 5 %.
  CHECK(vmax <= 1.05 * c.climb_speed_m_s);
  CHECK(reached);
  CHECK(r.ref().p[2] == doctest::Approx(1.0).epsilon(1e-4));
  CHECK(r.ref().p[0] == doctest::Approx(0.3));
}

TEST_CASE("reference config ranges") {
  ReferenceConfig c;
  CHECK(c.validate().empty());
  c.max_accel_m_s2 = 3.0;  // below brake_accel 4
  CHECK(c.validate().find("max_accel_m_s2") != std::string::npos);
  c = ReferenceConfig{};
  c.land_final_speed_m_s = 0.6;  // above land_speed
  CHECK(!c.validate().empty());
}

}  // namespace
}  // namespace pi2rh
