// Lwpr: configuration, lifecycle and introspection. The other parts: lwpr_update.cc (training
// step, RF creation and pruning, PLS), lwpr_distance_metric.cc (the metric's gradient step),
// lwpr_predict.cc (the prediction cache and the predictors), lwpr_io.cc (model files).
#include "learning/lwpr.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

#include "learning/lwpr_internal.h"

// The algorithm keeps the notation of lwpr.md and the paper (D, M, R, SSs2, dJdM, ...), so the
// lower_case naming check is off in this file.
// NOLINTBEGIN(readability-identifier-naming)
namespace pi2rh {

using lwpr_detail::all_finite;
using lwpr_detail::idx;
using lwpr_detail::projection_gradients;
using lwpr_detail::RfPtr;
using lwpr_detail::used_directions;

namespace {

// Upper-triangular M with M^T M = D (row-major); false if D is not positive definite.
bool cholesky_upper(const std::vector<double>& D, int n, std::vector<double>& M) {
  M.assign(static_cast<std::size_t>(n) * static_cast<std::size_t>(n), 0.0);
  for (int i = 0; i < n; ++i) {
    double d = D[idx(i, i, n)];
    for (int k = 0; k < i; ++k) d -= M[idx(k, i, n)] * M[idx(k, i, n)];
    if (!(d > 0.0)) return false;
    const double mii = std::sqrt(d);
    M[idx(i, i, n)] = mii;
    for (int j = i + 1; j < n; ++j) {
      double v = D[idx(i, j, n)];
      for (int k = 0; k < i; ++k) v -= M[idx(k, i, n)] * M[idx(k, j, n)];
      M[idx(i, j, n)] = v / mii;
    }
  }
  return true;
}

}  // namespace

std::string LwprConfig::validate() const {
  std::ostringstream e;
  auto bad = [&e](const std::string& msg) {
    e << msg;
    return e.str();
  };
  if (n_in < 1 || n_in > kLwprMaxIn) {
    return bad("n_in must be in [1, " + std::to_string(kLwprMaxIn) + "], got " +
               std::to_string(n_in));
  }
  if (n_out < 1 || n_out > 1024)
    return bad("n_out must be in [1, 1024], got " + std::to_string(n_out));
  const std::size_t nn = static_cast<std::size_t>(n_in) * static_cast<std::size_t>(n_in);
  if (init_D_full.empty()) {
    if (!(init_D_spherical > 0.0) || !std::isfinite(init_D_spherical)) {
      return bad("init_D_spherical must be finite and > 0");
    }
  } else {
    if (init_D_full.size() != nn) {
      return bad("init_D_full must have n_in*n_in = " + std::to_string(nn) + " elements, got " +
                 std::to_string(init_D_full.size()));
    }
    if (!all_finite(init_D_full)) return bad("init_D_full has a non-finite element");
    for (int i = 0; i < n_in; ++i) {
      for (int j = 0; j < n_in; ++j) {
        const double a = init_D_full[idx(i, j, n_in)], b = init_D_full[idx(j, i, n_in)];
        if (std::abs(a - b) > 1e-12 * (std::abs(a) + std::abs(b))) {
          return bad("init_D_full is not symmetric");
        }
        if (diag_only && i != j && a != 0.0) {
          return bad("diag_only requires a diagonal init_D_full");
        }
      }
    }
    std::vector<double> M;
    if (!cholesky_upper(init_D_full, n_in, M)) return bad("init_D_full is not positive definite");
  }
  if (init_alpha_full.empty()) {
    if (!(init_alpha > 0.0) || !std::isfinite(init_alpha))
      return bad("init_alpha must be finite and > 0");
  } else {
    if (init_alpha_full.size() != nn) {
      return bad("init_alpha_full must have n_in*n_in = " + std::to_string(nn) + " elements");
    }
    for (double a : init_alpha_full) {
      if (!(a > 0.0) || !std::isfinite(a))
        return bad("init_alpha_full elements must be finite and > 0");
    }
  }
  if (!(w_gen > 0.0 && w_gen < 1.0)) return bad("w_gen must be in (0, 1)");
  if (!(w_prune > 0.0) || !std::isfinite(w_prune)) return bad("w_prune must be finite and > 0");
  if (prune_rule != LwprPruneRule::kNarrower && prune_rule != LwprPruneRule::kWider)
    return bad("unknown prune_rule");
  if (!(meta_rate >= 0.0) || !std::isfinite(meta_rate))
    return bad("meta_rate must be finite and >= 0");
  if (!(penalty >= 0.0) || !std::isfinite(penalty)) return bad("penalty must be finite and >= 0");
  if (!(init_lambda > 0.0 && init_lambda <= 1.0)) return bad("init_lambda must be in (0, 1]");
  if (!(final_lambda > 0.0 && final_lambda <= 1.0)) return bad("final_lambda must be in (0, 1]");
  if (!(tau_lambda >= 0.0 && tau_lambda <= 1.0)) return bad("tau_lambda must be in [0, 1]");
  if (!(init_S2 > 0.0) || !std::isfinite(init_S2)) return bad("init_S2 must be finite and > 0");
  if (!(add_threshold > 0.0) || !std::isfinite(add_threshold))
    return bad("add_threshold must be finite and > 0");
  if (!norm_in.empty()) {
    if (norm_in.size() != static_cast<std::size_t>(n_in))
      return bad("norm_in must have n_in elements");
    for (double a : norm_in) {
      if (!(a > 0.0) || !std::isfinite(a)) return bad("norm_in elements must be finite and > 0");
    }
  }
  if (!norm_out.empty()) {
    if (norm_out.size() != static_cast<std::size_t>(n_out))
      return bad("norm_out must have n_out elements");
    for (double a : norm_out) {
      if (!(a > 0.0) || !std::isfinite(a)) return bad("norm_out elements must be finite and > 0");
    }
  }
  if (kernel != LwprKernel::kGaussian && kernel != LwprKernel::kBisquare)
    return bad("unknown kernel");
  return {};
}

Status Lwpr::configure(const LwprConfig& cfg, std::string* error) {
  configured_ = false;
  const std::string err = cfg.validate();
  if (!err.empty()) {
    if (error) *error = err;
    return Status::kInvalidArgument;
  }
  cfg_ = cfg;
  n_in_ = cfg.n_in;
  n_out_ = cfg.n_out;
  const std::size_t nn = static_cast<std::size_t>(n_in_) * static_cast<std::size_t>(n_in_);
  if (cfg_.init_D_full.empty()) {
    cfg_.init_D_full.assign(nn, 0.0);
    for (int i = 0; i < n_in_; ++i) cfg_.init_D_full[idx(i, i, n_in_)] = cfg.init_D_spherical;
  }
  if (cfg_.init_alpha_full.empty()) cfg_.init_alpha_full.assign(nn, cfg.init_alpha);
  if (cfg_.norm_in.empty()) cfg_.norm_in.assign(static_cast<std::size_t>(n_in_), 1.0);
  if (cfg_.norm_out.empty()) cfg_.norm_out.assign(static_cast<std::size_t>(n_out_), 1.0);
  init_d_ = cfg_.init_D_full;
  init_alpha_ = cfg_.init_alpha_full;
  if (!cholesky_upper(init_d_, n_in_, init_m_)) {  // validate() already checked; keep the guard
    if (error) *error = "init_D is not positive definite";
    return Status::kInvalidArgument;
  }
  configured_ = true;
  reset();
  if (error) error->clear();
  return Status::kOk;
}

void Lwpr::reset() {
  n_data_ = 0;
  mean_x_.assign(static_cast<std::size_t>(n_in_), 0.0);
  var_x_.assign(static_cast<std::size_t>(n_in_), 0.0);
  sub_.assign(static_cast<std::size_t>(n_out_), Sub{});
}

int Lwpr::num_rfs_total() const {
  int n = 0;
  for (const Sub& s : sub_) n += static_cast<int>(s.rfs.size());
  return n;
}

// ---------------------------------------------------------------------------------------------
// Introspection

LwprRfInfo Lwpr::rf_info(int out, int k) const {
  const LwprRf& rf = sub_.at(static_cast<std::size_t>(out)).rfs.at(static_cast<std::size_t>(k));
  const int n = n_in_;
  const std::size_t nn = static_cast<std::size_t>(n), n2 = nn * nn;
  RfPtr<const double> p(rf.v.data(), n);
  LwprRfInfo info;
  info.c.assign(p.c, p.c + nn);
  info.D.assign(p.D, p.D + n2);
  info.M.assign(p.M, p.M + n2);
  info.alpha.assign(p.alpha, p.alpha + n2);
  info.mean_x.assign(p.mean_x, p.mean_x + nn);
  info.beta.assign(p.beta, p.beta + rf.n_reg);
  info.SSs2.assign(p.SSs2, p.SSs2 + rf.n_reg);
  info.n_data.assign(p.n_data, p.n_data + rf.n_reg);
  info.lambda.assign(p.lambda, p.lambda + rf.n_reg);
  info.beta0 = rf.beta0;
  info.n_reg = rf.n_reg;
  info.trustworthy = rf.trustworthy;
  return info;
}

std::vector<LwprLinearRf> Lwpr::linear_rfs(int out) const {
  const int n = n_in_;
  const std::size_t nn = static_cast<std::size_t>(n), n2 = nn * nn;
  std::vector<LwprLinearRf> result;
  for (const LwprRf& rf : sub_.at(static_cast<std::size_t>(out)).rfs) {
    if (!rf.trustworthy) continue;
    RfPtr<const double> p(rf.v.data(), n);
    const int R = used_directions(p.n_data, rf.n_reg, n);
    double g[kLwprMaxIn * kLwprMaxIn];
    projection_gradients(p.U, p.P, R, n, g);
    LwprLinearRf lin;
    lin.center.assign(p.c, p.c + nn);
    lin.metric_M.assign(p.M, p.M + n2);
    if (cfg_.diag_only) {  // M's off-diagonal elements are not used (nor updated) in this mode
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          if (i != j) lin.metric_M[idx(i, j, n)] = 0.0;
        }
      }
    }
    lin.mean_x.assign(p.mean_x, p.mean_x + nn);
    lin.slope.assign(nn, 0.0);
    lin.var_factor.assign(n2, 0.0);
    for (int r = 0; r < R; ++r) {
      const double inv_sd = 1.0 / std::sqrt(p.SSs2[r]);
      for (int i = 0; i < n; ++i) {
        lin.slope[static_cast<std::size_t>(i)] += p.beta[r] * g[r * n + i];
        lin.var_factor[idx(r, i, n)] = g[r * n + i] * inv_sd;
      }
    }
    lin.beta0 = rf.beta0;
    lin.noise_scale = p.sum_e_cv2[R - 1] / (p.sum_w[R - 1] - rf.SSp);
    lin.n_dirs = R;
    result.push_back(std::move(lin));
  }
  return result;
}

namespace {
// Bitwise on purpose (NaN payloads and signed zeros count as differences).
// NOLINTBEGIN(bugprone-suspicious-memory-comparison)
bool bits_equal(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}
bool bits_equal(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }
// NOLINTEND(bugprone-suspicious-memory-comparison)
}  // namespace

bool Lwpr::same_state(const Lwpr& o) const {
  const LwprConfig &a = cfg_, &b = o.cfg_;
  if (configured_ != o.configured_ || n_in_ != o.n_in_ || n_out_ != o.n_out_) return false;
  if (a.n_in != b.n_in || a.n_out != b.n_out ||
      !bits_equal(a.init_D_spherical, b.init_D_spherical) ||
      !bits_equal(a.init_D_full, b.init_D_full) || !bits_equal(a.init_alpha, b.init_alpha) ||
      !bits_equal(a.init_alpha_full, b.init_alpha_full) || !bits_equal(a.w_gen, b.w_gen) ||
      !bits_equal(a.w_prune, b.w_prune) || a.prune_rule != b.prune_rule ||
      a.diag_only != b.diag_only || a.meta != b.meta || !bits_equal(a.meta_rate, b.meta_rate) ||
      !bits_equal(a.penalty, b.penalty) || !bits_equal(a.init_lambda, b.init_lambda) ||
      !bits_equal(a.final_lambda, b.final_lambda) || !bits_equal(a.tau_lambda, b.tau_lambda) ||
      !bits_equal(a.init_S2, b.init_S2) || !bits_equal(a.add_threshold, b.add_threshold) ||
      !bits_equal(a.norm_in, b.norm_in) || !bits_equal(a.norm_out, b.norm_out) ||
      a.update_D != b.update_D || a.kernel != b.kernel) {
    return false;
  }
  if (!bits_equal(init_d_, o.init_d_) || !bits_equal(init_m_, o.init_m_) ||
      !bits_equal(init_alpha_, o.init_alpha_) || n_data_ != o.n_data_ ||
      !bits_equal(mean_x_, o.mean_x_) || !bits_equal(var_x_, o.var_x_) ||
      sub_.size() != o.sub_.size()) {
    return false;
  }
  for (std::size_t s = 0; s < sub_.size(); ++s) {
    if (sub_[s].n_pruned != o.sub_[s].n_pruned || sub_[s].rfs.size() != o.sub_[s].rfs.size())
      return false;
    for (std::size_t k = 0; k < sub_[s].rfs.size(); ++k) {
      const LwprRf &x = sub_[s].rfs[k], &y = o.sub_[s].rfs[k];
      if (x.n_reg != y.n_reg || x.trustworthy != y.trustworthy || !bits_equal(x.beta0, y.beta0) ||
          !bits_equal(x.sum_e2, y.sum_e2) || !bits_equal(x.SSp, y.SSp) || !bits_equal(x.w, y.w) ||
          !bits_equal(x.v, y.v)) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace pi2rh
// NOLINTEND(readability-identifier-naming)
