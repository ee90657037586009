// The warm start every optimizer backend keeps on the host between plan() calls: the nominal
// control sequence, shifted by the steps that actually elapsed (from the state stamps) with the
// tail filled with hover, and the hand-out of a finished plan. One implementation so the CPU
// (control/sampling_optimizer.h) and CUDA (gpu/cuda_optimizer.cu) backends shift and emit alike.
// Host only; noexcept, no allocation.
#pragma once

#include <algorithm>
#include <cmath>

#include "core/types.h"

namespace pi2rh {

struct WarmStart {
  Control nominal[kMaxHorizon] = {};
  bool have_plan = false;  // a plan was handed out since the last reset()
  TimeNs last_t0_ns = 0;   // the stamp of that plan

  // Every step hover (rates 0, hover thrust); the next plan starts from it unshifted.
  void reset(float hover_thrust_n) noexcept {
    for (Control& u : nominal) {
      u = Control{};
      u[kThrust] = hover_thrust_n;
    }
    have_plan = false;
    last_t0_ns = 0;
  }

  // Shifts the first `horizon` steps by the whole steps of dt_ns elapsed since the last plan
  // (rounded to nearest; 0 before the first plan or for a non-positive elapsed time; at most
  // horizon), filling the tail with hover. Returns the shift.
  int shift(TimeNs t0_ns, TimeNs dt_ns, int horizon, float hover_thrust_n) noexcept {
    int steps = 0;
    if (have_plan) {
      const TimeNs elapsed = t0_ns - last_t0_ns;
      steps = static_cast<int>(elapsed <= 0 ? 0 : (elapsed + dt_ns / 2) / dt_ns);
      steps = std::min(steps, horizon);
    }
    if (steps == 0) return 0;
    for (int t = 0; t < horizon; ++t) {
      if (t + steps < horizon) {
        nominal[t] = nominal[t + steps];
      } else {
        nominal[t] = Control{};
        nominal[t][kThrust] = hover_thrust_n;
      }
    }
    return steps;
  }

  bool finite(int horizon) const noexcept {
    bool ok = true;
    for (int t = 0; t < horizon; ++t) {
      for (int c = 0; c < kControlDim; ++c) ok &= std::isfinite(nominal[t][c]);
    }
    return ok;
  }

  // Hands the nominal out as the plan stamped t0_ns and remembers t0_ns for the next shift.
  void emit(TimeNs t0_ns, TimeNs dt_ns, int horizon, Stamped<Plan>* out) noexcept {
    out->value.t0_ns = t0_ns;
    out->value.dt_ns = dt_ns;
    out->value.steps = horizon;
    for (int t = 0; t < horizon; ++t) out->value.u[t] = nominal[t];
    out->measured_ns = t0_ns;
    have_plan = true;
    last_t0_ns = t0_ns;
  }
};

}  // namespace pi2rh
