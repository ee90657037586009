#include "drivers/vicon_receiver.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace pi2rh {
namespace {

static_assert(CMSG_SPACE(sizeof(timespec)) <= 64, "control_ buffer too small for SCM_TIMESTAMPNS");

TimeNs clock_ns(clockid_t id) noexcept {
  timespec ts{};
  clock_gettime(id, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

bool parse_ipv4(const std::string& text, std::uint32_t& addr_be) {
  in_addr a{};
  if (inet_pton(AF_INET, text.c_str(), &a) != 1) return false;
  addr_be = a.s_addr;
  return true;
}

std::string endpoint(const std::string& address, std::uint16_t port) {
  return address + ":" + std::to_string(port);
}

[[noreturn]] void fail(const std::string& what, int err) {
  throw std::runtime_error("vicon: " + what + (err != 0 ? ": " + std::string(strerror(err)) : ""));
}

}  // namespace

std::string ViconReceiverConfig::validate() const {
  std::uint32_t unused = 0;
  if (!parse_ipv4(bind_address, unused)) {
    return "bind_address '" + bind_address + "' is not an IPv4 address";
  }
  if (source_address.empty()) return "source_address (the Tracker PC) is required";
  if (!parse_ipv4(source_address, unused)) {
    return "source_address '" + source_address + "' is not an IPv4 address";
  }
  if (object_name.empty() || object_name.size() > vicon::kNameBytes ||
      object_name.find('\0') != std::string::npos) {
    return "object_name must be 1..24 bytes (mocap-udp.md §1.2)";
  }
  if (!std::isfinite(latency_ms) || latency_ms < 0.0 || latency_ms > 1000.0) {
    return "latency_ms must be in [0, 1000]";
  }
  if (std::string e = clock.validate(); !e.empty()) return "clock: " + e;
  return sequencer.validate();
}

ViconReceiver::~ViconReceiver() { close(); }

void ViconReceiver::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  bound_port_ = 0;
}

void ViconReceiver::open(const ViconReceiverConfig& config) {
  close();
  if (const std::string err = config.validate(); !err.empty()) fail("bad config: " + err, 0);
  std::uint32_t bind_be = 0;
  parse_ipv4(config.bind_address, bind_be);
  parse_ipv4(config.source_address, source_addr_be_);
  source_port_be_ = htons(config.source_port);
  config_ = config;
  latency_ns_ = static_cast<TimeNs>(std::llround(config.latency_ms * 1e6));

  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) fail("socket()", errno);
  // No SO_REUSEADDR: a second receiver on the same port must fail here, not share the stream.
  const int on = 1;
  if (setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof(on)) != 0) {
    const int err = errno;
    ::close(fd);
    fail("setsockopt(SO_TIMESTAMPNS)", err);
  }
  sockaddr_in local{};
  local.sin_family = AF_INET;
  local.sin_port = htons(config.port);
  local.sin_addr.s_addr = bind_be;
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&local), sizeof(local)) != 0) {
    const int err = errno;
    ::close(fd);
    const std::string where = endpoint(config.bind_address, config.port);
    if (err == EADDRINUSE) {
      fail("UDP port " + std::to_string(config.port) + " is in use (bind " + where +
               "); is another receiver running?",
           0);
    }
    if (err == EADDRNOTAVAIL) fail("bind " + where + ": no local interface has that address", 0);
    fail("bind " + where, err);
  }
  sockaddr_in bound{};
  socklen_t len = sizeof(bound);
  getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  fd_ = fd;
  bound_port_ = ntohs(bound.sin_port);
  sequencer_ = FrameSequencer(config.sequencer);
  clock_ = FrameClock(config.clock);
  clock_index_ = 0;
  clock_frame_ = 0;
  stats_ = {};
  measure_clock_offset();
}

void ViconReceiver::measure_clock_offset() noexcept {
  // Bracket the realtime read by two monotonic reads; the midpoint pairs them to ~100 ns.
  const TimeNs m0 = clock_ns(CLOCK_MONOTONIC);
  const TimeNs r = clock_ns(CLOCK_REALTIME);
  const TimeNs m1 = clock_ns(CLOCK_MONOTONIC);
  realtime_minus_monotonic_ns_ = r - (m0 + (m1 - m0) / 2);
}

MocapRxStats ViconReceiver::stats() const noexcept {
  MocapRxStats s = stats_;
  const FrameSequencerCounters& c = sequencer_.counters();
  s.duplicate = c.duplicate;
  s.out_of_order = c.out_of_order;
  s.gap_frames = c.gap_frames;
  s.occluded = c.occluded;
  s.wraps = c.wraps;
  s.restarts = c.restarts;
  s.continuations = c.continuations;
  s.clock_reanchors = clock_.reanchors();
  s.clock_max_delay_ns = clock_.max_delay_ns();
  return s;
}

ViconReceiver::ReadResult ViconReceiver::read_one() noexcept {
  sockaddr_in from{};
  iovec iov{buffer_, sizeof(buffer_)};
  msghdr msg{};
  msg.msg_name = &from;
  msg.msg_namelen = sizeof(from);
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control_;
  msg.msg_controllen = sizeof(control_);
  // MSG_TRUNC: for UDP, return the datagram's real length even when it exceeds the buffer
  // (recv(2)); msg_flags gets MSG_TRUNC then too.
  const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT | MSG_TRUNC);
  if (n < 0) {
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return ReadResult::kEmpty;
    read_errno_ = errno;
    return ReadResult::kError;
  }
  const TimeNs read_mono_ns = clock_ns(CLOCK_MONOTONIC);
  ++stats_.datagrams;

  if (from.sin_family != AF_INET || from.sin_addr.s_addr != source_addr_be_ ||
      (source_port_be_ != 0 && from.sin_port != source_port_be_)) {
    ++stats_.foreign_source;
    return ReadResult::kDropped;
  }
  if ((msg.msg_flags & MSG_TRUNC) != 0 || static_cast<std::size_t>(n) > vicon::kMaxDatagramBytes) {
    ++stats_.oversized;
    return ReadResult::kDropped;
  }
  const vicon::ParseStatus ps =
      vicon::parse_datagram({buffer_, static_cast<std::size_t>(n)}, parsed_);
  switch (ps) {
    case vicon::ParseStatus::kOk: break;
    case vicon::ParseStatus::kTruncated: ++stats_.truncated; return ReadResult::kDropped;
    case vicon::ParseStatus::kOversized: ++stats_.oversized; return ReadResult::kDropped;
    case vicon::ParseStatus::kGarbage: ++stats_.garbage; return ReadResult::kDropped;
  }
  stats_.skipped_items += static_cast<std::uint64_t>(parsed_.skipped_items);

  const timespec* stamp = nullptr;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS &&
        c->cmsg_len >= CMSG_LEN(sizeof(timespec))) {
      stamp = reinterpret_cast<const timespec*>(CMSG_DATA(c));
    }
  }
  measure_clock_offset();
  arrival_ns_ = read_mono_ns;
  if (stamp != nullptr) {
    timespec ts{};
    std::memcpy(&ts, stamp, sizeof(ts));  // CMSG_DATA need not be aligned for timespec
    const TimeNs kernel_mono_ns =
        static_cast<TimeNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec - realtime_minus_monotonic_ns_;
    if (kernel_mono_ns <= read_mono_ns) {
      arrival_ns_ = kernel_mono_ns;
    } else {
      ++stats_.clock_fallbacks;
    }
  } else {
    ++stats_.clock_fallbacks;
  }
  return ReadResult::kDatagram;
}

Status ViconReceiver::wait_readable(TimeNs deadline_ns) noexcept {
  for (;;) {
    const TimeNs left = deadline_ns - clock_ns(CLOCK_MONOTONIC);
    if (left <= 0) return Status::kTimeout;
    const timespec ts{static_cast<time_t>(left / kNsPerS), static_cast<long>(left % kNsPerS)};
    pollfd p{fd_, POLLIN, 0};
    const int r = ::ppoll(&p, 1, &ts, nullptr);
    if (r > 0) {
      // POLLERR/POLLHUP on a UDP socket: the next recvmsg reports the error.
      return Status::kOk;
    }
    if (r == 0) return Status::kTimeout;
    if (errno != EINTR) return Status::kIoError;
  }
}

Status ViconReceiver::receive(MocapFrame& frame, TimeNs timeout_ns) noexcept {
  if (fd_ < 0) return Status::kIoError;
  const TimeNs deadline_ns = clock_ns(CLOCK_MONOTONIC) + std::max<TimeNs>(timeout_ns, 0);
  for (int reads = 1;; ++reads) {
    const ReadResult r = read_one();
    if (r == ReadResult::kError) return Status::kIoError;
    if (r == ReadResult::kEmpty) {
      const Status w = wait_readable(deadline_ns);
      if (w != Status::kOk) return w;
      continue;
    }
    if (r == ReadResult::kDatagram) {
      const vicon::ViconObject* obj = parsed_.find(config_.object_name);
      const FrameSequencer::Step step = sequencer_.observe(parsed_.frame_number, obj != nullptr);
      if (step.deliver) {
        using V = FrameSequencer::Verdict;
        if (step.verdict == V::kFirst || step.verdict == V::kRestart) {
          clock_.reset();
          clock_index_ = 0;
        } else {
          // kNew: d >= 1 frames on (wraps included, modulo 2^32); a continuation: the same frame.
          clock_index_ += static_cast<std::uint32_t>(parsed_.frame_number - clock_frame_);
        }
        clock_frame_ = parsed_.frame_number;
        frame = MocapFrame{};
        frame.arrival_ns = arrival_ns_;
        frame.measured_ns = clock_.stamp(clock_index_, arrival_ns_) - latency_ns_;
        frame.frame_number = parsed_.frame_number;
        frame.occluded = step.occluded;
        if (obj != nullptr) {
          std::copy(obj->position_m, obj->position_m + 3, frame.position_m);
          std::copy(obj->attitude_rad, obj->attitude_rad + 3, frame.attitude_rad);
        }
        ++stats_.frames;
        return Status::kOk;
      }
    }
    // A dropped datagram: keep reading, past the deadline only for the first few.
    if (reads >= kMinReadsPerCall && clock_ns(CLOCK_MONOTONIC) >= deadline_ns) {
      return Status::kTimeout;
    }
  }
}

ViconObjectCheck ViconReceiver::wait_for_object(TimeNs timeout_ns) {
  ViconObjectCheck check;
  if (fd_ < 0) {
    check.message = "the Vicon receiver is not open";
    return check;
  }
  const TimeNs deadline_ns = clock_ns(CLOCK_MONOTONIC) + std::max<TimeNs>(timeout_ns, 0);
  for (;;) {
    const ReadResult r = read_one();
    if (r == ReadResult::kError) {
      check.message = "socket error on UDP port " + std::to_string(bound_port_) + ": " +
                      std::string(strerror(read_errno_));
      break;
    }
    if (r == ReadResult::kDatagram) {
      ++check.datagrams;
      for (int i = 0; i < parsed_.object_count; ++i) {
        std::string name(parsed_.objects[i].name_view());
        if (std::find(check.seen.begin(), check.seen.end(), name) == check.seen.end()) {
          check.seen.push_back(std::move(name));
        }
      }
      if (parsed_.find(config_.object_name) != nullptr) check.found = true;
    }
    if (check.found) break;
    if (r == ReadResult::kEmpty && wait_readable(deadline_ns) != Status::kOk) break;
    if (r != ReadResult::kEmpty && clock_ns(CLOCK_MONOTONIC) >= deadline_ns) break;
  }
  std::sort(check.seen.begin(), check.seen.end());
  if (check.found || !check.message.empty()) return check;
  if (check.datagrams == 0) {
    const MocapRxStats s = stats();
    char waited[32];
    std::snprintf(waited, sizeof(waited), "%.1f", ns_to_s(std::max<TimeNs>(timeout_ns, 0)));
    check.message = "no well-formed datagram from " + config_.source_address + " on UDP port " +
                    std::to_string(bound_port_) + " within " + waited + " s (" +
                    std::to_string(s.datagrams) + " read since open, " +
                    std::to_string(s.foreign_source) + " from other senders)";
    return check;
  }
  check.message = "object '" + config_.object_name + "' not in the stream; seen: ";
  if (check.seen.empty()) check.message += "(no objects)";
  for (std::size_t i = 0; i < check.seen.size(); ++i) {
    check.message += (i == 0 ? "" : ", ") + check.seen[i];
  }
  return check;
}

}  // namespace pi2rh
