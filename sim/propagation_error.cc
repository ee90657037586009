#include "sim/propagation_error.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <stdexcept>

#include "models/analytic_model.h"

namespace pi2rh {

std::string PropagationErrorConfig::validate() const {
  if (!std::isfinite(dt_s) || dt_s <= 0.0) return "dt_s must be > 0";
  if (horizon_steps < 1) return "horizon_steps must be >= 1";
  if (stride < 1) return "stride must be >= 1";
  if (!std::isfinite(dt_tolerance_s) || dt_tolerance_s < 0.0) return "dt_tolerance_s must be >= 0";
  return {};
}

PropagationError propagation_error(const std::vector<FlightLog>& flights, const ModelStepper& model,
                                   const PropagationErrorConfig& config) {
  const std::string why = config.validate();
  if (!why.empty()) throw std::invalid_argument("propagation_error: " + why);
  if (!model) throw std::invalid_argument("propagation_error: empty model");
  PropagationError r;
  const int h = config.horizon_steps;
  const auto dt = static_cast<float>(config.dt_s);
  for (const FlightLog& f : flights) {
    const std::size_t n = f.t_s.size();
    if (f.x.size() != n || f.u.size() != n) {
      throw std::invalid_argument("propagation_error: t_s, x and u differ in length");
    }
    for (std::size_t i0 = 0; i0 + static_cast<std::size_t>(h) < n;
         i0 += static_cast<std::size_t>(config.stride)) {
      bool regular = true;
      for (int k = 0; k < h && regular; ++k) {
        const double d = f.t_s[i0 + k + 1] - f.t_s[i0 + k];
        regular = std::abs(d - config.dt_s) <= config.dt_tolerance_s;
      }
      if (!regular) continue;
      StateF x = to_float(f.x[i0]);
      for (int k = 0; k < h; ++k) model(x.v, f.u[i0 + k].v, dt);
      const State& truth = f.x[i0 + h];
      double e[6];
      bool finite = true;
      for (int a = 0; a < 3; ++a) {
        e[a] = std::abs(static_cast<double>(x[kPx + a]) - truth[kPx + a]);
        e[3 + a] = std::abs(static_cast<double>(x[kVx + a]) - truth[kVx + a]);
      }
      for (double v : e) finite = finite && std::isfinite(v);
      if (!finite) continue;
      for (int a = 0; a < 3; ++a) {
        r.position_m[a] += e[a];
        r.velocity_m_s[a] += e[3 + a];
      }
      ++r.windows;
    }
  }
  if (r.windows > 0) {
    for (int a = 0; a < 3; ++a) {
      r.position_m[a] /= static_cast<double>(r.windows);
      r.velocity_m_s[a] /= static_cast<double>(r.windows);
    }
  }
  return r;
}

ModelStepper analytic_stepper(const QuadParams& params) {
  AnalyticModel m;
  m.p = params;
  return [m](float* x, const float* u, float dt) { m.step(x, u, dt, nullptr); };
}

std::string format_table1(const PropagationErrorTable& table) {
  // Williams, Rombokas & Daniel 2014, Table 1.
  static constexpr double kPaperAnalytic[6] = {0.38, 0.63, 0.52, 1.01, 1.71, 1.25};
  static constexpr double kPaperLwpr[6] = {0.27, 0.37, 0.20, 0.78, 1.05, 0.36};
  static const char* const kRows[6] = {"position x (m)",   "position y (m)",   "position z (m)",
                                       "velocity x (m/s)", "velocity y (m/s)", "velocity z (m/s)"};
  const std::size_t n = std::min(table.names.size(), table.columns.size());
  std::string out = "1-second Euler propagation error (mean absolute)\n";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%-18s %14s %14s", "", "paper analytic", "paper LWPR");
  out += buf;
  for (std::size_t c = 0; c < n; ++c) {
    std::snprintf(buf, sizeof buf, " %14.14s", table.names[c].c_str());
    out += buf;
  }
  out += '\n';
  for (int row = 0; row < 6; ++row) {
    std::snprintf(buf, sizeof buf, "%-18s %14.2f %14.2f", kRows[row], kPaperAnalytic[row],
                  kPaperLwpr[row]);
    out += buf;
    for (std::size_t c = 0; c < n; ++c) {
      const PropagationError& e = table.columns[c];
      const double v = row < 3 ? e.position_m[row] : e.velocity_m_s[row - 3];
      std::snprintf(buf, sizeof buf, " %14.3f", v);
      out += buf;
    }
    out += '\n';
  }
  std::snprintf(buf, sizeof buf, "%-18s %14s %14s", "windows", "", "");
  out += buf;
  for (std::size_t c = 0; c < n; ++c) {
    std::snprintf(buf, sizeof buf, " %14ld", table.columns[c].windows);
    out += buf;
  }
  out += '\n';
  return out;
}

void print_table1(std::ostream& os, const PropagationErrorTable& table) {
  os << format_table1(table);
}

}  // namespace pi2rh
