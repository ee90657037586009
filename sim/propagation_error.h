// The paper's Table 1 metric (Williams, Rombokas & Daniel 2014): the 1-second Euler propagation
// error of a dynamics model on recorded flights. From each start sample the model is stepped
// horizon_steps times by dt_s with the logged controls, and its position and velocity are compared
// with the logged true state horizon_steps samples later. The result is the mean absolute error per
// world axis, pooled over every start point of every flight (each window weighs the same).
// Offline tool code: allocates, not real-time.
#pragma once

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "core/types.h"
#include "models/quad_params.h"

namespace pi2rh {

// A flight sampled at the control rate: x[i] is the true state at t_s[i], u[i] the control applied
// over [t_s[i], t_s[i+1]). All three have the same length.
struct FlightLog {
  std::vector<double> t_s;
  std::vector<State> x;
  std::vector<Control> u;
};

// Advances x (kStateDim floats) in place by dt under u (kControlDim floats): one model step.
using ModelStepper = std::function<void(float* x, const float* u, float dt)>;

struct PropagationErrorConfig {
  double dt_s = 0.02;            // the log's sample interval and the model's step (paper: 50 Hz)
  int horizon_steps = 50;        // 50 x 0.02 s = the paper's 1 s
  int stride = 5;                // start a window at every stride-th sample
  double dt_tolerance_s = 1e-6;  // a window whose samples are not dt_s apart is skipped

  std::string validate() const;
};

struct PropagationError {
  double position_m[3] = {};  // mean |error| in x, y, z
  double velocity_m_s[3] = {};
  long windows = 0;  // start points used
};

// Throws std::invalid_argument for a bad config or a log whose arrays differ in length.
PropagationError propagation_error(const std::vector<FlightLog>& flights, const ModelStepper& model,
                                   const PropagationErrorConfig& config = {});

// The analytic model (models/analytic_model.h) with params as a ModelStepper.
ModelStepper analytic_stepper(const QuadParams& params);

struct PropagationErrorTable {
  std::vector<std::string> names;  // one per column
  std::vector<PropagationError> columns;
};

// The paper's Table 1 (analytic .38/.63/.52 m, 1.01/1.71/1.25 m/s; LWPR .27/.37/.20 m,
// .78/1.05/.36 m/s) beside one column per model in the table.
std::string format_table1(const PropagationErrorTable& table);
void print_table1(std::ostream& os, const PropagationErrorTable& table);

}  // namespace pi2rh
