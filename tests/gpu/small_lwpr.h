// A small LWPR model of the analytic model's accelerations on the paper's inputs (phi, theta, psi,
// F), for the device tests that build their own (.cu, without tests/gpu/gpu_test_util.h): 5000
// samples of attitude in [-0.4, 0.4] rad and thrust in [thrust_lo, thrust_hi] N, targets with
// Gaussian noise of noise_std (m/s^2; 0: exact, no predictive variance to speak of).
#pragma once

#include <memory>
#include <random>
#include <span>

#include <doctest/doctest.h>

#include "learning/lwpr.h"
#include "learning/lwpr_flat_export.h"
#include "models/analytic_model.h"
#include "models/lwpr_model.h"

namespace pi2rh::gpu_test {

inline std::unique_ptr<LwprFlatQuad4> train_small_flat(float thrust_lo, float thrust_hi,
                                                       float noise_std) {
  Lwpr lwpr;
  LwprConfig cfg;
  cfg.n_in = 4;
  cfg.n_out = 3;
  cfg.init_D_spherical = 8.0;
  cfg.init_alpha = 50.0;
  cfg.w_gen = 0.2;
  cfg.norm_in = {1.0, 1.0, 1.0, 0.2};
  REQUIRE(lwpr.configure(cfg) == Status::kOk);
  AnalyticModel model;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(thrust_lo, thrust_hi);
  std::normal_distribution<float> noise(0.f, noise_std > 0.f ? noise_std : 1.f);
  for (int i = 0; i < 5000; ++i) {
    float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim];
    x[kRoll] = ang(rng);
    x[kPitch] = ang(rng);
    x[kYaw] = ang(rng);
    u[kThrust] = thr(rng);
    model.derivative(x, u, xd);
    const double in[4] = {x[kRoll], x[kPitch], x[kYaw], u[kThrust]};
    double y[3] = {xd[kVx], xd[kVy], xd[kVz]};
    if (noise_std > 0.f)
      for (double& v : y) v += noise(rng);
    REQUIRE(lwpr.update(std::span<const double>(in, 4), y) == Status::kOk);
  }
  auto flat = std::make_unique<LwprFlatQuad4>();
  REQUIRE(export_lwpr_flat(lwpr, *flat) == Status::kOk);
  return flat;
}

}  // namespace pi2rh::gpu_test
