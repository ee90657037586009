// A Vicon Tracker UDP Object Stream sender for the simulated vehicle and for tests: encodes one
// datagram per call (drivers/vicon_codec.h) and sends it to address:port, from a bound source
// port when one is given (so a receiver can be told which source port to accept).
//
// Real-time: send() and send_raw() are noexcept and allocate nothing (a fixed 1 KiB buffer);
// each is one non-blocking sendto(). Unconnected, so an ICMP "port unreachable" from a receiver
// that is not up yet does not surface as an error on the next send. open() throws
// std::runtime_error. Not thread-safe: one owner.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "core/status.h"
#include "drivers/vicon_codec.h"

namespace pi2rh {

struct ViconSenderConfig {
  std::string destination_address = "127.0.0.1";  // IPv4 literal
  std::uint16_t destination_port = 51001;         // Vicon's default (mocap-udp.md §1.1)
  std::string source_address = "0.0.0.0";         // local IPv4 address to send from
  std::uint16_t source_port = 0;                  // 0: an ephemeral port (see bound_port())
  std::size_t block_bytes = 1024;  // Data Block Size: 256, 512 or 1024 (§1.1, §1.3)

  std::string validate() const;  // empty when valid
};

class ViconSender {
 public:
  ViconSender() = default;
  ~ViconSender();
  ViconSender(const ViconSender&) = delete;
  ViconSender& operator=(const ViconSender&) = delete;

  // Binds the source address and port. Throws std::runtime_error naming the address and port.
  void open(const ViconSenderConfig& config);
  void close() noexcept;
  bool is_open() const noexcept { return fd_ >= 0; }
  std::uint16_t bound_port() const noexcept { return bound_port_; }

  // Encodes and sends one datagram of config.block_bytes. The encoder's kInvalidArgument or
  // kNonFinite (nothing sent); kIoError when the socket fails or the send would block.
  Status send(std::uint32_t frame_number, std::span<const vicon::ViconObjectPose> objects) noexcept;
  // Sends the bytes as they are (fault injection, tests); at most 65507 bytes (UDP over IPv4).
  Status send_raw(std::span<const std::uint8_t> bytes) noexcept;

  std::uint64_t sent() const noexcept { return sent_; }
  std::uint64_t send_errors() const noexcept { return send_errors_; }

 private:
  int fd_ = -1;
  std::uint16_t bound_port_ = 0;
  std::size_t block_bytes_ = 1024;
  std::uint32_t destination_addr_be_ = 0;
  std::uint16_t destination_port_be_ = 0;
  std::uint64_t sent_ = 0;
  std::uint64_t send_errors_ = 0;
  std::uint8_t buffer_[vicon::kMaxDatagramBytes] = {};
};

}  // namespace pi2rh
