#include "drivers/sim_link.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <initializer_list>
#include <stdexcept>

namespace pi2rh {
namespace {

constexpr int kMaxDatagram = 1 + kCrtpMaxPayload;  // header + payload (§4.1)
constexpr int kMaxAck = 1 + kMaxDatagram;          // ack byte + one downlink packet
constexpr std::uint8_t kAckByte = 0xF3;            // null header: port 15, channel 3 (§2.2)
constexpr int kMaxRetries = 15;                    // the radio's ARC is 4 bits (§1.2)
constexpr double kRssiBestDbm = -40.0;
constexpr double kRssiSpanDb = 60.0;

bool is_null(std::uint8_t h) { return (h & 0xF3) == 0xF3; }

// Only the receiving thread writes a vehicle counter, so load + store is enough.
void bump(std::atomic<std::uint64_t>& c) noexcept {
  c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
}

TimeNs mono_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

// Waits until fd is readable or the monotonic deadline passes: > 0 readable, 0 timed out,
// < 0 error (errno set; EINTR is retried here).
int wait_readable(int fd, TimeNs deadline_ns) noexcept {
  for (;;) {
    const TimeNs left = deadline_ns - mono_ns();
    timespec ts{0, 0};
    if (left > 0) {
      ts.tv_sec = static_cast<time_t>(left / kNsPerS);
      ts.tv_nsec = static_cast<long>(left % kNsPerS);
    }
    pollfd p{fd, POLLIN, 0};
    const int r = ppoll(&p, 1, &ts, nullptr);
    if (r < 0 && errno == EINTR) continue;
    return r;
  }
}

std::string describe(const std::string& host, std::uint16_t port) {
  return host + ":" + std::to_string(port);
}

[[noreturn]] void fail(const std::string& what, int err) {
  throw std::runtime_error("sim_link: " + what + ": " + std::strerror(err));
}

sockaddr_in parse_ipv4(const std::string& host, std::uint16_t port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  if (inet_pton(AF_INET, host.c_str(), &a.sin_addr) != 1)
    throw std::runtime_error("sim_link: bad IPv4 address '" + host + "' (want a dotted quad)");
  return a;
}

int udp_socket(const sockaddr_in& bind_to, const std::string& name) {
  const int fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) fail("socket", errno);
  if (bind(fd, reinterpret_cast<const sockaddr*>(&bind_to), sizeof bind_to) != 0) {
    const int err = errno;
    ::close(fd);
    fail("cannot bind " + name, err);
  }
  return fd;
}

std::uint16_t bound_port(int fd) {
  sockaddr_in a{};
  socklen_t len = sizeof a;
  if (getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) fail("getsockname", errno);
  return ntohs(a.sin_port);
}

}  // namespace

// ---- station ----

std::string SimLinkConfig::validate() const {
  if (ack_timeout_ns <= 0 || ack_timeout_ns > 10 * kNsPerS) return "ack_timeout_ns";
  if (max_retries < 0 || max_retries > kMaxRetries) return "max_retries";
  if (window < 1 || window > 100000) return "window";
  if (vehicle_port == 0) return "vehicle_port";
  return {};
}

SimLink::~SimLink() { close(); }

void SimLink::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

void SimLink::open(const SimLinkConfig& config) {
  const std::string bad = config.validate();
  if (!bad.empty()) throw std::runtime_error("sim_link: invalid config field " + bad);
  const sockaddr_in vehicle = parse_ipv4(config.vehicle_host, config.vehicle_port);
  close();
  sockaddr_in local{};
  local.sin_family = AF_INET;
  local.sin_addr.s_addr = htonl(INADDR_ANY);
  local.sin_port = htons(config.local_port);
  const int fd = udp_socket(local, "local port " + std::to_string(config.local_port));
  // Connected: only the vehicle's datagrams come in, and a missing vehicle shows as ECONNREFUSED.
  if (connect(fd, reinterpret_cast<const sockaddr*>(&vehicle), sizeof vehicle) != 0) {
    const int err = errno;
    ::close(fd);
    fail("cannot connect to " + describe(config.vehicle_host, config.vehicle_port), err);
  }
  local_port_ = bound_port(fd);
  fd_ = fd;
  cfg_ = config;
  seq_ = 0;
  stats_ = LinkStats{};
  counters_ = SimLinkCounters{};
  send_ring_.assign(static_cast<std::size_t>(config.window), 0);
  attempt_ring_.assign(static_cast<std::size_t>(config.window), 0);
  send_pos_ = send_fill_ = send_ok_ = 0;
  attempt_pos_ = attempt_fill_ = attempt_fail_ = 0;
}

void SimLink::drain() noexcept {
  if (fd_ < 0) return;
  std::uint8_t buf[kMaxAck + 1];
  for (;;) {
    const ssize_t n = recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EINTR) continue;
      return;  // EAGAIN, or a pending ECONNREFUSED consumed here
    }
    if (n >= 1 && n <= kMaxAck && is_null(buf[0])) {
      ++counters_.stale_acks;
    } else {
      ++counters_.malformed_acks;
    }
  }
}

SimLink::Wait SimLink::wait_ack(std::uint8_t seq, TimeNs deadline_mono_ns,
                                LinkResult& result) noexcept {
  std::uint8_t buf[kMaxAck + 1];  // one spare byte: a longer datagram shows as oversize
  for (;;) {
    const int r = wait_readable(fd_, deadline_mono_ns);
    if (r == 0) return Wait::kNoAck;
    if (r < 0) return Wait::kError;
    const ssize_t n = recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) continue;
      if (errno == ECONNREFUSED) {
        ++counters_.refused;
        return Wait::kNoAck;
      }
      return Wait::kError;
    }
    if (n < 1 || n > kMaxAck || !is_null(buf[0])) {
      ++counters_.malformed_acks;
      continue;
    }
    if (((buf[0] >> 2) & 0x03) != seq) {
      ++counters_.stale_acks;
      continue;
    }
    // The downlink packet, if any and not itself a null packet (§2.2).
    if (n >= 2 && !is_null(buf[1])) {
      result.has_payload = true;
      result.payload = CrtpPacket{};
      result.payload.header = buf[1];
      result.payload.size = static_cast<std::uint8_t>(n - 2);
      std::memcpy(result.payload.data, buf + 2, static_cast<std::size_t>(n - 2));
    }
    return Wait::kAcked;
  }
}

void SimLink::record(bool acked, int failed_attempts, int attempts) noexcept {
  const std::size_t w = send_ring_.size();
  if (send_fill_ == w)
    send_ok_ -= send_ring_[send_pos_];
  else
    ++send_fill_;
  send_ring_[send_pos_] = acked ? 1 : 0;
  send_ok_ += send_ring_[send_pos_];
  send_pos_ = (send_pos_ + 1) % w;
  for (int i = 0; i < attempts; ++i) {
    const std::uint8_t failed = i < failed_attempts ? 1 : 0;
    if (attempt_fill_ == w)
      attempt_fail_ -= attempt_ring_[attempt_pos_];
    else
      ++attempt_fill_;
    attempt_ring_[attempt_pos_] = failed;
    attempt_fail_ += failed;
    attempt_pos_ = (attempt_pos_ + 1) % w;
  }
  stats_.ack_rate = static_cast<double>(send_ok_) / static_cast<double>(send_fill_);
  stats_.rssi_dbm = kRssiBestDbm - kRssiSpanDb * static_cast<double>(attempt_fail_) /
                                       static_cast<double>(attempt_fill_);
}

Status SimLink::send(const CrtpPacket& packet, LinkResult& result, TimeNs now_ns) noexcept {
  result = LinkResult{};
  if (fd_ < 0) return Status::kIoError;
  if (packet.size > kCrtpMaxPayload) return Status::kInvalidArgument;
  drain();
  seq_ = static_cast<std::uint8_t>((seq_ + 1) & 0x03);
  std::uint8_t out[kMaxDatagram];
  out[0] = static_cast<std::uint8_t>((packet.header & 0xF3) | (seq_ << 2));
  std::memcpy(out + 1, packet.data, packet.size);
  const std::size_t len = 1u + packet.size;

  const TimeNs start = mono_ns();
  int attempts = 0;
  Wait w = Wait::kNoAck;
  while (attempts <= cfg_.max_retries) {
    ++attempts;
    ++counters_.attempts;
    const TimeNs deadline = mono_ns() + cfg_.ack_timeout_ns;
    ssize_t n;
    do {
      n = ::send(fd_, out, len, 0);
    } while (n < 0 && errno == EINTR);
    if (n < 0 && errno == ECONNREFUSED) {
      ++counters_.refused;  // the error of an earlier datagram; this attempt did not go out
      w = Wait::kNoAck;
    } else if (n < 0) {
      w = Wait::kError;
    } else {
      w = wait_ack(seq_, deadline, result);
    }
    if (w != Wait::kNoAck) break;
  }
  const TimeNs end = mono_ns();
  if (end - start > counters_.max_send_ns) counters_.max_send_ns = end - start;
  if (w == Wait::kError) return Status::kIoError;

  const bool acked = w == Wait::kAcked;
  result.acked = acked;
  result.retries = attempts - 1;
  ++stats_.sent;
  stats_.retries += static_cast<std::uint64_t>(result.retries);
  if (acked) {
    ++stats_.acked;
    stats_.last_ack_ns = now_ns + (end - start);
  } else {
    ++stats_.lost;
  }
  record(acked, acked ? attempts - 1 : attempts, attempts);
  return Status::kOk;
}

// ---- vehicle ----

std::string SimVehicleLinkConfig::validate() const {
  if (!(uplink_loss >= 0.0 && uplink_loss <= 1.0)) return "uplink_loss";
  if (!(ack_loss >= 0.0 && ack_loss <= 1.0)) return "ack_loss";
  if (downlink_queue < 1 || downlink_queue > 1024) return "downlink_queue";
  return {};
}

SimVehicleLink::~SimVehicleLink() { close(); }

void SimVehicleLink::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

void SimVehicleLink::open(const SimVehicleLinkConfig& config) {
  const std::string bad = config.validate();
  if (!bad.empty()) throw std::runtime_error("sim_link: invalid vehicle config field " + bad);
  const sockaddr_in addr = parse_ipv4(config.bind_host, config.port);
  close();
  const int fd = udp_socket(addr, describe(config.bind_host, config.port));
  port_ = bound_port(fd);
  fd_ = fd;
  link_down_.store(config.link_down);
  uplink_loss_.store(config.uplink_loss);
  ack_loss_.store(config.ack_loss);
  rng_ = config.seed;
  queue_.assign(static_cast<std::size_t>(config.downlink_queue), CrtpPacket{});
  queue_head_ = queue_size_ = 0;
  has_last_ = false;
  for (std::atomic<std::uint64_t>* c :
       {&counters_.datagrams, &counters_.delivered, &counters_.polls, &counters_.duplicates,
        &counters_.malformed, &counters_.dropped_link_down, &counters_.dropped_uplink,
        &counters_.dropped_acks, &counters_.acks_sent, &counters_.downlink_sent,
        &counters_.downlink_full, &counters_.send_errors})
    c->store(0, std::memory_order_relaxed);
}

SimVehicleCounters SimVehicleLink::counters() const noexcept {
  const auto get = [](const std::atomic<std::uint64_t>& c) {
    return c.load(std::memory_order_relaxed);
  };
  SimVehicleCounters s;
  s.datagrams = get(counters_.datagrams);
  s.delivered = get(counters_.delivered);
  s.polls = get(counters_.polls);
  s.duplicates = get(counters_.duplicates);
  s.malformed = get(counters_.malformed);
  s.dropped_link_down = get(counters_.dropped_link_down);
  s.dropped_uplink = get(counters_.dropped_uplink);
  s.dropped_acks = get(counters_.dropped_acks);
  s.acks_sent = get(counters_.acks_sent);
  s.downlink_sent = get(counters_.downlink_sent);
  s.downlink_full = get(counters_.downlink_full);
  s.send_errors = get(counters_.send_errors);
  return s;
}

double SimVehicleLink::uniform() noexcept {
  // SplitMix64 (Steele, Lea & Flood 2014), top 53 bits as a double in [0, 1).
  rng_ += 0x9e3779b97f4a7c15ULL;
  std::uint64_t z = rng_;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-53;
}

Status SimVehicleLink::queue_downlink(const CrtpPacket& packet) noexcept {
  if (packet.size > kCrtpMaxPayload) return Status::kInvalidArgument;
  if (fd_ < 0 || queue_size_ == queue_.size()) {
    bump(counters_.downlink_full);
    return Status::kUnavailable;
  }
  queue_[(queue_head_ + queue_size_) % queue_.size()] = packet;
  ++queue_size_;
  return Status::kOk;
}

Status SimVehicleLink::receive(VehicleRx& rx, TimeNs timeout_ns) noexcept {
  if (fd_ < 0) return Status::kIoError;
  const TimeNs deadline = mono_ns() + (timeout_ns > 0 ? timeout_ns : 0);
  std::uint8_t buf[kMaxDatagram + 1];  // one spare byte: a longer datagram shows as oversize
  for (;;) {
    sockaddr_in from{};
    socklen_t from_len = sizeof from;
    const ssize_t n =
        recvfrom(fd_, buf, sizeof buf, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &from_len);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != ECONNREFUSED) return Status::kIoError;
      const int r = wait_readable(fd_, deadline);
      if (r == 0) return Status::kTimeout;
      if (r < 0) return Status::kIoError;
      continue;
    }
    bump(counters_.datagrams);
    if (n < 1 || n > kMaxDatagram) {
      bump(counters_.malformed);
      continue;
    }
    if (link_down_.load(std::memory_order_relaxed)) {
      bump(counters_.dropped_link_down);
      continue;
    }
    if (uniform() < uplink_loss_.load(std::memory_order_relaxed)) {
      bump(counters_.dropped_uplink);
      continue;
    }
    const std::uint8_t seq = (buf[0] >> 2) & 0x03;
    if (uniform() < ack_loss_.load(std::memory_order_relaxed)) {
      bump(counters_.dropped_acks);  // its downlink packet, if any, stays queued
    } else {
      std::uint8_t ack[kMaxAck];
      std::size_t len = 1;
      ack[0] = static_cast<std::uint8_t>(kAckByte | (seq << 2));
      if (queue_size_ > 0) {
        const CrtpPacket& d = queue_[queue_head_];
        ack[1] = d.header;
        std::memcpy(ack + 2, d.data, d.size);
        len += 1u + d.size;
      }
      const ssize_t s =
          sendto(fd_, ack, len, 0, reinterpret_cast<const sockaddr*>(&from), from_len);
      if (s < 0) {
        bump(counters_.send_errors);
      } else {
        bump(counters_.acks_sent);
        if (queue_size_ > 0) {
          queue_head_ = (queue_head_ + 1) % queue_.size();
          --queue_size_;
          bump(counters_.downlink_sent);
        }
      }
    }
    if (is_null(buf[0])) {
      bump(counters_.polls);
      continue;
    }
    rx.packet = CrtpPacket{};
    rx.packet.header = static_cast<std::uint8_t>(buf[0] & 0xF3);
    rx.packet.size = static_cast<std::uint8_t>(n - 1);
    std::memcpy(rx.packet.data, buf + 1, static_cast<std::size_t>(n - 1));
    rx.arrival_ns = mono_ns();
    rx.duplicate = has_last_ && seq == last_seq_ && rx.packet.header == last_.header &&
                   rx.packet.size == last_.size &&
                   std::memcmp(rx.packet.data, last_.data, last_.size) == 0;
    if (rx.duplicate) bump(counters_.duplicates);
    has_last_ = true;
    last_seq_ = seq;
    last_ = rx.packet;
    bump(counters_.delivered);
    return Status::kOk;
  }
}

}  // namespace pi2rh
