// The Vicon Tracker UDP Object Stream receiver (mocap-udp.md §1, §5): one IPv4 UDP socket, one
// tracked object, frames handed out in order through MocapSource::receive().
//
// Per datagram: read with recvmsg into a fixed 2 KiB buffer (MSG_TRUNC reports the real length,
// so a datagram larger than the buffer is still seen as oversized); drop and count it when it
// comes from another address (or port, when one is configured) than the expected source; parse it
// (drivers/vicon_codec.h) and drop and count it when it is not well formed; then feed the frame
// number and whether the tracked object is in it to the sequencer (drivers/frame_sequencer.h),
// which says whether a frame is handed out and whether it is occluded.
//
// Time: arrival_ns is the kernel's receive stamp (SO_TIMESTAMPNS). The kernel stamps on
// CLOCK_REALTIME; it is moved to CLOCK_MONOTONIC with the offset (realtime - monotonic) measured
// at open() and measured again after every read, so NTP slewing or a clock step since open() does
// not shift arrival stamps. A stamp that still lands after the read (a step between the kernel's
// stamp and the read), or a missing stamp, is replaced by the monotonic time of the read and
// counted (clock_fallbacks). The stream carries no capture time (§2.2): with clock.rate_hz set,
// measured_ns = the frame clock's stamp (drivers/frame_clock.h: the arrival the frame would have
// had without delay, from its frame number) - latency_ms; with rate_hz 0, arrival_ns - latency_ms.
//
// Frames are handed out one per datagram in arrival order, never coalesced: the caller's thread
// must drain the socket faster than the stream rate (§2.2: queueing is where latency grows).
//
// Real-time: receive() is noexcept and allocates nothing. It returns by timeout_ns, except that
// it always works through up to kMinReadsPerCall queued datagrams (so a zero timeout still gets
// past a few bad ones); a flood cannot hold it longer. open() and wait_for_object() are set-up
// calls: they allocate, and open() throws std::runtime_error with a message naming the address
// and port. Not thread-safe: one owner thread.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/mocap.h"
#include "core/status.h"
#include "core/time.h"
#include "drivers/frame_clock.h"
#include "drivers/frame_sequencer.h"
#include "drivers/mocap_source.h"
#include "drivers/vicon_codec.h"

namespace pi2rh {

inline constexpr std::uint16_t kViconDefaultPort = 51001;  // mocap-udp.md §1.1, §5

struct ViconReceiverConfig {
  std::string bind_address = "0.0.0.0";    // IPv4 literal of the local interface
  std::uint16_t port = kViconDefaultPort;  // 0: any free port (tests; see bound_port())
  std::string source_address;              // IPv4 literal of the Tracker PC; required
  std::uint16_t source_port = 0;           // 0: any source port
  std::string object_name;                 // Tracker object name, 1..24 bytes (§1.2)
  // Capture-to-arrival latency of an undelayed frame, subtracted from its stamp to get measured_ns.
  // The stream carries no timestamp (§2.2); 6 ms is the same assumption as sim/mocap_sim.h.
  // Measure it for a real rig.
  double latency_ms = 6.0;
  FrameSequencerConfig sequencer;
  FrameClockConfig clock;  // rate_hz 0: stamps are arrival times

  std::string validate() const;  // empty when valid
};

// What wait_for_object() saw.
struct ViconObjectCheck {
  bool found = false;
  std::uint64_t datagrams = 0;    // well-formed datagrams from the source while waiting
  std::vector<std::string> seen;  // distinct object names seen, sorted
  std::string message;            // empty when found; else what is wrong, for the operator
};

class ViconReceiver final : public MocapSource {
 public:
  static constexpr int kMinReadsPerCall = 16;

  ViconReceiver() = default;
  ~ViconReceiver() override;
  ViconReceiver(const ViconReceiver&) = delete;
  ViconReceiver& operator=(const ViconReceiver&) = delete;

  // Validates the config, binds the socket and enables SO_TIMESTAMPNS. Throws std::runtime_error
  // ("vicon: ..."), e.g. when the port is in use or an address is not an IPv4 literal. A second
  // open() closes the first socket. Counters and sequencer start from zero.
  void open(const ViconReceiverConfig& config);
  void close() noexcept;
  bool is_open() const noexcept { return fd_ >= 0; }
  // The local port actually bound (differs from config.port when that was 0).
  std::uint16_t bound_port() const noexcept { return bound_port_; }

  // MocapSource: the next frame of the tracked object, or kTimeout when none arrived within
  // timeout_ns (<= 0: only what is already queued), or kIoError on a socket error (or not open).
  Status receive(MocapFrame& frame, TimeNs timeout_ns) noexcept override;
  MocapRxStats stats() const noexcept override;

  // Pre-flight check: reads datagrams for at most timeout_ns, returning as soon as one from the
  // source carries the tracked object. Frames read here are not handed out and do not reach the
  // sequencer; the receive counters do count them. Not real-time (allocates names).
  ViconObjectCheck wait_for_object(TimeNs timeout_ns);

 private:
  enum class ReadResult : std::uint8_t { kDatagram, kDropped, kEmpty, kError };
  // One non-blocking read and its checks (source, size, parse). kDatagram: parsed_ holds a
  // well-formed datagram and arrival_ns_ its stamp.
  ReadResult read_one() noexcept;
  // Sleeps until the socket is readable (kOk) or the deadline passes (kTimeout); kIoError.
  Status wait_readable(TimeNs deadline_ns) noexcept;
  void measure_clock_offset() noexcept;

  ViconReceiverConfig config_;
  int fd_ = -1;
  std::uint16_t bound_port_ = 0;
  std::uint32_t source_addr_be_ = 0;  // expected source, network byte order
  std::uint16_t source_port_be_ = 0;  // 0: any
  TimeNs latency_ns_ = 0;
  TimeNs realtime_minus_monotonic_ns_ = 0;
  FrameSequencer sequencer_;
  FrameClock clock_;
  std::int64_t clock_index_ = 0;   // frames since the stream's (re)start, gaps counted
  std::uint32_t clock_frame_ = 0;  // the frame number clock_index_ belongs to
  MocapRxStats stats_;
  TimeNs arrival_ns_ = 0;
  int read_errno_ = 0;  // errno of the last failed recvmsg
  vicon::ViconDatagram parsed_;
  alignas(8) std::uint8_t buffer_[2048] = {};
  alignas(8) std::uint8_t control_[64] = {};  // >= CMSG_SPACE(sizeof(timespec)); checked in .cc
};

}  // namespace pi2rh
