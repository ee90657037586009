// The pipeline's CommandEncoder for a Crazyflie (drivers/crtp.h): a setpoint becomes the rate
// setpoint of the configured format (generic type 11 for current firmware, legacy RPYT in rate
// mode for older), kStop becomes notify-setpoint-stop (the commander handed back, motors off once
// the high-level commander idles, crazyflie-protocol.md §5.3). Real-time: noexcept, no allocation.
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
    return crtp::encode_rate_setpoint(c.u, format_, scale_, *out) == Status::kOk;
  }

 private:
  crtp::RateSetpointFormat format_;
  crtp::ThrustScale scale_;
};

}  // namespace pi2rh
