// Time in pi2rh: int64 nanoseconds on CLOCK_MONOTONIC (or on the lockstep simulated clock).
#pragma once

#include <cstdint>

namespace pi2rh {

using TimeNs = std::int64_t;

inline constexpr TimeNs kNsPerMs = 1'000'000;
inline constexpr TimeNs kNsPerS = 1'000'000'000;

constexpr double ns_to_s(TimeNs t) { return static_cast<double>(t) * 1e-9; }
constexpr TimeNs s_to_ns(double s) { return static_cast<TimeNs>(s * 1e9 + (s >= 0 ? 0.5 : -0.5)); }

}  // namespace pi2rh
