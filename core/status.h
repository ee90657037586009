// Status values returned across real-time boundaries (no exceptions there).
#pragma once

#include <string_view>

namespace pi2rh {

enum class [[nodiscard]] Status{
    kOk = 0,
    kInvalidArgument,  // a config or input value out of range
    kNotConfigured,    // step() before a successful configure()
    kNonFinite,        // NaN/Inf appeared in an input or a result
    kTimeout,         kIoError,
    kUnavailable,  // a backend or device is not present
    kDeviceError,  // a GPU call failed (launch, copy, synchronization); the caller may fall back
};

constexpr std::string_view to_string(Status s) {
  switch (s) {
    case Status::kOk: return "ok";
    case Status::kInvalidArgument: return "invalid argument";
    case Status::kNotConfigured: return "not configured";
    case Status::kNonFinite: return "non-finite value";
    case Status::kTimeout: return "timeout";
    case Status::kIoError: return "I/O error";
    case Status::kUnavailable: return "unavailable";
    case Status::kDeviceError: return "device error";
  }
  return "unknown";
}

}  // namespace pi2rh
