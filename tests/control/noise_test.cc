// The rollout noise of control/noise.h is standard normal: moments, independence of the pair, of
// neighbouring indices and of streams, and the tails, over 2^20 pairs. Tolerances are 5 standard
// errors of each estimator under the null hypothesis (n = 2^20 samples):
//   mean sqrt(1/n) = 9.8e-4, variance sqrt(2/n) = 1.4e-3, skewness sqrt(6/n) = 2.4e-3,
//   excess kurtosis sqrt(24/n) = 4.8e-3, correlation sqrt(1/n) = 9.8e-4,
//   a tail frequency p: sqrt(p (1 - p) / n).
// A false alarm has probability ~6e-7 per check; the draws are deterministic, so a pass is stable.
#include "control/noise.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

constexpr int kN = 1 << 20;
const double kSe = 1.0 / std::sqrt(static_cast<double>(kN));

struct Moments {
  double mean = 0, var = 0, skew = 0, exkurt = 0;
};

Moments moments(const std::vector<float>& g) {
  double m = 0;
  for (float v : g) m += v;
  m /= g.size();
  double m2 = 0, m3 = 0, m4 = 0;
  for (float v : g) {
    const double d = v - m, d2 = d * d;
    m2 += d2;
    m3 += d2 * d;
    m4 += d2 * d2;
  }
  m2 /= g.size();
  m3 /= g.size();
  m4 /= g.size();
  return {m, m2, m3 / std::pow(m2, 1.5), m4 / (m2 * m2) - 3.0};
}

double correlation(const std::vector<float>& a, const std::vector<float>& b) {
  const Moments ma = moments(a), mb = moments(b);
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += (a[i] - ma.mean) * (b[i] - mb.mean);
  return s / a.size() / std::sqrt(ma.var * mb.var);
}

void draw(std::uint32_t stream, std::vector<float>* g0, std::vector<float>* g1) {
  g0->resize(kN);
  g1->resize(kN);
  for (int i = 0; i < kN; ++i)
    gaussian_pair(stream, static_cast<std::uint32_t>(i), &(*g0)[i], &(*g1)[i]);
}

void check_standard_normal(const std::vector<float>& g) {
  const Moments m = moments(g);
  CHECK(std::abs(m.mean) < 5 * kSe);
  CHECK(std::abs(m.var - 1.0) < 5 * std::sqrt(2.0) * kSe);
  CHECK(std::abs(m.skew) < 5 * std::sqrt(6.0) * kSe);
  CHECK(std::abs(m.exkurt) < 5 * std::sqrt(24.0) * kSe);
  // Tails: P(|g| > 2) = 0.0455003, P(|g| > 3) = 0.0026998 (normal CDF).
  for (const auto& [z, p] : {std::pair{2.0, 0.0455003}, std::pair{3.0, 0.0026998}}) {
    int n = 0;
    for (float v : g) n += std::abs(v) > z;
    CAPTURE(z);
    CHECK(std::abs(static_cast<double>(n) / kN - p) < 5 * std::sqrt(p * (1 - p)) * kSe);
  }
}

TEST_CASE("gaussian_pair: both outputs are standard normal") {
  std::vector<float> g0, g1;
  draw(noise_stream(1, 0), &g0, &g1);
  SUBCASE("g0") { check_standard_normal(g0); }
  SUBCASE("g1") { check_standard_normal(g1); }
}

TEST_CASE("gaussian_pair: the pair, neighbouring indices and two streams are uncorrelated") {
  std::vector<float> g0, g1;
  draw(noise_stream(1, 0), &g0, &g1);
  CHECK(std::abs(correlation(g0, g1)) < 5 * kSe);
  // Squares too: Box-Muller's pair shares a radius, which a linear correlation would not see
  // if the angle were wrong; for independent normals corr(g0^2, g1^2) = 0.
  std::vector<float> s0(kN), s1(kN);
  for (int i = 0; i < kN; ++i) {
    s0[i] = g0[i] * g0[i];
    s1[i] = g1[i] * g1[i];
  }
  CHECK(std::abs(correlation(s0, s1)) < 5 * kSe);
  // Index i against i + 1 (the optimizer draws consecutive indices for one rollout).
  std::vector<float> a(g0.begin(), g0.end() - 1), b(g0.begin() + 1, g0.end());
  CHECK(std::abs(correlation(a, b)) < 5 * kSe);
  // The next iteration's stream.
  std::vector<float> h0, h1;
  draw(noise_stream(1, 1), &h0, &h1);
  CHECK(std::abs(correlation(g0, h0)) < 5 * kSe);
  // Another seed.
  draw(noise_stream(2, 0), &h0, &h1);
  CHECK(std::abs(correlation(g0, h0)) < 5 * kSe);
}

}  // namespace
}  // namespace pi2rh
