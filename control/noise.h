// Counter-based Gaussian noise for rollouts: every sample is a pure function of (stream, index),
// so results do not depend on how rollouts are split across threads or GPU blocks, and a seed
// reproduces a plan exactly. Hash: Wellons' "lowbias32" integer mix
// (nullprogram.com/blog/2018/07/31); Gaussians by Box-Muller with the polynomials of
// core/fast_math.h. Vectorizes; host/device.
#pragma once

#include <cstdint>

#include "core/fast_math.h"
#include "core/hd.h"

namespace pi2rh {

PI2RH_HD std::uint32_t hash32(std::uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

// A stream id for one optimizer iteration from a 64-bit seed and a call counter.
PI2RH_HD std::uint32_t noise_stream(std::uint64_t seed, std::uint32_t counter) {
  const std::uint32_t s = hash32(static_cast<std::uint32_t>(seed) ^
                                 hash32(static_cast<std::uint32_t>(seed >> 32) + 0x9e3779b9U));
  return hash32(s ^ hash32(counter * 0x85ebca6bU + 0x27d4eb2fU));
}

// Two independent standard normals for (stream, index).
PI2RH_HD void gaussian_pair(std::uint32_t stream, std::uint32_t index, float* g0, float* g1) {
  const std::uint32_t h1 = hash32(stream ^ hash32(2U * index));
  const std::uint32_t h2 = hash32(stream ^ hash32(2U * index + 1U));
  const float kInv24 = 5.9604644775390625e-8f;                   // 2^-24
  const float u1 = static_cast<float>((h1 >> 8) + 1U) * kInv24;  // (0, 1]
  const float u2 = static_cast<float>(h2 >> 8) * kInv24;         // [0, 1)
  const float r = sqrtf(-2.0f * fast_log(u1));
  float s, c;
  fast_sincos(6.28318530717958648f * u2, &s, &c);
  *g0 = r * c;
  *g1 = r * s;
}

}  // namespace pi2rh
