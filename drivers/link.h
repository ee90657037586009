// The radio link seen from the station: one CRTP packet out, the vehicle's acknowledgement back.
// Implementations: the simulated UDP link (drivers/sim_link.h) and, later, the Crazyradio USB
// driver. A link is used by one thread (the radio thread); it is not thread-safe.
#pragma once

#include <cstdint>
#include <type_traits>

#include "core/status.h"
#include "core/time.h"

namespace pi2rh {

// One CRTP packet: header byte + up to 30 payload bytes (crazyflie-protocol.md §4.1,
// CRTP_MAX_DATA_SIZE 30 in the firmware's crtp.h).
inline constexpr int kCrtpMaxPayload = 30;
struct CrtpPacket {
  std::uint8_t header = 0;
  std::uint8_t size = 0;  // payload bytes used, 0..kCrtpMaxPayload
  std::uint8_t data[kCrtpMaxPayload] = {};
};
static_assert(std::is_trivially_copyable_v<CrtpPacket>);

// What one send() came back with.
struct LinkResult {
  bool acked = false;         // the vehicle acknowledged the packet (after `retries` resends)
  int retries = 0;            // resends needed (0 = first try)
  bool has_payload = false;   // the ack carried a downlink packet, in `payload`
  CrtpPacket payload;
};

// Link health as the station sees it (crazyflie-protocol.md §1.6, §2.5): counters since open().
struct LinkStats {
  std::uint64_t sent = 0;      // send() calls
  std::uint64_t acked = 0;     // of which acknowledged
  std::uint64_t retries = 0;   // resends summed over all sends
  std::uint64_t lost = 0;      // sends that gave up without an ack
  double ack_rate = 0.0;       // acked / sent over a recent window, 0..1
  double rssi_dbm = 0.0;       // stand-in for the radio's RSSI (simulated link: from loss)
  TimeNs last_ack_ns = 0;      // monotonic time of the latest ack, 0 = none yet
};

class Link {
 public:
  virtual ~Link() = default;
  // Sends one packet and waits at most the link's retry budget for the ack. Never blocks
  // unboundedly. kOk when the packet went out (acked or not: see result.acked); kIoError when the
  // link itself failed (socket error); kInvalidArgument for a packet.size over kCrtpMaxPayload.
  virtual Status send(const CrtpPacket& packet, LinkResult& result, TimeNs now_ns) = 0;
  virtual LinkStats stats() const = 0;
};

}  // namespace pi2rh
