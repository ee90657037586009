#include "drivers/vicon_sender.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace pi2rh {
namespace {

bool parse_ipv4(const std::string& text, std::uint32_t& addr_be) {
  in_addr a{};
  if (inet_pton(AF_INET, text.c_str(), &a) != 1) return false;
  addr_be = a.s_addr;
  return true;
}

}  // namespace

std::string ViconSenderConfig::validate() const {
  std::uint32_t unused = 0;
  if (!parse_ipv4(destination_address, unused)) {
    return "destination_address '" + destination_address + "' is not an IPv4 address";
  }
  if (destination_port == 0) return "destination_port must be 1..65535";
  if (!parse_ipv4(source_address, unused)) {
    return "source_address '" + source_address + "' is not an IPv4 address";
  }
  if (block_bytes != 256 && block_bytes != 512 && block_bytes != 1024) {
    return "block_bytes must be 256, 512 or 1024 (mocap-udp.md §1.3)";
  }
  return {};
}

ViconSender::~ViconSender() { close(); }

void ViconSender::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  bound_port_ = 0;
}

void ViconSender::open(const ViconSenderConfig& config) {
  close();
  if (const std::string err = config.validate(); !err.empty()) {
    throw std::runtime_error("vicon sender: bad config: " + err);
  }
  std::uint32_t source_be = 0;
  parse_ipv4(config.destination_address, destination_addr_be_);
  parse_ipv4(config.source_address, source_be);
  destination_port_be_ = htons(config.destination_port);
  block_bytes_ = config.block_bytes;

  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) throw std::runtime_error("vicon sender: socket(): " + std::string(strerror(errno)));
  sockaddr_in local{};
  local.sin_family = AF_INET;
  local.sin_port = htons(config.source_port);
  local.sin_addr.s_addr = source_be;
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&local), sizeof(local)) != 0) {
    const int err = errno;
    ::close(fd);
    throw std::runtime_error("vicon sender: bind " + config.source_address + ":" +
                             std::to_string(config.source_port) + ": " + strerror(err));
  }
  sockaddr_in bound{};
  socklen_t len = sizeof(bound);
  getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  fd_ = fd;
  bound_port_ = ntohs(bound.sin_port);
  sent_ = 0;
  send_errors_ = 0;
}

Status ViconSender::send(std::uint32_t frame_number,
                         std::span<const vicon::ViconObjectPose> objects) noexcept {
  const Status s = vicon::encode_datagram(frame_number, objects, block_bytes_, buffer_);
  if (s != Status::kOk) return s;
  return send_raw({buffer_, block_bytes_});
}

Status ViconSender::send_raw(std::span<const std::uint8_t> bytes) noexcept {
  if (fd_ < 0) return Status::kIoError;
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = destination_port_be_;
  to.sin_addr.s_addr = destination_addr_be_;
  const ssize_t n = ::sendto(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL,
                             reinterpret_cast<const sockaddr*>(&to), sizeof(to));
  if (n < 0 || static_cast<std::size_t>(n) != bytes.size()) {
    ++send_errors_;
    return Status::kIoError;
  }
  ++sent_;
  return Status::kOk;
}

}  // namespace pi2rh
