// Files of learned quadrotor dynamics (written by `pi2rh train`, read by `pi2rh experiment
// --model lwpr:FILE`). Version 2 layout, a text header then the model:
//   pi2rh-lwpr-dynamics 2
//   inputs roll,pitch,yaw,thrust        (the feature order of the model's inputs)
//   outputs xdd,ydd,zdd
//   lwpr_bytes N
//   crc32 hhhhhhhh                      (8 hex digits)
//   N bytes: the LWPR model in its own checksummed, versioned binary form (learning/lwpr.h)
// The crc32 line holds lwpr_crc32 of every header byte before it followed by the N model bytes,
// so a changed header (a reordered inputs line) is refused. Version 1 files (header outside any
// checksum) are refused with a message asking to retrain. Set-up code: throws LwprFileError with
// the path and the reason for a missing, truncated, corrupt, old or newer file.
#pragma once

#include <memory>
#include <string>

#include "learning/lwpr.h"
#include "models/lwpr_model.h"

namespace pi2rh {

inline constexpr int kLwprDynamicsFileVersion = 2;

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
