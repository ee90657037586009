// Truth telemetry from the simulated vehicle (`pi2rh sim-vehicle`) to the station (`pi2rh fly`),
// one datagram per simulation step over loopback. The station sees the vehicle only through the
// mocap stream, like a real one; this side channel exists to score a simulated flight (the paper's
// Table 3 is computed on the true state) and to stop it on contact. Not part of any real-vehicle
// protocol. Both ends run on the same host: host byte order, CLOCK_MONOTONIC shared.
// Pure: encode/decode are noexcept and allocation-free.
#pragma once

#include <cstdint>
#include <cstring>
#include <type_traits>

#include "core/time.h"
#include "core/types.h"

namespace pi2rh {

inline constexpr std::uint32_t kTelemetryMagic = 0x50325448;  // "HT2P"
inline constexpr std::uint32_t kTelemetryVersion = 2;  // 2: impact_speed_m_s

struct SimTelemetry {
  std::uint32_t magic = kTelemetryMagic;
  std::uint32_t version = kTelemetryVersion;
  std::uint64_t seq = 0;
  TimeNs mono_ns = 0;       // CLOCK_MONOTONIC instant the state describes (end of the step)
  double sim_time_s = 0.0;  // truth simulator time (0 until launch: the vehicle is held)
  double state[kStateDim] = {};
  float applied[kControlDim] = {};   // the command the truth simulator flew over this step
  std::uint8_t contact = 0;          // pi2rh::Contact
  std::uint8_t launched = 0;         // 1 once the first thrust command arrived
  std::uint8_t firmware_output = 0;  // pi2rh::FwOutput
  std::uint8_t final_packet = 0;     // 1: the vehicle is shutting down
  std::uint32_t mocap_frames_sent = 0;
  std::uint32_t crtp_packets = 0;
  float impact_speed_m_s = 0.f;  // |velocity| at the contact (0 before one): a landing is slow
};
static_assert(std::is_trivially_copyable_v<SimTelemetry>);
static_assert(sizeof(SimTelemetry) == 4 + 4 + 8 + 8 + 8 + 96 + 16 + 4 + 12, "no padding");

inline std::size_t encode_telemetry(const SimTelemetry& t, std::uint8_t* out) noexcept {
  std::memcpy(out, &t, sizeof t);
  return sizeof t;
}

// False when the datagram is not a telemetry packet of this version.
inline bool decode_telemetry(const std::uint8_t* in, std::size_t n, SimTelemetry* out) noexcept {
  if (n != sizeof(SimTelemetry)) return false;
  SimTelemetry t;
  std::memcpy(&t, in, sizeof t);
  if (t.magic != kTelemetryMagic || t.version != kTelemetryVersion) return false;
  *out = t;
  return true;
}

}  // namespace pi2rh
