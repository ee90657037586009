// The device data of the CUDA backend and the work of its kernels as host/device functions
// (no CUDA API here): the kernels in gpu/cuda_kernels.cuh and gpu/cuda_fast_kernel.cuh call them
// per thread between barriers, and tests/gpu/fast_emulation_test.cc runs the same functions on
// the host, thread after thread and phase after phase, against the CPU backend, so the kernels'
// logic is checked on machines without a GPU too.
//
// The fast kernel's factored rollout. For models whose accelerations depend on attitude and
// thrust only (the analytic model; LWPR without velocity inputs, LwprModelT::shared_prediction())
// a rollout splits into
//   1. its controls u_t (independent across t),
//   2. its attitude and rates (a short recursion over t that never sees the accelerations),
//   3. the model's mean and sigma of the accelerations at each (output, t), shared by the
//      rollout's M sub-rollouts (independent across t: the receptive-field work runs in parallel),
//   4. per sub-rollout: the velocity increments (noise drawn in parallel), velocity and position
//      (a recursion of a few operations per step), the running cost of each step (in parallel),
//      then the step-ordered cost sum with the sticky crash flag,
//   5. the rollout's cost, the mean over its sub-rollouts; with per-step weighting also its
//      cost-to-go at every step, the mean of its sub-rollouts' (control/subrollout.h).
// A block holds `rpb` rollouts; each phase loops over its items with the block's threads, the
// intermediates in shared memory. Every value is computed with the float operations of
// Model::step and the cost, in the CPU backend's order (control/sampling_optimizer.h,
// control/subrollout_tile.h), so the costs equal the CPU's bit for bit.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "control/cost.h"
#include "control/distance_field.h"
#include "control/optimizer.h"
#include "control/pi2_weighting.h"
#include "control/rollout_sample.h"
#include "control/subrollout.h"
#include "control/task.h"
#include "core/hd.h"
#include "core/types.h"
#include "models/analytic_model.h"
#include "models/lwpr_model.h"
#include "models/rigid_body.h"

namespace pi2rh::cuda {

// The device-side state of one plan(): uploaded whole (x0, goal, the plan's exploration and
// terminal field, the iterations' noise streams, failure flag cleared, nominal) and downloaded
// whole (nominal, statistics, failure flag). ~3 KB each way. Everything a plan changes lives here
// (gpu/plan_inputs.h fills it), so the kernels' arguments stay fixed and the whole plan()
// replays as one CUDA graph whose upload node reads the new values each launch.
struct DevBlock {
  float x0[kStateDim];
  float goal[3];
  int failed_iteration;  // 0: none; i + 1: iteration i had no usable weights (later ones skip)
  float min_cost, mean_cost, effective_samples;
  // The plan's exploration (stall_exploration, control/optimizer.h): noise std per channel, its
  // 1 / std^2 (the control-cost term), and the terminal cost's factor.
  float sd[kControlDim], inv_var[kControlDim];
  float terminal_scale;
  DistanceFieldView field;  // the goal's distance field (device memory); d null: no terminal cost
  std::uint32_t stream[kMaxOptimizerIterations];  // noise_stream(seed, counter + i)
  float nominal[kMaxHorizon][kControlDim];
};
static_assert(std::is_trivially_copyable_v<DevBlock>);

// Per-optimizer constants of the rollout kernels, passed by value (the noise std, which the
// stall exploration changes per plan, is in DevBlock).
struct RolloutArgs {
  int k, t_n, hold, m_n;
  float dt;
  float hover[kControlDim];
  float lam_ctrl;
};

// The cost of this plan: the goal and its distance field from the device block.
PI2RH_HD void plan_cost(NavigationCost* cost, const DevBlock* blk) {
  PI2RH_UNROLL
  for (int i = 0; i < 3; ++i) cost->goal.position_m[i] = blk->goal[i];
  cost->active = blk->field;
}

// eps row pointers of rollout k at step t ([t][c][k] layout).
PI2RH_HD void eps_rows(float* eps, int k_n, int t, int k, float* e[kControlDim]) {
  const size_t kk = static_cast<size_t>(k_n);
  const size_t row = static_cast<size_t>(t) * kControlDim * kk + static_cast<size_t>(k);
  PI2RH_UNROLL
  for (int c = 0; c < kControlDim; ++c) e[c] = &eps[row + static_cast<size_t>(c) * kk];
}

// The rollout's control at step t (sample_control) from the device block's nominal; returns the
// control-cost sum before its lambda scale factor.
template <class Model>
PI2RH_HD float block_sample(const Model& model, const RolloutArgs& a, const DevBlock* blk,
                            std::uint32_t stream, int k, int t, float* const* e, float* u) {
  float nom[kControlDim], gain[kControlDim];
  PI2RH_UNROLL
  for (int c = 0; c < kControlDim; ++c) {
    nom[c] = blk->nominal[t][c];
    gain[c] = (nom[c] - a.hover[c]) * blk->inv_var[c];
  }
  return sample_control(stream, k, t, a.t_n, a.hold, nom, blk->sd, gain, model.params(), e, 0, u);
}

// --- the weighted update in the CPU's order -----------------------------------------------------

// SamplingOptimizer::accumulate_update and iterate(): lane l of each block of kUpdateBlock
// rollouts sums its rollouts k = l mod kLanes in order; lane l of the total adds the blocks in
// order; a fixed tree adds the lanes. w is step t's weight row: the one row (total weighting) or
// row t of the per-step weights.
inline constexpr int kLanes = 16, kUpdateBlock = 256;
inline constexpr int kUpdateThreads = kControlDim * kLanes;

// The block partial of rollout block b for (t, c, lane l): the kUpdateBlock / kLanes products of
// its rollouts added in rollout order. Every load is issued before the first add (one memory
// latency per partial instead of one per rollout: the adds still run in order, so the sum is the
// serial loop's to the bit).
inline constexpr int kPerLane = kUpdateBlock / kLanes;
PI2RH_HD float block_partial(const float* eps, const float* w, int n, int t, int c, int l, int b) {
  const float* e = eps + (static_cast<size_t>(t) * kControlDim + static_cast<size_t>(c)) *
                             static_cast<size_t>(n);
  const int k0 = b * kUpdateBlock + l;
  float wv[kPerLane], ev[kPerLane];
  PI2RH_UNROLL
  for (int j = 0; j < kPerLane; ++j) {
    const int k = k0 + j * kLanes;
    wv[j] = k < n ? w[k] : 0.f;
    ev[j] = k < n ? e[k] : 0.f;
  }
  float acc = 0.f;
  PI2RH_UNROLL
  for (int j = 0; j < kPerLane; ++j) {
    if (k0 + j * kLanes < n) acc += wv[j] * ev[j];
  }
  return acc;
}

// SamplingOptimizer::tree_sum over the kLanes lane sums.
PI2RH_HD float lane_tree(const float* lanes) {
  float s[kLanes / 2];
  for (int i = 0; i < kLanes / 2; ++i) s[i] = lanes[i] + lanes[i + kLanes / 2];
  for (int h = kLanes / 4; h >= 1; h /= 2)
    for (int i = 0; i < h; ++i) s[i] += s[i + h];
  return s[0];
}

// --- the fast kernel's phases -------------------------------------------------------------------

inline constexpr int kFastThreads = 256;
// Blocks a multiprocessor must hold at once (caps the kernel at 64 registers a thread: 4 blocks of
// 8 warps, half the SM's warp slots).
inline constexpr int kFastBlocksPerSm = 4;

struct FastArgs {
  RolloutArgs r;
  int rpb;         // rollouts per block
  int p;           // the next power of two >= M
  int sampled;     // 1: sub-rollouts draw model noise (variance mixture or confidence)
  int tile_order;  // 1: the cost sum of the CPU's LWPR mean tile path (control cost first)
  int per_step;    // 1: per-step weighting (the sub-rollouts' cost-to-go, the rollouts' rows)
  float terminal_weight;  // NavigationCost::terminal_weight (the field is in DevBlock)
  CostParams cost;
  Arena arena;
};

// Shared-memory floats a block needs.
PI2RH_HD size_t fast_smem_floats(int rpb, int t_n, int m_n, int p) {
  const size_t r = static_cast<size_t>(rpb), t = static_cast<size_t>(t_n);
  return r * t * (kControlDim + 1 + 3 + 3) + r * (t + 1) * 6 +
         r * static_cast<size_t>(m_n) * t * 6 + r * static_cast<size_t>(p);
}

// A block's view of its shared memory.
struct FastView {
  float* u;    // [rpb][T][4] controls
  float* lc;   // [rpb][T] lambda scale ctrl
  float* att;  // [rpb][T + 1][6] attitude and rates
  float* acc;  // [rpb][T][3] mean accelerations
  float* sd;   // [rpb][T][3] their sigma
  // [rpb M][T][6] per sub-rollout step: position and velocity (4b); then the step's state cost
  // without crash and its contact in 0 and 1, at the last step the terminal cost in 2 (4c); with
  // per-step weighting the step cost and then the sub-rollout's cost-to-go in 3 (4d).
  float* sub;
  float* cost;  // [rpb][p] sub-rollout costs
  int r0, nr;   // the block's first rollout and its number of rollouts
};

PI2RH_HD FastView fast_view(float* sm, const FastArgs& a, int block) {
  const int rpb = a.rpb, t_n = a.r.t_n;
  FastView v;
  v.u = sm;
  v.lc = v.u + rpb * t_n * kControlDim;
  v.att = v.lc + rpb * t_n;
  v.acc = v.att + rpb * (t_n + 1) * 6;
  v.sd = v.acc + rpb * t_n * 3;
  v.sub = v.sd + rpb * t_n * 3;
  v.cost = v.sub + static_cast<size_t>(rpb) * a.r.m_n * t_n * 6;
  v.r0 = block * rpb;
  v.nr = a.r.k - v.r0 < rpb ? a.r.k - v.r0 : rpb;
  return v;
}

template <class Model>
inline constexpr bool kIsLwpr = !std::is_same_v<Model, AnalyticModel>;

// Mean (and sigma when kVar) of output o at attitude/rates xa (roll .. r) and control u.
template <bool kVar, class Model>
PI2RH_HD void fast_accel(const Model& model, const float* xa, const float* u, int o, float* mean,
                         float* sd) {
  float x[kStateDim] = {};
  PI2RH_UNROLL
  for (int i = 0; i < 6; ++i) x[kRoll + i] = xa[i];
  float xdot[kStateDim];
  const QuadParams& p = model.params();
  rigid_body_derivative<float>(x, u, u[kThrust], p.mass_kg, p.gravity_m_s2, p.rate_gain_per_s,
                               nullptr, xdot);
  // (A run-time index into xdot would move it to local memory on the GPU.)
  const float prior = o == 0 ? xdot[kVx] : (o == 1 ? xdot[kVy] : xdot[kVz]);
  if constexpr (kIsLwpr<Model>) {
    float xn[Model::FlatType::kMaxIn];
    model.normalized_input(x, u, xn);
    float var = 0.f;
    lwpr_output<kVar>(*model.flat, o, xn, prior, model.variance, mean, &var);
    if constexpr (kVar) *sd = sqrtf(var);
  } else {
    *mean = prior;
    if constexpr (kVar) *sd = 0.f;
  }
}

// 1. Controls, perturbations (to global) and the control-cost term.
template <class Model>
PI2RH_HD void fast_controls(const Model& model, const FastArgs& a, const DevBlock* blk,
                            std::uint32_t stream, const FastView& v, float* eps, int tid, int nt) {
  const int T = a.r.t_n;
  for (int i = tid; i < v.nr * T; i += nt) {
    const int t = i / v.nr, r = i % v.nr, k = v.r0 + r;
    float* e[kControlDim];
    eps_rows(eps, a.r.k, t, k, e);
    float u[kControlDim];
    const float ctrl = block_sample(model, a.r, blk, stream, k, t, e, u);
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) v.u[(r * T + t) * kControlDim + c] = u[c];
    v.lc[r * T + t] = a.r.lam_ctrl * ctrl;
  }
}

// 2. Attitude and rates: Model::step's Euler update of those components.
template <class Model>
PI2RH_HD void fast_attitude(const Model& model, const FastArgs& a, const DevBlock* blk,
                            const FastView& v, int tid, int nt) {
  const int T = a.r.t_n;
  const QuadParams& p = model.params();
  for (int r = tid; r < v.nr; r += nt) {
    float x[kStateDim];
    PI2RH_UNROLL
    for (int i = 0; i < kStateDim; ++i) x[i] = blk->x0[i];
    for (int t = 0; t < T; ++t) {
      float* at = &v.att[(r * (T + 1) + t) * 6];
      PI2RH_UNROLL
      for (int i = 0; i < 6; ++i) at[i] = x[kRoll + i];
      const float* u = &v.u[(r * T + t) * kControlDim];
      float xdot[kStateDim];
      rigid_body_derivative<float>(x, u, u[kThrust], p.mass_kg, p.gravity_m_s2, p.rate_gain_per_s,
                                   nullptr, xdot);
      PI2RH_UNROLL
      for (int i = kRoll; i < kStateDim; ++i) x[i] += a.r.dt * xdot[i];
    }
    float* last = &v.att[(r * (T + 1) + T) * 6];
    PI2RH_UNROLL
    for (int i = 0; i < 6; ++i) last[i] = x[kRoll + i];
  }
}

// 3. Mean and sigma of the accelerations at every (output, rollout, step); the output varies
// slowest, so a warp reads one output's receptive fields at one address (a broadcast).
template <class Model>
PI2RH_HD void fast_accelerations(const Model& model, const FastArgs& a, const FastView& v, int tid,
                                 int nt) {
  const int T = a.r.t_n;
  for (int i = tid; i < 3 * v.nr * T; i += nt) {
    const int o = i / (v.nr * T), rt = i % (v.nr * T), r = rt / T, t = rt % T;
    const float* att = &v.att[(r * (T + 1) + t) * 6];
    const float* u = &v.u[(r * T + t) * kControlDim];
    float mean, sd = 0.f;
    if (a.sampled)
      fast_accel<true>(model, att, u, o, &mean, &sd);
    else
      fast_accel<false>(model, att, u, o, &mean, &sd);
    v.acc[(r * T + t) * 3 + o] = mean;
    v.sd[(r * T + t) * 3 + o] = sd;
  }
}

// 4a. Sampled: each sub-rollout step's velocity increment dt (mean + sigma g).
PI2RH_HD void fast_noise(const FastArgs& a, std::uint32_t stream, const FastView& v, int tid,
                         int nt) {
  const int T = a.r.t_n, M = a.r.m_n;
  const std::uint32_t sub = subrollout_stream(stream);
  for (int i = tid; i < v.nr * M * T; i += nt) {
    const int s = i / T, t = i % T, r = s / M, m = s % M;
    float g[kSubrolloutNoiseDim];
    subrollout_normals(sub, v.r0 + r, m, t, M, T, g);
    PI2RH_UNROLL
    for (int o = 0; o < 3; ++o) {
      const float acc = v.acc[(r * T + t) * 3 + o] + v.sd[(r * T + t) * 3 + o] * g[o];
      v.sub[(s * T + t) * 6 + 3 + o] = a.r.dt * acc;
    }
  }
}

// 4b. Velocity and position: p += dt v (the old v), v += dt a.
PI2RH_HD void fast_motion(const FastArgs& a, const DevBlock* blk, const FastView& v, int tid,
                          int nt) {
  const int T = a.r.t_n, M = a.r.m_n;
  for (int s = tid; s < v.nr * M; s += nt) {
    const int r = s / M;
    float p[3], vel[3];
    PI2RH_UNROLL
    for (int o = 0; o < 3; ++o) {
      p[o] = blk->x0[kPx + o];
      vel[o] = blk->x0[kVx + o];
    }
    for (int t = 0; t < T; ++t) {
      float* st = &v.sub[(s * T + t) * 6];
      PI2RH_UNROLL
      for (int o = 0; o < 3; ++o) {
        const float dv = a.sampled ? st[3 + o] : a.r.dt * v.acc[(r * T + t) * 3 + o];
        const float p_new = p[o] + a.r.dt * vel[o];
        const float v_new = vel[o] + dv;
        p[o] = p_new;
        vel[o] = v_new;
        st[o] = p_new;
        st[3 + o] = v_new;
      }
    }
  }
}

// 4c. The running cost of every sub-rollout step without the crash term, and its contact.
PI2RH_HD void fast_step_costs(const FastArgs& a, const CostParams& cp, const Arena& arena,
                              const DevBlock* blk, const FastView& v, int tid, int nt) {
  const int T = a.r.t_n, M = a.r.m_n;
  const float goal[3] = {blk->goal[0], blk->goal[1], blk->goal[2]};
  for (int i = tid; i < v.nr * M * T; i += nt) {
    const int s = i / T, t = i % T, r = s / M;
    float* st = &v.sub[(s * T + t) * 6];
    const float* att = &v.att[(r * (T + 1) + t + 1) * 6];
    float x[kStateDim];
    PI2RH_UNROLL
    for (int j = 0; j < 6; ++j) {
      x[kPx + j] = st[j];
      x[kRoll + j] = att[j];
    }
    const float base = state_cost_base<true>(cp, arena, x, goal);
    const bool hit = arena_hit<float, true>(arena, x[kPx], x[kPy], x[kPz]);
    st[0] = base;
    st[1] = hit ? 1.f : 0.f;
    // The terminal cost of the last state, as SamplingOptimizer adds it.
    if (t == T - 1)
      st[2] = blk->terminal_scale * navigation_terminal(blk->field, a.terminal_weight, x);
  }
}

// 4d. Each sub-rollout's cost in step order, with the sticky crash flag, then its terminal cost;
// per-step, its step costs (the terminal added into the last) summed from the end.
PI2RH_HD void fast_sub_costs(const FastArgs& a, const CostParams& cp, const FastView& v, int tid,
                             int nt) {
  const int T = a.r.t_n, M = a.r.m_n;
  for (int s = tid; s < v.nr * M; s += nt) {
    const int r = s / M, m = s % M;
    int cr = 0;
    float c = 0.f;
    for (int t = 0; t < T; ++t) {
      float* st = &v.sub[(s * T + t) * 6];
      cr |= st[1] != 0.f ? 1 : 0;
      const float q = with_crash(cp, st[0], cr);
      const float lc = v.lc[r * T + t];
      const float stc = q + lc;
      if (a.tile_order) {
        c += lc;
        c += q;
      } else {
        c += stc;
      }
      if (a.per_step) st[3] = stc;
    }
    float* last = &v.sub[(s * T + T - 1) * 6];
    const float phi = last[2];
    c += phi;
    if (a.per_step) {
      last[3] += phi;
      pi2_suffix_sums(&v.sub[s * T * 6 + 3], T, 6);
    }
    v.cost[r * a.p + m] = c;
  }
}

// 5. The rollouts' costs: the mean over their sub-rollouts.
PI2RH_HD void fast_rollout_costs(const FastArgs& a, const FastView& v, float* cost_out, int tid,
                                 int nt) {
  for (int r = tid; r < v.nr; r += nt)
    cost_out[v.r0 + r] = subrollout_mean(&v.cost[r * a.p], a.r.m_n);
}

// 5b. Per-step weighting: the rollouts' cost-to-go rows step_cost[t][k] (after 4d's barrier, with
// 5 in the same phase).
PI2RH_HD void fast_step_cost_to_go(const FastArgs& a, const FastView& v, float* step_cost, int tid,
                                   int nt) {
  const int T = a.r.t_n, M = a.r.m_n;
  for (int i = tid; i < v.nr * T; i += nt) {
    const int t = i / v.nr, r = i % v.nr;
    step_cost[static_cast<size_t>(t) * static_cast<size_t>(a.r.k) + static_cast<size_t>(v.r0 + r)] =
        subrollout_cost_to_go(&v.sub[r * M * T * 6 + 3], M, T * 6, 6, t);
  }
}

}  // namespace pi2rh::cuda
