// The simulated radio link: CRTP over UDP (loopback in practice), with the Crazyradio's
// send -> (ack, retries, downlink payload) behaviour (crazyflie-protocol.md §12.5 option B) on a
// cflib/CrazySim-compatible wire (§12.1, §12.5 option A).
//
// Wire format
//   Uplink, station -> vehicle: one datagram = one CRTP packet, header byte + 0..30 payload bytes
//     (1..31 bytes), as cflib's udp:// driver and CrazySim carry them (§3, §12.1). SimLink writes a
//     2-bit sequence number into the header's link bits (bits 3..2, which the firmware ignores,
//     §4.1) and keeps it for the resends of one send(), as safelink does (§2.4).
//   Ack, vehicle -> station: [0xF3 | seq << 2] [downlink CRTP packet: header + 0..30 bytes].
//     Byte 0 is a CRTP null header (port 15, channel 3, §2.2) whose link bits repeat the
//     acknowledged datagram's; the rest, when present, is one downlink packet, as in the nRF's ack
//     payload (§1.5, §2.2). An empty ack is that one byte. cflib-style clients drop the whole ack
//     as a null packet (§12.5); cflib's scan probe 0xFF comes back as 0xFF, like CrazySim's
//     (§12.1).
//   Acks whose sequence number is not the current send's are stale and counted (2 bits: an ack
//   more than three sends late would be mistaken; stale acks are drained before every send).
//
// Station side (SimLink, the Link of drivers/link.h): send() sends, waits up to ack_timeout_ns
// for the ack, resends up to max_retries times (ARC, §1.3); an unreachable vehicle (ICMP port
// unreachable) fails an attempt at once. It returns within (max_retries + 1) x ack_timeout_ns plus
// the system calls. Stats: ack_rate = acked / sent over the last `window` sends; rssi_dbm, a
// stand-in for the radio's RSSI, = -40 - 60 f dBm, f the fraction of failed attempts over the last
// `window` attempts (-40 dBm: no loss; -100 dBm: nothing gets through).
//
// Vehicle side (SimVehicleLink): binds a port, learns the station's address from every datagram
// (as CrazySim does, §12.1), acks each one at once with the next queued downlink packet, and
// hands non-null packets to its caller (null packets are polls: acked, not delivered). Fault
// injection, settable from any thread: link down (nothing received, nothing acked), uplink loss
// (the datagram vanishes: no delivery, no ack) and ack loss (delivered, ack dropped; its downlink
// packet stays queued for the next ack). Draws come from a seeded generator, one per decision.
//
// Real-time: open() allocates and throws std::runtime_error naming the address (bad address, port
// in use); after it, send(), receive() and queue_downlink() are noexcept, bounded by their
// timeouts and allocation-free. Each object belongs to one thread (except the fault setters).
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"
#include "core/time.h"
#include "drivers/link.h"

namespace pi2rh {

inline constexpr std::uint16_t kSimLinkDefaultPort = 19850;  // CrazySim/cflib: 19850 + N (§12.1)

struct SimLinkConfig {
  std::string vehicle_host = "127.0.0.1";  // IPv4, dotted quad
  std::uint16_t vehicle_port = kSimLinkDefaultPort;
  std::uint16_t local_port = 0;           // 0: any free port
  TimeNs ack_timeout_ns = 10 * kNsPerMs;  // per attempt, <= 10 s; link-cpp's IN timeout (§1.5)
  int max_retries = 3;                    // resends after the first try; ARC 3 (§1.3)
  int window = 100;                       // sends / attempts in the ack-rate, RSSI windows

  // Empty when usable, else the first offending field.
  std::string validate() const;
};

// Station-side counters beyond LinkStats, since open().
struct SimLinkCounters {
  std::uint64_t attempts = 0;        // datagrams sent (first tries + resends)
  std::uint64_t stale_acks = 0;      // acks of an earlier send (late), discarded
  std::uint64_t malformed_acks = 0;  // datagrams that are not an ack
  std::uint64_t refused = 0;         // attempts failed by ICMP port unreachable (no vehicle)
  TimeNs max_send_ns = 0;            // longest send() so far, on the monotonic clock
};

class SimLink final : public Link {
 public:
  SimLink() = default;
  ~SimLink() override;
  SimLink(const SimLink&) = delete;
  SimLink& operator=(const SimLink&) = delete;

  // Opens (or reopens) the socket, connected to the vehicle; resets stats and counters.
  void open(const SimLinkConfig& config);
  void close() noexcept;
  bool is_open() const noexcept { return fd_ >= 0; }
  std::uint16_t local_port() const noexcept { return local_port_; }

  // Link: kOk when the packet went out (acked or not), kInvalidArgument for a payload over 30
  // bytes, kIoError when the socket failed or the link is not open. now_ns: the caller's clock
  // (monotonic), used to stamp last_ack_ns.
  Status send(const CrtpPacket& packet, LinkResult& result, TimeNs now_ns) noexcept override;
  LinkStats stats() const override { return stats_; }
  const SimLinkCounters& counters() const noexcept { return counters_; }
  // Discards datagrams already received (counted as stale or malformed); send() does this first.
  void drain() noexcept;

 private:
  enum class Wait : std::uint8_t { kAcked, kNoAck, kError };
  Wait wait_ack(std::uint8_t seq, TimeNs deadline_mono_ns, LinkResult& result) noexcept;
  void record(bool acked, int failed_attempts, int attempts) noexcept;

  SimLinkConfig cfg_;
  int fd_ = -1;
  std::uint16_t local_port_ = 0;
  std::uint8_t seq_ = 0;
  LinkStats stats_;
  SimLinkCounters counters_;
  // Ring windows (sized at open): 1 = acked / attempt succeeded.
  std::vector<std::uint8_t> send_ring_, attempt_ring_;
  std::size_t send_pos_ = 0, send_fill_ = 0, send_ok_ = 0;
  std::size_t attempt_pos_ = 0, attempt_fill_ = 0, attempt_fail_ = 0;
};

struct SimVehicleLinkConfig {
  std::string bind_host = "127.0.0.1";       // IPv4, dotted quad; "0.0.0.0" for any interface
  std::uint16_t port = kSimLinkDefaultPort;  // 0: any free port (see port())
  double uplink_loss = 0.0;                  // probability that a datagram is lost on the way up
  double ack_loss = 0.0;                     // probability that a delivered datagram's ack is lost
  bool link_down = false;
  std::uint64_t seed = 1;
  int downlink_queue = 8;  // packets; the nRF's TX queue holds 8 (§2.1)

  std::string validate() const;
};

struct VehicleRx {
  CrtpPacket packet;       // as sent, with the link bits (the sequence number) cleared
  TimeNs arrival_ns = 0;   // monotonic clock at receipt
  bool duplicate = false;  // same sequence number and bytes as the previous delivered packet:
                           // a resend after a lost ack (or a client that repeats itself)
};

struct SimVehicleCounters {
  std::uint64_t datagrams = 0;          // read from the socket
  std::uint64_t delivered = 0;          // handed out by receive()
  std::uint64_t polls = 0;              // null packets, acked, not delivered
  std::uint64_t duplicates = 0;         // delivered with duplicate = true
  std::uint64_t malformed = 0;          // empty or over 31 bytes: dropped
  std::uint64_t dropped_link_down = 0;  // ignored while the link was down
  std::uint64_t dropped_uplink = 0;     // lost by uplink_loss
  std::uint64_t dropped_acks = 0;       // acks lost by ack_loss
  std::uint64_t acks_sent = 0;
  std::uint64_t downlink_sent = 0;  // downlink packets that left with an ack
  std::uint64_t downlink_full = 0;  // queue_downlink() refusals
  std::uint64_t send_errors = 0;    // ack sendto() failures
};

class SimVehicleLink {
 public:
  SimVehicleLink() = default;
  ~SimVehicleLink();
  SimVehicleLink(const SimVehicleLink&) = delete;
  SimVehicleLink& operator=(const SimVehicleLink&) = delete;

  void open(const SimVehicleLinkConfig& config);  // throws std::runtime_error
  void close() noexcept;
  bool is_open() const noexcept { return fd_ >= 0; }
  std::uint16_t port() const noexcept { return port_; }  // the bound port

  // Waits at most timeout_ns (<= 0: only what is already queued) for the next non-null packet,
  // acking every datagram it reads. kOk with rx filled, kTimeout, or kIoError (socket failure or
  // not open).
  Status receive(VehicleRx& rx, TimeNs timeout_ns) noexcept;
  // Queues a downlink packet for the next ack; kUnavailable when the queue is full,
  // kInvalidArgument for a payload over 30 bytes.
  Status queue_downlink(const CrtpPacket& packet) noexcept;

  void set_link_down(bool down) noexcept { link_down_.store(down, std::memory_order_relaxed); }
  void set_uplink_loss(double p) noexcept { uplink_loss_.store(p, std::memory_order_relaxed); }
  void set_ack_loss(double p) noexcept { ack_loss_.store(p, std::memory_order_relaxed); }
  // A snapshot; any thread (each counter is read atomically, not all of them at one instant).
  SimVehicleCounters counters() const noexcept;

 private:
  double uniform() noexcept;

  int fd_ = -1;
  std::uint16_t port_ = 0;
  std::atomic<bool> link_down_{false};
  std::atomic<double> uplink_loss_{0.0};
  std::atomic<double> ack_loss_{0.0};
  std::uint64_t rng_ = 0;
  std::vector<CrtpPacket> queue_;  // ring, sized at open
  std::size_t queue_head_ = 0, queue_size_ = 0;
  bool has_last_ = false;
  std::uint8_t last_seq_ = 0;
  CrtpPacket last_;
  // The receiving thread counts, other threads may read (relaxed atomics).
  struct Counters {
    std::atomic<std::uint64_t> datagrams{0}, delivered{0}, polls{0}, duplicates{0}, malformed{0},
        dropped_link_down{0}, dropped_uplink{0}, dropped_acks{0}, acks_sent{0}, downlink_sent{0},
        downlink_full{0}, send_errors{0};
  } counters_;
};

}  // namespace pi2rh
