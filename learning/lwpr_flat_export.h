// Host-side export of a trained Lwpr into the flat layout of learning/lwpr_flat.h.
// Not real-time: call it between training and rollouts.
#pragma once

#include <cmath>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "core/status.h"
#include "learning/lwpr.h"
#include "learning/lwpr_flat.h"

namespace pi2rh {

namespace lwpr_flat_detail {

inline std::size_t at(int i, int j, int n) {
  return static_cast<std::size_t>(i) * static_cast<std::size_t>(n) + static_cast<std::size_t>(j);
}

// Rotates the rows of g (rows x n, row-major) with Givens rotations into upper-trapezoidal form;
// g^T g is unchanged. Afterwards rows >= min(rows, n) are zero.
inline void triangularize(std::vector<double>& g, int rows, int n) {
  for (int j = 0; j < n && j < rows; ++j) {
    for (int i = j + 1; i < rows; ++i) {
      const double a = g[at(j, j, n)];
      const double b = g[at(i, j, n)];
      if (b == 0.0) continue;
      const double rr = std::hypot(a, b);
      const double cs = a / rr, sn = b / rr;
      for (int k = 0; k < n; ++k) {
        const double gj = g[at(j, k, n)];
        const double gi = g[at(i, k, n)];
        g[at(j, k, n)] = cs * gj + sn * gi;
        g[at(i, k, n)] = -sn * gj + cs * gi;
      }
      g[at(i, j, n)] = 0.0;
    }
  }
}

}  // namespace lwpr_flat_detail

// Fills out (every byte; unused entries 0) from model's trustworthy RFs. Fails with
// kInvalidArgument and a message when the model does not fit the capacity or is unconfigured.
template <int I, int O, int R>
[[nodiscard]] Status export_lwpr_flat(const Lwpr& model, LwprFlat<I, O, R>& out,
                                      std::string* error = nullptr,
                                      double cutoff = kLwprDefaultCutoff) {
  static_assert(std::is_trivially_copyable_v<LwprFlat<I, O, R>>);
  auto fail = [error](const std::string& msg) {
    if (error) *error = msg;
    return Status::kInvalidArgument;
  };
  if (!model.configured()) return fail("model is not configured");
  const int n = model.n_in();
  if (n > I)
    return fail("model has " + std::to_string(n) + " inputs, capacity " + std::to_string(I));
  if (model.n_out() > O) {
    return fail("model has " + std::to_string(model.n_out()) + " outputs, capacity " +
                std::to_string(O));
  }
  std::vector<std::vector<LwprLinearRf>> rfs(static_cast<std::size_t>(model.n_out()));
  for (int o = 0; o < model.n_out(); ++o) {
    rfs[static_cast<std::size_t>(o)] = model.linear_rfs(o);
    if (rfs[static_cast<std::size_t>(o)].size() > static_cast<std::size_t>(R)) {
      return fail("output " + std::to_string(o) + " has " +
                  std::to_string(rfs[static_cast<std::size_t>(o)].size()) +
                  " trustworthy RFs, capacity " + std::to_string(R));
    }
  }
  std::memset(static_cast<void*>(&out), 0, sizeof out);
  const LwprConfig& cfg = model.config();
  out.n_in = n;
  out.n_out = model.n_out();
  out.kernel = static_cast<int>(cfg.kernel);
  out.diag_only = cfg.diag_only ? 1 : 0;
  out.cutoff = static_cast<float>(cutoff);
  for (int i = 0; i < n; ++i)
    out.inv_norm_in[i] = static_cast<float>(1.0 / cfg.norm_in[static_cast<std::size_t>(i)]);
  for (int o = 0; o < model.n_out(); ++o) {
    out.norm_out[o] = static_cast<float>(cfg.norm_out[static_cast<std::size_t>(o)]);
    const std::vector<LwprLinearRf>& list = rfs[static_cast<std::size_t>(o)];
    out.n_rf[o] = static_cast<int>(list.size());
    for (std::size_t kk = 0; kk < list.size(); ++kk) {
      const int k = static_cast<int>(kk);
      const LwprLinearRf& rf = list[kk];
      std::vector<double> tri_factor = rf.var_factor;  // becomes T with T^T T = Q
      lwpr_flat_detail::triangularize(tri_factor, n, n);
      int tri = 0;
      for (int i = 0; i < I; ++i) {
        for (int j = i; j < I; ++j, ++tri) {
          if (i < n && j < n) {
            out.m[o][tri][k] = static_cast<float>(rf.metric_M[lwpr_flat_detail::at(i, j, n)]);
            out.t[o][tri][k] = static_cast<float>(tri_factor[lwpr_flat_detail::at(i, j, n)]);
          }
        }
      }
      for (int i = 0; i < n; ++i) {
        out.c[o][i][k] = static_cast<float>(rf.center[static_cast<std::size_t>(i)]);
        out.mean_x[o][i][k] = static_cast<float>(rf.mean_x[static_cast<std::size_t>(i)]);
        out.slope[o][i][k] = static_cast<float>(rf.slope[static_cast<std::size_t>(i)]);
      }
      out.beta0[o][k] = static_cast<float>(rf.beta0);
      out.noise[o][k] = static_cast<float>(rf.noise_scale);
    }
  }
  if (error) error->clear();
  return Status::kOk;
}

}  // namespace pi2rh
