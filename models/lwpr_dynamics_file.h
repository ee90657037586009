// Files of learned quadrotor dynamics (written by `pi2rh train`, read by `pi2rh experiment
// --model lwpr:FILE`): a text header naming the format version and the input set, then the LWPR
// model in its own checksummed, versioned binary form (learning/lwpr.h). Set-up code: throws
// LwprFileError with the path and the reason for a missing, truncated, corrupt or newer file.
#pragma once

#include <memory>
#include <string>

#include "learning/lwpr.h"
#include "models/lwpr_model.h"

namespace pi2rh {

inline constexpr int kLwprDynamicsFileVersion = 1;

struct LwprDynamics {
  LwprInputSet inputs;
  Lwpr model;  // n_in = inputs.n, n_out = 3 (x'', y'', z'')
};

void save_lwpr_dynamics(const std::string& path, const LwprDynamics& d);
LwprDynamics load_lwpr_dynamics(const std::string& path);

// "roll,pitch,yaw,thrust" <-> LwprInputSet; throws std::invalid_argument on an unknown name.
LwprInputSet parse_lwpr_inputs(const std::string& csv);
std::string format_lwpr_inputs(const LwprInputSet& s);

// A learned model ready for rollouts: owns the flat export the model points into.
struct LwprRolloutModel {
  bool wide = false;  // false: LwprModel4 (<= 4 inputs), true: LwprModel8
  std::unique_ptr<LwprFlatQuad4> flat4;
  std::unique_ptr<LwprFlatQuad8> flat8;
  LwprModel4 model4;
  LwprModel8 model8;
};
// Throws std::runtime_error when the model does not fit the flat capacity.
LwprRolloutModel make_lwpr_rollout_model(const LwprDynamics& d, const QuadParams& params);

}  // namespace pi2rh
