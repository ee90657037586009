// The hover controller (safety/hover_controller.h): each stage against its formula evaluated by
// hand at simple operating points, the limits, and a closed loop on the analytic model.
#include "safety/hover_controller.h"

#include <cmath>

#include <doctest/doctest.h>

#include "models/rigid_body.h"

namespace pi2rh {
namespace {

const QuadParams kP;
const double kM = kP.mass_kg, kG = kP.gravity_m_s2;
constexpr double kPi = 3.14159265358979323846;

HoverController make(const HoverGains& g = {}) {
  HoverController h;
  REQUIRE(h.configure(g, kP) == Status::kOk);
  return h;
}

State at(double x, double y, double z) {
  State s;
  s[kPx] = x;
  s[kPy] = y;
  s[kPz] = z;
  return s;
}

HoverReference ref_at(double x, double y, double z, double yaw = 0.0) {
  HoverReference r;
  r.p[0] = x;
  r.p[1] = y;
  r.p[2] = z;
  r.yaw = yaw;
  return r;
}

// Float commands: 1e-6 relative is the float's own rounding.
doctest::Approx f32(double v) { return doctest::Approx(v).epsilon(1e-6).scale(1e-6); }

TEST_CASE("on the reference: zero rates and the weight over the thrust gain") {
  const HoverController h = make();
  HoverCommand c;
  h.compute(at(1, 2, 1), ref_at(1, 2, 1), 1.0, &c);
  CHECK(c.rates[kCmdP] == 0.0f);
  CHECK(c.rates[kCmdQ] == 0.0f);
  CHECK(c.rates[kCmdR] == 0.0f);
  CHECK(c.rates[kThrust] == f32(kM * kG));
  h.compute(at(1, 2, 1), ref_at(1, 2, 1), 0.9, &c);
  CHECK(c.rates[kThrust] == f32(kM * kG / 0.9));
  CHECK(c.attitude[kThrust] == c.rates[kThrust]);
}

TEST_CASE("a position error tilts towards the reference") {
  const HoverGains g;
  const HoverController h = make(g);
  HoverCommand c;
  // 0.1 m ahead in x: a_x = kp 0.1; pitch_d = atan(a_x / g); level now, so q = k_att pitch_d.
  h.compute(at(0, 0, 1), ref_at(0.1, 0, 1), 1.0, &c);
  const double ax = g.pos_kp_per_s2 * 0.1;
  const double pitch_d = std::atan2(ax, kG);
  CHECK(c.accel_m_s2[0] == doctest::Approx(ax));
  CHECK(c.attitude[kCmdQ] == f32(pitch_d));
  CHECK(c.attitude[kCmdP] == 0.0f);
  CHECK(c.rates[kCmdQ] == f32(g.attitude_gain_per_s * pitch_d));
  CHECK(c.rates[kCmdP] == 0.0f);
  // Thrust along the current (level) body z: m g, not m |f|.
  CHECK(c.rates[kThrust] == f32(kM * kG));
  // 0.1 m to the left (+y): roll negative (body z = (.., -sin(roll), ..) at zero yaw).
  h.compute(at(0, 0, 1), ref_at(0, 0.1, 1), 1.0, &c);
  const double roll_d = -std::atan2(ax, kG);  // |(f_x, f_z)| = g when f_x = 0
  CHECK(c.attitude[kCmdP] == f32(roll_d));
  CHECK(c.rates[kCmdP] == f32(g.attitude_gain_per_s * roll_d));
  // A velocity error alone: kd (v_ref - v).
  State moving = at(0, 0, 1);
  moving[kVx] = 0.2;
  h.compute(moving, ref_at(0, 0, 1), 1.0, &c);
  CHECK(c.accel_m_s2[0] == doctest::Approx(-g.vel_kd_per_s * 0.2));
}

TEST_CASE("at yaw 90 deg a world x error is a roll") {
  const HoverGains g;
  const HoverController h = make(g);
  State x = at(0, 0, 1);
  x[kYaw] = kPi / 2;
  HoverCommand c;
  h.compute(x, ref_at(0.1, 0, 1, kPi / 2), 1.0, &c);
  // Body x points to world +y, body y to world -x: world +x is body -y, reached with roll > 0
  // (body z gains +sin(psi) sin(roll) = +sin(roll) in world x).
  const double roll_d = std::atan2(g.pos_kp_per_s2 * 0.1, kG);
  CHECK(c.attitude[kCmdP] == doctest::Approx(roll_d).epsilon(1e-5));
  CHECK(std::abs(c.attitude[kCmdQ]) < 1e-6);
  // And it accelerates world +x: body z of the commanded attitude.
  const SinCos3<double> s = sincos3<double>(c.attitude[kCmdP], c.attitude[kCmdQ], kPi / 2);
  double bz[3];
  body_z_world(s, bz);
  CHECK(bz[0] > 0.0);
  CHECK(std::abs(bz[1]) < 1e-6);
}

TEST_CASE("limits: tilt, vertical acceleration, rates and thrust") {
  HoverGains g;
  g.max_tilt_rad = 0.3;
  const HoverController h = make(g);
  HoverCommand c;
  // 10 m away: a_xy saturates at 8, then the tilt at 0.3 rad.
  h.compute(at(0, 0, 1), ref_at(10, 0, 1), 1.0, &c);
  CHECK(c.attitude[kCmdQ] == f32(0.3));
  CHECK(c.accel_m_s2[0] == doctest::Approx(kG * std::tan(0.3)));
  CHECK(c.rates[kCmdQ] == f32(g.attitude_gain_per_s * 0.3));
  // A large attitude error: the rate command stops at the vehicle's 6 rad/s.
  State rolled = at(0, 0, 1);
  rolled[kRoll] = 1.0;
  h.compute(rolled, ref_at(0, 0, 1), 1.0, &c);
  CHECK(c.rates[kCmdP] == f32(-kP.max_rate_rp_rad_s));
  // Thrust along the rolled body z: m g cos(1.0).
  CHECK(c.rates[kThrust] == f32(kM * kG * std::cos(1.0)));
  // 10 m below the reference: a_z saturates at max_accel_up.
  h.compute(at(0, 0, 1), ref_at(0, 0, 11), 1.0, &c);
  CHECK(c.rates[kThrust] == f32(kM * (kG + g.max_accel_up_m_s2)));
  // With a weak battery the same climb needs more than 0.48 N: clamped.
  h.compute(at(0, 0, 1), ref_at(0, 0, 11), 0.6, &c);
  CHECK(c.rates[kThrust] == f32(kP.max_thrust_n()));
  // 10 m above: a_z = -max_accel_down.
  h.compute(at(0, 0, 11), ref_at(0, 0, 1), 1.0, &c);
  CHECK(c.rates[kThrust] == f32(kM * (kG - g.max_accel_down_m_s2)));
}

TEST_CASE("drag feed-forward on the reference velocity") {
  const HoverGains g;
  const HoverController h = make(g);
  State x = at(0, 0, 1);
  x[kVx] = 2.0;
  HoverReference r = ref_at(0, 0, 1);
  r.v[0] = 2.0;
  HoverCommand c;
  h.compute(x, r, 1.0, &c);
  CHECK(c.accel_m_s2[0] ==
        doctest::Approx((g.drag_linear_per_s + g.drag_quadratic_per_m * 2.0) * 2.0));
}

TEST_CASE("the reference's jerk feeds the tilt rate forward") {
  const HoverController h = make();
  HoverReference r = ref_at(0, 0, 1);
  r.j[0] = 5.0;   // the acceleration turns towards +x at 5 m/s^3
  r.j[1] = -2.0;  // and towards -y at 2 m/s^3
  HoverCommand c;
  h.compute(at(0, 0, 1), r, 1.0, &c);
  // Level, on the reference: d pitch_d/dt = j_x / g, d roll_d/dt = -j_y / g (f_z = g).
  CHECK(c.rates[kCmdQ] == f32(5.0 / kG));
  CHECK(c.rates[kCmdP] == f32(2.0 / kG));
}

TEST_CASE("closed loop on the analytic model: a 0.5 m step settles without overshoot") {
  const HoverController h = make();
  State x = at(0, 0, 1);
  const HoverReference r = ref_at(0.5, -0.3, 1.2);
  double max_x = 0.0;
  const double dt = 0.002;
  for (int k = 0; k < 2500; ++k) {  // 5 s
    HoverCommand c;
    h.compute(x, r, 1.0, &c);
    const double rates[3] = {c.rates[kCmdP], c.rates[kCmdQ], c.rates[kCmdR]};
    double dx[kStateDim];
    rigid_body_derivative<double>(x.v, rates, c.rates[kThrust], kM, kG, kP.rate_gain_per_s, nullptr,
                                  dx);
    for (int i = 0; i < kStateDim; ++i) x[i] += dt * dx[i];
    max_x = std::max(max_x, x[kPx]);
  }
  // kp 12, kd 6: zeta 0.87, ~0.4 % overshoot for the position loop alone; the attitude loop adds
  // lag. 2 cm of 50 cm (4 %) bounds both.
  CHECK(max_x < 0.52);
  CHECK(std::abs(x[kPx] - 0.5) < 1e-3);
  CHECK(std::abs(x[kPy] + 0.3) < 1e-3);
  CHECK(std::abs(x[kPz] - 1.2) < 1e-3);
}

TEST_CASE("gains are validated") {
  HoverController h;
  HoverGains g;
  g.attitude_gain_per_s = 30.0;  // above the rate loop
  CHECK(h.configure(g, kP) == Status::kInvalidArgument);
  CHECK(g.validate().find("attitude_gain_per_s") != std::string::npos);
  g = HoverGains{};
  g.max_accel_down_m_s2 = 9.81;  // would ask for zero thrust
  CHECK(!g.validate().empty());
}

}  // namespace
}  // namespace pi2rh
