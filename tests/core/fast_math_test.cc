#include "core/fast_math.h"

#include <cmath>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

TEST_CASE("fast_sincos matches libm over rollout ranges") {
  double worst = 0.0;
  for (int i = -200000; i <= 200000; ++i) {
    const float x = static_cast<float>(i) * 1e-3f;  // [-200, 200] rad
    float s, c;
    fast_sincos(x, &s, &c);
    worst = std::fmax(worst, std::fabs(s - std::sin(static_cast<double>(x))));
    worst = std::fmax(worst, std::fabs(c - std::cos(static_cast<double>(x))));
  }
  // A few float ulps near 1 (ulp(1) = 1.2e-7); range reduction error grows slowly with |x|.
  CHECK(worst < 5e-7);
}

TEST_CASE("fast_exp matches libm in relative error") {
  double worst = 0.0;
  for (int i = -8700; i <= 8800; ++i) {
    const float x = static_cast<float>(i) * 0.01f;
    const double ref = std::exp(static_cast<double>(x));
    worst = std::fmax(worst, std::fabs(fast_exp(x) - ref) / ref);
  }
  CHECK(worst < 5e-7);
  CHECK(fast_exp(-1000.0f) < 1e-37f);
  CHECK(fast_exp(-1000.0f) >= 0.0f);
  CHECK(fast_exp(0.0f) == doctest::Approx(1.0f).epsilon(1e-7));
}

TEST_CASE("fast_log matches libm on (0, 1] and beyond") {
  double worst = 0.0;
  for (int i = 1; i <= 100000; ++i) {
    const float x = static_cast<float>(i) * 1e-5f;
    worst = std::fmax(worst, std::fabs(fast_log(x) - std::log(static_cast<double>(x))));
  }
  for (float x = 1e-30f; x < 1e30f; x *= 1.37f) {
    const double ref = std::log(static_cast<double>(x));
    worst = std::fmax(worst, std::fabs(fast_log(x) - ref) / std::fmax(1.0, std::fabs(ref)));
  }
  CHECK(worst < 1e-6);
}

}  // namespace
}  // namespace pi2rh
