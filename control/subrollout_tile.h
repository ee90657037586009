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
// s_m of sub-rollout m of rollout k0 + j: its step costs q + lambda scale ctrl in step order, then
// terminal_scale x the cost's terminal cost of its last state (when the cost has one). With
// step_cost set (per-step weighting) each sub-rollout's step costs (the terminal added into the
// last) go to sub_step, are summed from the end (pi2_suffix_sums) and the tile's cost-to-go rows
// step_cost[t][k0 + j] = subrollout_cost_to_go over the M sub-rollouts. Host only, no allocation.
#pragma once

#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>

#include "control/optimizer.h"
#include "control/pi2_weighting.h"
#include "control/rollout_sample.h"
#include "control/subrollout.h"
#include "core/types.h"
#include "models/dynamics.h"

namespace pi2rh {

// Costs with a terminal cost of the rollout's last state (the cost contract of
// control/sampling_optimizer.h).
template <class Cost>
concept HasTerminalCost = requires(const Cost& c, const float* x) {
  { c.terminal(x) } -> std::convertible_to<float>;
};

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
  float terminal_scale = 1.f;  // the terminal cost's factor (stall exploration)
  float* step_cost = nullptr;  // per-step weighting: [t_n][stride] cost-to-go rows; else null
  float* sub_step = nullptr;   // with step_cost: [m_n][t_n][W] scratch of the tile's sub-rollouts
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

// sub_step entry of sub-rollout m at step t, lane j (tile width W).
template <int W>
std::size_t sub_index(const SubrolloutTileArgs& a, int m, int t, int j) noexcept {
  return (static_cast<std::size_t>(m) * static_cast<std::size_t>(a.t_n) +
          static_cast<std::size_t>(t)) *
             W +
         static_cast<std::size_t>(j);
}

// Per-step weighting: sub-rollout m's step costs at step t.
template <int W>
void store_step(const SubrolloutTileArgs& a, int m, int t, const float (&stc)[W]) noexcept {
  float* out = &a.sub_step[sub_index<W>(a, m, t, 0)];
  for (int j = 0; j < W; ++j) out[j] = stc[j];
}

// Sub-rollout m's terminal cost at its last state xs into its cost and, per-step, its last step.
template <class Cost, int W>
void add_terminal(const Cost& cost, const SubrolloutTileArgs& a, int m, int j, const float* xs,
                  float* c) noexcept {
  if constexpr (HasTerminalCost<Cost>) {
    const float phi = a.terminal_scale * cost.terminal(xs);
    *c += phi;
    if (a.step_cost) a.sub_step[sub_index<W>(a, m, a.t_n - 1, j)] += phi;
  }
}

// Per-step weighting: the sub-rollouts' suffix sums (row by row from the end, so the adds run
// across the lanes: pi2_suffix_sums' adds), then the tile's cost-to-go rows.
template <int W>
void finish_cost_to_go(const SubrolloutTileArgs& a, int k0) noexcept {
  for (int m = 0; m < a.m_n; ++m) {
    for (int t = a.t_n - 2; t >= 0; --t) {
      float* row = &a.sub_step[sub_index<W>(a, m, t, 0)];
      const float* next = &a.sub_step[sub_index<W>(a, m, t + 1, 0)];
      for (int j = 0; j < W; ++j) row[j] = row[j] + next[j];
    }
  }
  for (int t = 0; t < a.t_n; ++t) {
    float* out =
        &a.step_cost[static_cast<std::size_t>(t) * a.stride + static_cast<std::size_t>(k0)];
    for (int j = 0; j < W; ++j)
      out[j] = subrollout_cost_to_go(&a.sub_step[j], a.m_n, a.t_n * W, W, t);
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
      alignas(64) float stc[W];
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
        stc[j] = q + lc[j];
        c[j] += stc[j];
      }
      if (a.step_cost) subrollout_detail::store_step<W>(a, m, t, stc);
    }
    for (int j = 0; j < W; ++j) {
      float xs[kStateDim];
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xs[i] = x[i][j];
      subrollout_detail::add_terminal<Cost, W>(cost, a, m, j, xs, &c[j]);
      cst[m][j] = c[j];
    }
  }
  if (a.step_cost) subrollout_detail::finish_cost_to_go<W>(a, k0);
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
      alignas(64) float stc[W];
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
        stc[j] = q + lc[j];
        cst[m][j] += stc[j];
      }
      if (a.step_cost) subrollout_detail::store_step<W>(a, m, t, stc);
    }
  }
  for (int m = 0; m < a.m_n; ++m) {
    for (int j = 0; j < W; ++j) {
      float xs[kStateDim];
      PI2RH_UNROLL
      for (int i = 0; i < 6; ++i) xs[kPx + i] = pv[m][i][j];
      PI2RH_UNROLL
      for (int i = kRoll; i < kStateDim; ++i) xs[i] = xa[i][j];
      subrollout_detail::add_terminal<Cost, W>(cost, a, m, j, xs, &cst[m][j]);
    }
  }
  if (a.step_cost) subrollout_detail::finish_cost_to_go<W>(a, k0);
}

}  // namespace pi2rh
