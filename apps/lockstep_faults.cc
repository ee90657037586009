#include "apps/lockstep_faults.h"

#include <utility>

#include "core/range_check.h"

namespace pi2rh {

std::string LockstepFaults::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // Any time of a trial (tasks run at most a few minutes; 10^4 s bounds a typo).
  check(in_range("stall.start_s", stall.start_s, 0.0, 10000.0, "s"));
  // Up to 10 s: longer than the hold timeout's PX4 maximum of 25 s is not a stall but a dead
  // optimizer, which optimizer_error covers.
  check(in_range("stall.duration_ms", stall.duration_ms, 0.0, 10000.0, "ms"));
  if (stall.period_s != 0.0) {
    // A period must leave the optimizer time to recover between stalls.
    check(in_range("stall.period_s", stall.period_s, stall.duration_ms * 1e-3 + 0.02, 10000.0,
                   "s (0 for once, else > duration + one 20 ms cycle)"));
  }
  for (const auto* w : {&optimizer_error, &link_loss}) {
    const char* k = w == &optimizer_error ? "optimizer_error" : "link_loss";
    check(in_range((std::string(k) + ".start_s").c_str(), w->start_s, 0.0, 10000.0, "s"));
    check(in_range((std::string(k) + ".duration_s").c_str(), w->duration_s, 0.0, 10000.0, "s"));
  }
  for (double s : land_request_s) {
    if (s != -1.0) check(in_range("land_request_s", s, 0.0, 10000.0, "s (or -1 for none)"));
  }
  if (land_request_s[1] >= 0.0 &&
      !(land_request_s[0] >= 0.0 && land_request_s[1] >= land_request_s[0]))
    check("land_request_s: the second request must come at or after the first");
  return e;
}

}  // namespace pi2rh
