// Faults the lockstep shell injects itself (the simulated parts inject theirs: mocap faults in
// MocapSimConfig::faults, the gust in TruthSimConfig::gust):
//   stall            a delay of duration_ms in simulated time added to a plan() call: the call
//                    that starts first at or after start_s (and, with period_s > 0, after every
//                    start_s + k period_s) finishes that much later, so its plan arrives late and
//                    the optimizer starts nothing else meanwhile (one optimizer thread)
//   optimizer_error  plan() of the primary backend returns Status::kDeviceError in the window
//   link_loss        setpoints sent in the window do not reach the vehicle (no ack): the
//                    simulated firmware's watchdogs act (sim/sim_firmware.h)
//   land_request_s   simulated SIGINT/SIGTERM: a land request at the first time, a second one
//                    (stop the motors) at the second; negative: none
// Set-up values; StallSchedule is the per-trial bookkeeping (pure, noexcept).
#pragma once

#include <cstdint>
#include <string>

#include "core/time.h"

namespace pi2rh {

// [start_s, start_s + duration_s) in trial time (sim-vehicle has its own FaultWindow).
struct LockstepFaultWindow {
  double start_s = 0.0;
  double duration_s = 0.0;  // 0: never
  bool contains(TimeNs t_ns) const {
    const double t = static_cast<double>(t_ns) * 1e-9;
    return duration_s > 0.0 && t >= start_s && t < start_s + duration_s;
  }
};

struct StallFault {
  double start_s = 0.0;
  double duration_ms = 0.0;  // 0: no stalls
  double period_s = 0.0;     // 0: once; else every period_s from start_s on
};

struct LockstepFaults {
  StallFault stall;
  LockstepFaultWindow optimizer_error;
  LockstepFaultWindow link_loss;
  double land_request_s[2] = {-1.0, -1.0};
  // Empty when every value is in range, else one message naming the field and its range.
  std::string validate() const;
  // Land requests made by t_ns (0, 1 or 2).
  std::uint32_t land_requests(TimeNs t_ns) const {
    std::uint32_t n = 0;
    for (double s : land_request_s) {
      if (s >= 0.0 && static_cast<double>(t_ns) * 1e-9 >= s) ++n;
    }
    return n;
  }
};

// Which plan() calls a StallFault delays.
class StallSchedule {
 public:
  void reset(const StallFault& f) noexcept {
    f_ = f;
    next_s_ = f.start_s;
    done_ = !(f.duration_ms > 0.0);
  }
  // The extra time (ns) of a plan() call that starts at t_ns: the stall when one is due (every
  // stall time passed since the last delayed call is absorbed by this one), else 0.
  TimeNs delay_for_call(TimeNs t_ns) noexcept {
    if (done_ || static_cast<double>(t_ns) * 1e-9 < next_s_) return 0;
    if (f_.period_s > 0.0) {
      while (next_s_ <= static_cast<double>(t_ns) * 1e-9) next_s_ += f_.period_s;
    } else {
      done_ = true;
    }
    return s_to_ns(f_.duration_ms * 1e-3);
  }

 private:
  StallFault f_;
  double next_s_ = 0.0;
  bool done_ = true;
};

}  // namespace pi2rh
