// What the station sends the vehicle each command cycle: a setpoint in one of the three forms the
// Crazyflie firmware accepts from a ground station (crazyflie-protocol.md §5.2):
//   kStop      motors off: the generic stop setpoint (type 0, `7C 00`); not latching.
//   kRate      u = body rates p, q, r (rad/s, FLU) + collective thrust (N): type 11 with rate = 1,
//              or legacy RPYT with flightmode.stabModeRoll/Pitch = 0 (§5.1).
//   kAttitude  u = roll, pitch (rad, absolute), yaw rate (rad/s) + thrust (N): type 11 with
//              rate = 0, "angle mode". The vehicle closes roll and pitch on its own IMU attitude
//              (attitude PID, §5.4), which is what the firmware's own level-out does (§5.5); the
//              station uses it when it cannot see the vehicle (mocap lost).
// The radio driver turns this into CRTP (degrees, the sign rules of §5.1/§5.2 and the thrust
// units at that boundary only).
#pragma once

#include <cstdint>
#include <type_traits>

#include "core/types.h"

namespace pi2rh {

enum class SetpointMode : std::uint8_t { kStop = 0, kRate, kAttitude };

struct Setpoint {
  SetpointMode mode = SetpointMode::kStop;
  Control u;  // meaning per mode, above; all zero for kStop
};
static_assert(std::is_trivially_copyable_v<Setpoint>);

inline const char* to_string(SetpointMode m) {
  switch (m) {
    case SetpointMode::kStop: return "stop";
    case SetpointMode::kRate: return "rate";
    case SetpointMode::kAttitude: return "attitude";
  }
  return "?";
}

}  // namespace pi2rh
