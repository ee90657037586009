// The dynamics-model contract the optimizer's rollouts are written against (a compile-time
// interface: templates, no virtual calls, so the same model runs in CPU and CUDA rollouts).
//
// A model type D provides:
//   static constexpr int kNoiseDim;        // standard-normal inputs per step for sampled
//                                          // sub-rollouts (0: deterministic model)
//   PI2RH_HD void step(float x[kStateDim], const float u[kControlDim], float dt_s,
//                      const float* noise) const noexcept;
//     Advances x in place by dt_s under control u (already clamped to the limits). noise points to
//     kNoiseDim standard normals, or is null for the mean prediction.
//   const QuadParams& params() const;      // limits and hover thrust for the optimizer
// D is trivially copyable so it can be passed by value to a CUDA kernel.
#pragma once

#include <concepts>
#include <type_traits>

#include "core/types.h"
#include "models/quad_params.h"

namespace pi2rh {

template <typename D>
concept DynamicsModel = std::is_trivially_copyable_v<D> &&
    requires(const D d, float* x, const float* u) {
  { D::kNoiseDim } -> std::convertible_to<int>;
  {d.step(x, u, 0.02f, u)};
  { d.params() } -> std::convertible_to<const QuadParams&>;
};

// Clamp a control to the vehicle's limits (done inside every rollout, before step()).
PI2RH_HD void clamp_control(const QuadParams& p, float u[kControlDim]) {
  u[kCmdP] = clampv(u[kCmdP], -p.max_rate_rp_rad_s, p.max_rate_rp_rad_s);
  u[kCmdQ] = clampv(u[kCmdQ], -p.max_rate_rp_rad_s, p.max_rate_rp_rad_s);
  u[kCmdR] = clampv(u[kCmdR], -p.max_rate_yaw_rad_s, p.max_rate_yaw_rad_s);
  u[kThrust] = clampv(u[kThrust], p.min_thrust_n, p.max_thrust_n());
}

}  // namespace pi2rh
