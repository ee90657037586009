// Config validation helpers shared by every core's validate(): one message format for a value
// outside its physical range. Set-up code (allocates a message); never called in a loop.
#pragma once

#include <cstdio>
#include <string>

namespace pi2rh {

// A number as the messages print it (%g).
inline std::string format_number(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

// Empty when lo <= v <= hi (NaN fails), else "<key> must be in [lo, hi] <unit> (got v)".
inline std::string in_range(const char* key, double v, double lo, double hi, const char* unit) {
  if (v >= lo && v <= hi) return {};
  std::string m =
      std::string(key) + " must be in [" + format_number(lo) + ", " + format_number(hi) + "]";
  if (unit != nullptr && unit[0] != '\0') m += std::string(" ") + unit;
  return m + " (got " + format_number(v) + ")";
}

}  // namespace pi2rh
