// The truth simulator's random effects against their configured statistics. Tolerances are a
// number of standard errors of each estimator for the sample size used (5 unless said): a
// correct simulator fails about once in 1.7 million runs per check, and the seeds are fixed.
#include <cmath>
#include <cstdint>
#include <vector>

#include <doctest/doctest.h>

#include "sim/truth_sim.h"

namespace pi2rh {
namespace {

const QuadParams kParams;
const double kHover = static_cast<double>(kParams.mass_kg) * kParams.gravity_m_s2;
constexpr double kSe = 5.0;  // standard errors allowed

Arena open_sky() {
  Arena a;
  a.x_min_m = a.y_min_m = -1e6f;
  a.x_max_m = a.y_max_m = a.z_max_m = 1e6f;
  a.floor_z_m = -1e6f;
  return a;
}

TruthSim make(const TruthSimConfig& c, std::uint64_t seed) {
  TruthSim s;
  REQUIRE(s.configure(c, kParams, open_sky()) == Status::kOk);
  State x0;
  x0[kPz] = 1.0;
  s.reset(seed, x0);
  return s;
}

Control hover() {
  Control u;
  u[kThrust] = static_cast<float>(kHover);
  return u;
}

// RK4's amplification for y' = -k y over one step h: R(-k h), its fourth-order Taylor polynomial.
double rk4_decay(double kh) {
  return 1.0 - kh + kh * kh / 2 - kh * kh * kh / 6 + kh * kh * kh * kh / 24;
}

// The rate loop r' = k (u - r) with u held over a substep integrates under RK4 to
// r1 = u + (r0 - u) R(-k h); so the input the loop saw is u = r0 + (r1 - r0) / (1 - R(-k h)).
double rate_input(double r0, double r1, double kh) {
  return r0 + (r1 - r0) / (1.0 - rk4_decay(kh));
}

TEST_CASE("gyro noise: white Gaussian with the configured std, once per substep") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.rate_loop.gyro_noise_rad_s = 0.05;
  const double h = c.max_substep_s;  // one substep per step
  const double kh = kParams.rate_gain_per_s * h;
  TruthSim sim = make(c, 11);
  const int n = 200000;
  std::vector<double> e;  // recovered noise samples, three axes
  e.reserve(3 * n);
  State prev = sim.state();
  for (int k = 0; k < n; ++k) {
    sim.step(hover(), h);
    // The loop sees r_cmd - noise with r_cmd = 0.
    for (int a = 0; a < 3; ++a)
      e.push_back(-rate_input(prev[kRateP + a], sim.state()[kRateP + a], kh));
    prev = sim.state();
  }
  double m1 = 0, m2 = 0, m4 = 0, lag1 = 0;
  const auto size = static_cast<double>(e.size());
  for (std::size_t i = 0; i < e.size(); ++i) {
    m1 += e[i];
    m2 += e[i] * e[i];
    m4 += e[i] * e[i] * e[i] * e[i];
    if (i + 3 < e.size()) lag1 += e[i] * e[i + 3];  // the same axis one substep later
  }
  m1 /= size;
  m2 /= size;
  m4 /= size;
  const double sd = std::sqrt(m2), s = 0.05;
  CHECK(std::abs(m1) < kSe * s / std::sqrt(size));
  CHECK(std::abs(sd - s) < kSe * s / std::sqrt(2.0 * size));  // SE of a sample std: s / sqrt(2 n)
  CHECK(std::abs(lag1 / size / m2) < kSe / std::sqrt(size));  // white: SE of r_1 is 1 / sqrt(n)
  CHECK(std::abs(m4 / (m2 * m2) - 3.0) < kSe * std::sqrt(24.0 / size));  // Gaussian kurtosis
}

TEST_CASE("gyro bias: one draw per flight with the configured std, a constant rate offset") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.rate_loop.gyro_bias_sigma_rad_s = 0.02;
  const int seeds = 2000;
  double s1 = 0, s2 = 0;
  for (int seed = 0; seed < seeds; ++seed) {
    TruthSim sim = make(c, static_cast<std::uint64_t>(seed));
    sim.step(hover(), 1.0);  // 25 /s: the rate has settled to -bias (e^-25 ~ 1e-11 left)
    for (int a = 0; a < 3; ++a) {
      const double offset = -sim.state()[kRateP + a];
      CHECK(offset == doctest::Approx(sim.gyro_bias_rad_s()[a]).epsilon(1e-9));
      s1 += offset;
      s2 += offset * offset;
    }
  }
  const double n = 3.0 * seeds, s = 0.02;
  CHECK(std::abs(s1 / n) < kSe * s / std::sqrt(n));
  CHECK(std::abs(std::sqrt(s2 / n) - s) < kSe * s / std::sqrt(2.0 * n));
}

// Pooled moments of an Ornstein-Uhlenbeck signal sampled every dt over several flights:
// stationary std and autocorrelation at three lags.
struct OuStats {
  double sd = 0.0;
  double rho[3] = {};
  double duration_s = 0.0;  // total observed time, all axes
};

template <typename Signal>
OuStats ou_stats(const TruthSimConfig& c, Signal signal, int seeds, double seconds, double dt,
                 const int lag_steps[3]) {
  double s2 = 0, cross[3] = {};
  long n = 0;
  for (int seed = 0; seed < seeds; ++seed) {
    TruthSim sim = make(c, static_cast<std::uint64_t>(100 + seed));
    const auto steps = static_cast<int>(std::lround(seconds / dt));
    std::vector<double> x[3];
    for (int k = 0; k < steps; ++k) {
      sim.step(hover(), dt);
      for (int a = 0; a < 3; ++a) x[a].push_back(signal(sim)[a]);
    }
    for (int a = 0; a < 3; ++a) {
      for (int k = 0; k < steps; ++k) {
        s2 += x[a][k] * x[a][k];
        for (int l = 0; l < 3; ++l) {
          if (k + lag_steps[l] < steps) cross[l] += x[a][k] * x[a][k + lag_steps[l]];
        }
      }
      n += steps;
    }
  }
  OuStats r;
  r.sd = std::sqrt(s2 / static_cast<double>(n));
  for (int l = 0; l < 3; ++l) r.rho[l] = cross[l] / s2;  // the process mean is 0 by construction
  r.duration_s = static_cast<double>(n) * dt;
  return r;
}

// Checks OU statistics against std sigma and correlation time tau. Standard errors for a
// continuous OU process observed for a total time D (Bartlett's formula in the continuous limit):
// sample std sigma sqrt(tau / (2 D)); autocorrelation at lag L, rho = exp(-L / tau):
// sqrt((tau (1 - rho^2) - 2 L rho^2) / D).
void check_ou(const OuStats& s, double sigma, double tau, const double lags_s[3]) {
  const double d = s.duration_s;
  CHECK(std::abs(s.sd - sigma) < kSe * sigma * std::sqrt(tau / (2.0 * d)));
  for (int l = 0; l < 3; ++l) {
    const double rho = std::exp(-lags_s[l] / tau);
    const double se = std::sqrt((tau * (1 - rho * rho) - 2 * lags_s[l] * rho * rho) / d);
    CAPTURE(lags_s[l]);
    CHECK(std::abs(s.rho[l] - rho) < kSe * se);
  }
}

TEST_CASE("rate disturbance: OU with the configured std and correlation time, driving the loop") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.max_substep_s = 0.002;
  c.rate_loop.disturbance_rad_s = 0.25;
  c.rate_loop.disturbance_time_constant_s = 0.5;

  // What the rate loop sees is the disturbance signal itself, substep by substep.
  {
    TruthSim sim = make(c, 3);
    const double h = c.max_substep_s, kh = kParams.rate_gain_per_s * h;
    State prev = sim.state();
    double worst = 0.0;
    for (int k = 0; k < 1000; ++k) {
      sim.step(hover(), h);
      for (int a = 0; a < 3; ++a) {
        const double u = rate_input(prev[kRateP + a], sim.state()[kRateP + a], kh);
        worst = std::max(worst, std::abs(u - sim.rate_disturbance_rad_s()[a]));
      }
      prev = sim.state();
    }
    CHECK(worst < 1e-9);  // rounding of the recovery (1 / (1 - R) ~ 20)
  }

  const int lag_steps[3] = {25, 50, 100};  // 0.25, 0.5, 1 s at 10 ms
  const double lags_s[3] = {0.25, 0.5, 1.0};
  const OuStats s = ou_stats(
      c, [](const TruthSim& t) { return t.rate_disturbance_rad_s(); }, 40, 50.0, 0.01, lag_steps);
  MESSAGE("disturbance sd " << s.sd << " rho " << s.rho[0] << " " << s.rho[1] << " " << s.rho[2]);
  check_ou(s, 0.25, 0.5, lags_s);
}

TEST_CASE("wind gusts: OU with the configured std and correlation time, as a force") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.max_substep_s = 0.002;
  c.wind.gust_sigma_n = 0.005;
  c.wind.gust_time_constant_s = 0.5;

  // The gust is a world-frame force: a level vehicle's horizontal velocity changes by F h / m per
  // substep (RK4 is exact for a force held over the substep).
  {
    TruthSim sim = make(c, 3);
    const double h = c.max_substep_s, m = kParams.mass_kg;
    double worst = 0.0;
    for (int k = 0; k < 1000; ++k) {
      const State prev = sim.state();
      sim.step(hover(), h);
      for (int a = 0; a < 2; ++a) {
        const double f = (sim.state()[kVx + a] - prev[kVx + a]) * m / h;
        worst = std::max(worst, std::abs(f - sim.wind_force_n()[a]));
      }
    }
    CHECK(worst < 1e-12);  // velocity rounding (~1e-17 m/s) times m / h
  }

  const int lag_steps[3] = {25, 50, 100};
  const double lags_s[3] = {0.25, 0.5, 1.0};
  const OuStats s = ou_stats(
      c, [](const TruthSim& t) { return t.wind_force_n(); }, 40, 50.0, 0.01, lag_steps);
  MESSAGE("gust sd " << s.sd << " rho " << s.rho[0] << " " << s.rho[1] << " " << s.rho[2]);
  check_ou(s, 0.005, 0.5, lags_s);
}

TEST_CASE("thrust gain: per-flight draws are N(1, sigma), clipped to [min_gain, max_gain]") {
  const int n = 4000;
  SUBCASE("unclipped") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.thrust_gain.sigma = 0.1;
    double s1 = 0, s2 = 0;
    int within = 0;
    for (int seed = 0; seed < n; ++seed) {
      const double g = make(c, static_cast<std::uint64_t>(seed)).thrust_gain_draw();
      s1 += g;
      s2 += (g - 1.0) * (g - 1.0);
      within += std::abs(g - 1.0) < 0.1;
    }
    CHECK(std::abs(s1 / n - 1.0) < kSe * 0.1 / std::sqrt(n));
    CHECK(std::abs(std::sqrt(s2 / n) - 0.1) < kSe * 0.1 / std::sqrt(2.0 * n));
    // Normal: P(|x| < sigma) = 0.6827 (a uniform with the same std gives 0.577); binomial SE.
    const double p = 0.682689;
    CHECK(std::abs(within / static_cast<double>(n) - p) < kSe * std::sqrt(p * (1 - p) / n));
  }
  SUBCASE("clipped") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.thrust_gain.sigma = 0.3;
    c.thrust_gain.min_gain = 0.8;
    c.thrust_gain.max_gain = 1.2;
    int lo = 0, hi = 0;
    for (int seed = 0; seed < n; ++seed) {
      const double g = make(c, static_cast<std::uint64_t>(seed)).thrust_gain_draw();
      CHECK(g >= 0.8);
      CHECK(g <= 1.2);
      lo += g == 0.8;
      hi += g == 1.2;
    }
    // P(g0 < 0.8) = P(g0 > 1.2) = Phi(-0.2 / 0.3) = 0.2525.
    const double p = 0.5 * std::erfc(0.2 / 0.3 / std::sqrt(2.0));
    CHECK(std::abs(lo / static_cast<double>(n) - p) < kSe * std::sqrt(p * (1 - p) / n));
    CHECK(std::abs(hi / static_cast<double>(n) - p) < kSe * std::sqrt(p * (1 - p) / n));
  }
}

TEST_CASE("battery sag: the vertical acceleration falls at the configured rate") {
  // a_z(t) = g0 s(t) F / m - g with s = 1 - rate t: the acceleration measured over each 0.1 s
  // (velocity difference / 0.1, the mean of a linear function: its midpoint value) falls by
  // rate F / m per second.
  TruthSimConfig c = TruthSimConfig::ideal();
  c.battery_sag.rate_per_s = 0.01;
  TruthSim sim = make(c, 1);
  const double fm = static_cast<double>(static_cast<float>(kHover)) / kParams.mass_kg;
  for (int k = 0; k < 50; ++k) {
    const double v0 = sim.state()[kVz], t_mid = sim.time_s() + 0.05;
    sim.step(hover(), 0.1);
    const double a = (sim.state()[kVz] - v0) / 0.1;
    CHECK(a == doctest::Approx((1.0 - 0.01 * t_mid) * fm - kParams.gravity_m_s2).epsilon(1e-9));
  }
}

}  // namespace
}  // namespace pi2rh
