// A scripted flight for measuring model error and for training data: a stabilising controller on
// the TRUE state (no estimator) follows a slow Lissajous path while sums of sines are added to the
// rate and thrust commands. The logged controls are the commands after clamp_control(), sampled at
// control_dt_s, so the log is what a model must predict. Offline tool code: allocates.
#pragma once

#include <cstdint>
#include <string>

#include "core/arena.h"
#include "models/quad_params.h"
#include "sim/propagation_error.h"
#include "sim/truth_sim.h"

namespace pi2rh {

struct ExcitationFlightConfig {
  double duration_s = 40.0;
  double control_dt_s = 0.02;  // the paper's 50 Hz
  double hover_s = 2.0;        // hover at start_position_m first
  double ramp_s = 3.0;         // then path and excitation fade in over this time
  double start_position_m[3] = {0.0, 0.0, 1.2};
  // Reference path: start + amplitude .* sin(2 pi f t), per world axis.
  double path_amplitude_m[3] = {1.2, 1.2, 0.35};
  double path_frequency_hz[3] = {0.13, 0.09, 0.17};
  // Excitation: on each rate axis and on thrust, n_sines sines with frequencies drawn uniformly in
  // [sine_min_hz, sine_max_hz] and random phases; the amplitudes below are the sum's peak.
  double rate_excitation_rad_s = 1.5;  // roll and pitch rate
  double yaw_rate_excitation_rad_s = 0.6;
  double thrust_excitation_n = 0.03;
  int n_sines = 3;
  double sine_min_hz = 0.3;
  double sine_max_hz = 2.0;
  // Stabilising controller: position PD -> tilt and thrust (model mass), attitude P -> rates.
  double kp_pos_per_s2 = 4.0;
  double kd_pos_per_s = 3.0;
  double k_att_per_s = 8.0;
  double k_yaw_per_s = 2.0;
  double max_tilt_rad = 0.5;

  std::string validate() const;
};

// The flight's controller alone, for lockstep loops that step the truth themselves. Pure: the
// command depends only on t_s (time since the flight's start) and the state given.
class ExcitationController {
 public:
  // Throws std::invalid_argument for a bad config.
  ExcitationController(const ExcitationFlightConfig& config, const QuadParams& params,
                       std::uint64_t seed);
  Control command(double t_s, const State& x) const;

 private:
  struct SineSum {
    static constexpr int kMax = 16;
    int n = 0;
    double amp = 0.0;
    double f_hz[kMax] = {};
    double phase[kMax] = {};
    double at(double t) const;
  };
  ExcitationFlightConfig c_;
  QuadParams params_;
  SineSum ex_p_, ex_q_, ex_r_, ex_f_;
};

// Flies one flight from the seed (truth draws and excitation phases). The log ends at the first
// contact or at duration_s. Throws std::invalid_argument for a bad config.
FlightLog fly_excitation(const TruthSimConfig& truth, const QuadParams& params, const Arena& arena,
                         const ExcitationFlightConfig& flight, std::uint64_t seed);

// The analytic model's Table 1 errors on `flights` excitation flights of `truth` (column
// "analytic") and, as the integration-error floor, on the same flights of TruthSimConfig::ideal()
// (column "analytic/ideal"). Default arena, seeds seed, seed+1, ...
PropagationErrorTable analytic_vs_truth_example(const TruthSimConfig& truth,
                                                const QuadParams& params, int flights = 4,
                                                std::uint64_t seed = 1,
                                                const ExcitationFlightConfig& flight = {});

}  // namespace pi2rh
