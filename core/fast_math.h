// Float elementary functions for per-rollout code: branch-free polynomials that GCC vectorizes
// across rollouts (libm calls do not vectorize without -ffast-math) and that nvcc compiles for
// the device, so CPU and GPU rollouts evaluate the same arithmetic. Accuracy on the ranges used in
// rollouts: sin/cos ~2e-7 absolute for |x| < 1e4, exp 7.5e-8 (FMA) / 9.9e-8 relative on [-87, 88],
// log ~2e-7 absolute on [1e-30, 1]. Double overloads forward to libm (the simulator's truth stays
// exact). Polynomial coefficients: minimax fits in the style of Cephes (S. Moshier,
// sinf.c/expf.c/logf.c).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>

#include "core/hd.h"

namespace pi2rh {

PI2RH_HD float bits_to_float(std::uint32_t u) {
#if PI2RH_DEVICE_CODE && defined(__CUDA_ARCH__)
  return __uint_as_float(u);
#else
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
#endif
}

PI2RH_HD std::uint32_t float_to_bits(float f) {
#if PI2RH_DEVICE_CODE && defined(__CUDA_ARCH__)
  return __float_as_uint(f);
#else
  std::uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  return u;
#endif
}

// Round to nearest integer, as float, without libm (valid for |x| < 2^22).
PI2RH_HD float round_nearest(float x) {
  const float kMagic = 12582912.0f;  // 1.5 * 2^23
  return (x + kMagic) - kMagic;
}

// sin and cos of x together.
PI2RH_HD void fast_sincos(float x, float* s_out, float* c_out) {
  const float kTwoOverPi = 0.636619772367581343f;
  // pi/2 split in three parts (Cody-Waite) so r = x - j pi/2 stays exact for moderate |x|.
  const float kP1 = 1.5703125f, kP2 = 4.83751296997070312e-4f, kP3 = 7.54978995489188216e-8f;
  const float j = round_nearest(x * kTwoOverPi);
  const float r = ((x - j * kP1) - j * kP2) - j * kP3;
  const float r2 = r * r;
  const float s =
      r + r * r2 * (-1.6666654611e-1f + r2 * (8.3321608736e-3f + r2 * -1.9515295891e-4f));
  const float c =
      1.0f - 0.5f * r2 +
      r2 * r2 *
          (4.166664568298827e-2f + r2 * (-1.388731625493765e-3f + r2 * 2.443315711809948e-5f));
  const int q = static_cast<int>(j) & 3;
  *s_out = q == 0 ? s : (q == 1 ? c : (q == 2 ? -s : -c));
  *c_out = q == 0 ? c : (q == 1 ? -s : (q == 2 ? -c : s));
}

PI2RH_HD float fast_sin(float x) {
  float s, c;
  fast_sincos(x, &s, &c);
  return s;
}

PI2RH_HD float fast_cos(float x) {
  float s, c;
  fast_sincos(x, &s, &c);
  return c;
}

// e^x, saturating below -87 (to ~1.6e-38) and above 88. The one float exp of the code base (the
// rollout weights, the obstacle cost, LWPR activations on host and device). Branch-free: x log2(e)
// rounded by the 1.5 * 2^23 shift, a Cody-Waite reduction with ln 2 split in two, and Cephes
// expf's degree-7 minimax polynomial for e^r on |r| <= ln 2 / 2 in Horner form down to the last
// "p r + 1" (with FMA contraction that step rounds once), then an exact scaling by 2^n.
// Max relative error against std::exp over every float of [-87, 88]: 7.52e-8 (0.63 float ulp) with
// FMA contraction (-march=native builds, nvcc), 9.95e-8 without (tests/learning/lwpr_test.cc
// checks every 61st float). Carrying the rounding error of r would reach 7.3e-8 / 7.6e-8 at four
// more operations, 11% of an LWPR rollout step.
PI2RH_HD float fast_exp(float x) {
  x = clampv(x, -87.0f, 88.0f);
  const float kLog2e = 1.44269504088896341f;
  const float kLn2Hi = 0.693359375f, kLn2Lo = -2.12194440e-4f;  // kLn2Hi has 9 bits: n kLn2Hi exact
  const float n = round_nearest(x * kLog2e);
  const float r = (x - n * kLn2Hi) - n * kLn2Lo;
  float p = 1.9875691500e-4f;  // Cephes expf.c coefficients
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * r + 1.0f;
  p = p * r + 1.0f;
  return p * bits_to_float(static_cast<std::uint32_t>(static_cast<std::int32_t>(n) + 127) << 23);
}

// Natural log for x > 0 (finite, normal).
PI2RH_HD float fast_log(float x) {
  const std::uint32_t bits = float_to_bits(x);
  std::int32_t e = static_cast<std::int32_t>((bits >> 23) & 0xffu) - 127;
  float m = bits_to_float((bits & 0x007fffffu) | 0x3f800000u);  // mantissa in [1, 2)
  // Move m into [sqrt(1/2), sqrt(2)) so the polynomial argument is small.
  const bool big = m > 1.41421356f;
  m = big ? 0.5f * m : m;
  e = big ? e + 1 : e;
  const float f = m - 1.0f;
  const float f2 = f * f;
  const float p =
      f * f2 *
      (3.3333331174e-1f +
       f * (-2.4999993993e-1f +
            f * (2.0000714765e-1f +
                 f * (-1.6668057665e-1f +
                      f * (1.4249322787e-1f +
                           f * (-1.2420140846e-1f +
                                f * (1.1676998740e-1f +
                                     f * (-1.1514610310e-1f + f * 7.0376836292e-2f))))))));
  const float ef = static_cast<float>(e);
  return ef * -2.12194440e-4f + (p - 0.5f * f2) + f + ef * 0.693359375f;
}

// Overloads used by templated shared code: float goes through the polynomials above.
PI2RH_HD void sincos_any(float x, float* s, float* c) { fast_sincos(x, s, c); }
inline void sincos_any(double x, double* s, double* c) {
  *s = std::sin(x);
  *c = std::cos(x);
}

}  // namespace pi2rh
