// One motion-capture observation of one rigid body, world frame (z up, metres, radians).
// measured_ns: when the cameras saw it (on the station clock); arrival_ns: when the frame reached
// the station. The Vicon driver and the simulated mocap both produce this.
#pragma once

#include <cstdint>
#include <type_traits>

#include "core/time.h"

namespace pi2rh {

struct MocapFrame {
  TimeNs measured_ns = 0;
  TimeNs arrival_ns = 0;
  std::uint32_t frame_number = 0;
  bool occluded = false;  // the body was not seen in this frame (position/attitude invalid)
  double position_m[3] = {};
  double attitude_rad[3] = {};  // roll, pitch, yaw (Z-Y-X)
};
static_assert(std::is_trivially_copyable_v<MocapFrame>);

}  // namespace pi2rh
