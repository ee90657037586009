#include "sim/excitation_flight.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "models/dynamics.h"
#include "sim/sim_random.h"

namespace pi2rh {
namespace {

constexpr std::uint64_t kStreamExcitation = 21;
constexpr double kTwoPi = 6.283185307179586;

// 0 before hover_s, smooth 0 -> 1 over ramp_s, then 1.
double fade(const ExcitationFlightConfig& c, double t) {
  const double u = std::clamp((t - c.hover_s) / c.ramp_s, 0.0, 1.0);
  return u * u * (3.0 - 2.0 * u);
}

}  // namespace

std::string ExcitationFlightConfig::validate() const {
  if (!(duration_s > 0.0) || !(control_dt_s > 0.0))
    return "duration_s and control_dt_s must be > 0";
  if (!(hover_s >= 0.0) || !(ramp_s > 0.0)) return "hover_s must be >= 0 and ramp_s > 0";
  if (n_sines < 0 || n_sines > 16) return "n_sines must be in [0, 16]";
  if (!(sine_min_hz > 0.0) || !(sine_max_hz >= sine_min_hz))
    return "need 0 < sine_min_hz <= sine_max_hz";
  if (!(kp_pos_per_s2 > 0.0) || !(kd_pos_per_s > 0.0) || !(k_att_per_s > 0.0) ||
      !(k_yaw_per_s >= 0.0)) {
    return "controller gains must be > 0";
  }
  if (!(max_tilt_rad > 0.0) || !(max_tilt_rad < 1.4)) return "max_tilt_rad must be in (0, 1.4)";
  return {};
}

double ExcitationController::SineSum::at(double t) const {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += std::sin(kTwoPi * f_hz[i] * t + phase[i]);
  return n > 0 ? amp / n * s : 0.0;
}

ExcitationController::ExcitationController(const ExcitationFlightConfig& config,
                                           const QuadParams& params, std::uint64_t seed)
    : c_(config), params_(params) {
  const std::string why = c_.validate();
  if (!why.empty()) throw std::invalid_argument("ExcitationFlightConfig: " + why);
  SimRng rng;
  rng.seed(seed, kStreamExcitation);
  auto draw = [&](SineSum& s, double amp) {
    s.n = c_.n_sines;
    s.amp = amp;
    for (int i = 0; i < s.n; ++i) {
      s.f_hz[i] = c_.sine_min_hz + (c_.sine_max_hz - c_.sine_min_hz) * rng.uniform();
      s.phase[i] = kTwoPi * rng.uniform();
    }
  };
  draw(ex_p_, c_.rate_excitation_rad_s);
  draw(ex_q_, c_.rate_excitation_rad_s);
  draw(ex_r_, c_.yaw_rate_excitation_rad_s);
  draw(ex_f_, c_.thrust_excitation_n);
}

Control ExcitationController::command(double t, const State& x) const {
  const double g = params_.gravity_m_s2;
  const double w = fade(c_, t);
  const double tp = std::max(0.0, t - c_.hover_s);
  double a[3];
  for (int i = 0; i < 3; ++i) {
    const double om = kTwoPi * c_.path_frequency_hz[i];
    const double amp = w * c_.path_amplitude_m[i];
    const double p_ref = c_.start_position_m[i] + amp * std::sin(om * tp);
    const double v_ref = amp * om * std::cos(om * tp);
    a[i] = c_.kp_pos_per_s2 * (p_ref - x[kPx + i]) + c_.kd_pos_per_s * (v_ref - x[kVx + i]) -
           amp * om * om * std::sin(om * tp);
  }
  a[2] = std::max(a[2] + g, 0.2 * g);
  const double ah = std::hypot(a[0], a[1]);
  const double ah_max = a[2] * std::tan(c_.max_tilt_rad);
  if (ah > ah_max) {
    a[0] *= ah_max / ah;
    a[1] *= ah_max / ah;
  }
  const double cy = std::cos(x[kYaw]), sy = std::sin(x[kYaw]);
  const double axb = cy * a[0] + sy * a[1];
  const double ayb = -sy * a[0] + cy * a[1];
  const double pitch_d = std::atan2(axb, a[2]);
  const double roll_d = std::atan2(-ayb, std::hypot(axb, a[2]));

  Control u;
  u[kCmdP] = static_cast<float>(c_.k_att_per_s * (roll_d - x[kRoll]) + w * ex_p_.at(t));
  u[kCmdQ] = static_cast<float>(c_.k_att_per_s * (pitch_d - x[kPitch]) + w * ex_q_.at(t));
  u[kCmdR] = static_cast<float>(-c_.k_yaw_per_s * x[kYaw] + w * ex_r_.at(t));
  u[kThrust] = static_cast<float>(
      params_.mass_kg * std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) + w * ex_f_.at(t));
  clamp_control(params_, u.v);
  return u;
}

FlightLog fly_excitation(const TruthSimConfig& truth, const QuadParams& params, const Arena& arena,
                         const ExcitationFlightConfig& flight, std::uint64_t seed) {
  const ExcitationFlightConfig& c = flight;
  const ExcitationController ctrl(c, params, seed);
  TruthSim sim;
  if (sim.configure(truth, params, arena) != Status::kOk) {
    throw std::invalid_argument("fly_excitation: truth config: " + truth.validate());
  }
  State x0;
  for (int i = 0; i < 3; ++i) x0[kPx + i] = c.start_position_m[i];
  sim.reset(seed, x0);

  const auto n = static_cast<std::size_t>(std::floor(c.duration_s / c.control_dt_s + 1e-9)) + 1;
  FlightLog log;
  log.t_s.reserve(n);
  log.x.reserve(n);
  log.u.reserve(n);
  for (std::size_t k = 0; k < n && sim.contact() == Contact::kNone; ++k) {
    const double t = static_cast<double>(k) * c.control_dt_s;
    const Control u = ctrl.command(t, sim.state());
    log.t_s.push_back(t);
    log.x.push_back(sim.state());
    log.u.push_back(u);
    sim.step(u, c.control_dt_s);
  }
  return log;
}

PropagationErrorTable analytic_vs_truth_example(const TruthSimConfig& truth,
                                                const QuadParams& params, int flights,
                                                std::uint64_t seed,
                                                const ExcitationFlightConfig& flight) {
  const Arena arena;
  std::vector<FlightLog> real, ideal;
  for (int i = 0; i < flights; ++i) {
    real.push_back(
        fly_excitation(truth, params, arena, flight, seed + static_cast<std::uint64_t>(i)));
    ideal.push_back(fly_excitation(TruthSimConfig::ideal(), params, arena, flight,
                                   seed + static_cast<std::uint64_t>(i)));
  }
  PropagationErrorConfig pc;
  pc.dt_s = flight.control_dt_s;
  const ModelStepper model = analytic_stepper(params);
  PropagationErrorTable t;
  t.names = {"analytic", "analytic/ideal"};
  t.columns = {propagation_error(real, model, pc), propagation_error(ideal, model, pc)};
  return t;
}

}  // namespace pi2rh
