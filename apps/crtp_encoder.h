// The pipeline's CommandEncoder for a Crazyflie (drivers/crtp.h): a setpoint becomes the rate
// setpoint of the configured format (generic type 11 for current firmware, legacy RPYT in rate
// mode for older), kStop becomes notify-setpoint-stop (the commander handed back, motors off once
// the high-level commander idles, crazyflie-protocol.md §5.3). An attitude setpoint (the
// supervisor's blind hold) becomes type 11 with rate = 0, angle mode; RPYT cannot switch roll and
// pitch to angles per packet (§5.1: a parameter), so there it goes out as its yaw rate and thrust
// with roll and pitch rates 0: the vehicle keeps the attitude it has rather than levelling (a
// known weakness of the legacy format; firmware >= 2025.09 takes type 11). Real-time: noexcept, no
// allocation.
#pragma once

#include "apps/pipeline.h"
#include "drivers/crtp.h"

namespace pi2rh {

class CrtpCommandEncoder final : public flight::CommandEncoder {
 public:
  CrtpCommandEncoder(crtp::RateSetpointFormat format, const crtp::ThrustScale& scale)
      : format_(format), scale_(scale) {}
  bool encode(const flight::CommandMsg& c, CrtpPacket* out) noexcept override {
    if (c.kind == flight::CommandKind::kStop) {
      *out = crtp::notify_setpoint_stop();
      return true;
    }
    if (c.kind == flight::CommandKind::kAttitude) {
      if (format_ == crtp::RateSetpointFormat::kManual)
        return crtp::encode_attitude_setpoint(c.u, format_, scale_, *out) == Status::kOk;
      Control u = c.u;
      u[kCmdP] = u[kCmdQ] = 0.0f;
      return crtp::encode_rate_setpoint(u, format_, scale_, *out) == Status::kOk;
    }
    return crtp::encode_rate_setpoint(c.u, format_, scale_, *out) == Status::kOk;
  }

 private:
  crtp::RateSetpointFormat format_;
  crtp::ThrustScale scale_;
};

}  // namespace pi2rh
