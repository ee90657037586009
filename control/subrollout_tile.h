// The CPU backend's sampled sub-rollouts (control/subrollout.h), one tile of W rollouts at a time,
// for control/sampling_optimizer.h. Two paths with the same arithmetic per sub-rollout step (the
// model's step() with noise), so they give the same costs bit for bit:
// - generic: any model with noise inputs; each sub-rollout m steps its own full state through
//   Model::step(x, u, dt, g) (a learned model with velocity inputs needs this: its sub-rollouts
//   differ in the model's inputs);
// - shared: learned models whose accelerations depend on attitude and thrust only
//   (shared_prediction()): the tile's attitude and rates, and the model's mean and sigma at each
//   step, are computed once per rollout (accel_tile) and only velocity, position and cost per
//   sub-rollout, M times less model work.
// Both write the clamped perturbations of the tile (as the mean path does) and cst[m][j], the cost
// s_m of sub-rollout m of rollout k0 + j. Host only, no allocation.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "control/optimizer.h"
#include "control/rollout_sample.h"
#include "control/subrollout.h"
#include "core/types.h"
#include "models/dynamics.h"

namespace pi2rh {

// What one iteration's sub-rollouts need besides the model and cost.
struct SubrolloutTileArgs {
  std::uint32_t stream = 0;      // the iteration's control noise stream
  std::uint32_t sub_stream = 0;  // subrollout_stream(stream)
  int t_n = 0, hold = 1, m_n = 1;
  float dt = 0.f, lam_ctrl = 0.f;
  float sd[kControlDim] = {}, inv_var[kControlDim] = {}, hover[kControlDim] = {};
  float x0[kStateDim] = {};
  const Control* nominal = nullptr;
  float* eps = nullptr;  // [t_n][kControlDim][stride]
  std::size_t stride = 0;
};

namespace subrollout_detail {

// Samples the controls of the tile at step t (sample_control for each lane), writing the
// perturbations; returns them in u[c][j] and lambda scale ctrl in lc[j].
template <class Model, int W>
void sample_tile(const Model& model, const SubrolloutTileArgs& a, int k0, int t,
                 float (&u)[kControlDim][W], float (&lc)[W]) noexcept {
  const Control nom = a.nominal[t];
  float gain[kControlDim];
  for (int c = 0; c < kControlDim; ++c) gain[c] = (nom[c] - a.hover[c]) * a.inv_var[c];
  // Perturbations into a local tile first (no aliasing with u: the lane loop vectorizes).
  alignas(64) float el[kControlDim][W];
  float* const e[kControlDim] = {el[0], el[1], el[2], el[3]};
  const QuadParams params = model.params();
  for (int j = 0; j < W; ++j) {
    float uj[kControlDim];
    const float ctrl =
        sample_control(a.stream, k0 + j, t, a.t_n, a.hold, nom.v, a.sd, gain, params, e, j, uj);
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) u[c][j] = uj[c];
    lc[j] = a.lam_ctrl * ctrl;
  }
  for (int c = 0; c < kControlDim; ++c) {
    float* out = &a.eps[(static_cast<std::size_t>(t) * kControlDim + c) * a.stride +
                        static_cast<std::size_t>(k0)];
    for (int j = 0; j < W; ++j) out[j] = el[c][j];
  }
}

}  // namespace subrollout_detail

template <class Model, class Cost, int W>
void generic_subrollout_tile(const Model& model, const Cost& cost, const SubrolloutTileArgs& a,
                             int k0, float (&cst)[kMaxSubrollouts][W]) noexcept {
  static_assert(Model::kNoiseDim >= 1 && Model::kNoiseDim <= kSubrolloutNoiseDim);
  for (int m = 0; m < a.m_n; ++m) {
    alignas(64) float x[kStateDim][W];
    alignas(64) float c[W];
    alignas(64) int cr[W];
    for (int i = 0; i < kStateDim; ++i)
      for (int j = 0; j < W; ++j) x[i][j] = a.x0[i];
    for (int j = 0; j < W; ++j) {
      c[j] = 0.f;
      cr[j] = 0;
    }
    for (int t = 0; t < a.t_n; ++t) {
      alignas(64) float u[kControlDim][W];
      alignas(64) float lc[W];
      subrollout_detail::sample_tile(model, a, k0, t, u, lc);
      for (int j = 0; j < W; ++j) {
        float g[kSubrolloutNoiseDim], xs[kStateDim];
        const float uj[kControlDim] = {u[0][j], u[1][j], u[2][j], u[3][j]};
        subrollout_normals(a.sub_stream, k0 + j, m, t, a.m_n, a.t_n, g);
        PI2RH_UNROLL
        for (int i = 0; i < kStateDim; ++i) xs[i] = x[i][j];
        model.step(xs, uj, a.dt, g);
        PI2RH_UNROLL
        for (int i = 0; i < kStateDim; ++i) x[i][j] = xs[i];
        int crj = cr[j];
        const float q = cost.running(xs, uj, &crj);
        cr[j] = crj;
        c[j] += q + lc[j];
      }
    }
    for (int j = 0; j < W; ++j) cst[m][j] = c[j];
  }
}

template <class Model, class Cost, int W>
void shared_subrollout_tile(const Model& model, const Cost& cost, const SubrolloutTileArgs& a,
                            int k0, float (&cst)[kMaxSubrollouts][W]) noexcept {
  // Attitude and rates of the tile's rollouts (their position and velocity entries are unused),
  // and position and velocity of every sub-rollout.
  alignas(64) float xa[kStateDim][W];
  alignas(64) float pv[kMaxSubrollouts][6][W];
  alignas(64) int cr[kMaxSubrollouts][W];
  for (int i = 0; i < kStateDim; ++i)
    for (int j = 0; j < W; ++j) xa[i][j] = a.x0[i];
  for (int m = 0; m < a.m_n; ++m) {
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < W; ++j) pv[m][i][j] = a.x0[kPx + i];
    for (int j = 0; j < W; ++j) {
      cr[m][j] = 0;
      cst[m][j] = 0.f;
    }
  }
  for (int t = 0; t < a.t_n; ++t) {
    alignas(64) float u[kControlDim][W];
    alignas(64) float lc[W];
    subrollout_detail::sample_tile(model, a, k0, t, u, lc);
    alignas(64) float xdot[kStateDim][W];
    alignas(64) float sd[3][W];
    model.template accel_tile<W>(xa, u, xdot, sd);
    for (int o = 0; o < 3; ++o)
      for (int j = 0; j < W; ++j) sd[o][j] = sqrtf(sd[o][j]);
    for (int i = kRoll; i < kStateDim; ++i)
      for (int j = 0; j < W; ++j) xa[i][j] += a.dt * xdot[i][j];
    // Three simple lane loops per sub-rollout (noise, motion, cost), so that each vectorizes.
    for (int m = 0; m < a.m_n; ++m) {
      alignas(64) float gn[kSubrolloutNoiseDim][W];
      for (int j = 0; j < W; ++j) {
        float g[kSubrolloutNoiseDim];
        subrollout_normals(a.sub_stream, k0 + j, m, t, a.m_n, a.t_n, g);
        for (int o = 0; o < kSubrolloutNoiseDim; ++o) gn[o][j] = g[o];
      }
      for (int o = 0; o < 3; ++o) {
        for (int j = 0; j < W; ++j) {
          // Model::step's Euler update: p += dt v (the old v), v += dt (mean + sigma g).
          const float v = pv[m][3 + o][j];
          const float acc = xdot[kVx + o][j] + sd[o][j] * gn[o][j];
          pv[m][o][j] = pv[m][o][j] + a.dt * v;
          pv[m][3 + o][j] = v + a.dt * acc;
        }
      }
      for (int j = 0; j < W; ++j) {
        float xs[kStateDim];
        PI2RH_UNROLL
        for (int i = 0; i < 6; ++i) xs[kPx + i] = pv[m][i][j];
        PI2RH_UNROLL
        for (int i = kRoll; i < kStateDim; ++i) xs[i] = xa[i][j];
        const float uj[kControlDim] = {u[0][j], u[1][j], u[2][j], u[3][j]};
        int crj = cr[m][j];
        const float q = cost.running(xs, uj, &crj);
        cr[m][j] = crj;
        cst[m][j] += q + lc[j];
      }
    }
  }
}

}  // namespace pi2rh
