// The simulated radio link over real loopback sockets: a vehicle endpoint on its own thread, the
// station's SimLink on the test thread. Counts are checked as exact identities between the two
// ends (each failed attempt is a drop at the vehicle or an ack that came too late and was
// discarded as stale), so scheduling delays cannot make them flaky; nothing asserts a duration
// except the lower bound the link's own timeouts impose.
#include "drivers/sim_link.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <doctest/doctest.h>

#include "drivers/crtp.h"
#include "tests/common/alloc_counter.h"

namespace pi2rh {
namespace {

// Runs a vehicle endpoint's receive loop until stop(); then reads what is left, so that every
// datagram the station sent has been seen (and acked) before the test looks at counters.
class VehicleThread {
 public:
  using OnRx = std::function<void(const VehicleRx&, SimVehicleLink&)>;
  explicit VehicleThread(SimVehicleLink& v, OnRx on_rx = {}, std::size_t capacity = 4096)
      : v_(v), on_rx_(std::move(on_rx)), got_(capacity) {
    thread_ = std::thread([this] { run(); });
  }
  ~VehicleThread() { stop(); }
  void stop() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
  }
  const std::vector<VehicleRx>& got() const { return got_; }
  std::size_t count() const { return n_; }
  Status last_error() const { return error_; }

 private:
  void run() {
    VehicleRx rx;
    for (;;) {
      const bool stopping = stop_.load();
      const Status s = v_.receive(rx, stopping ? 0 : 2 * kNsPerMs);
      if (s == Status::kOk) {
        if (n_ < got_.size()) got_[n_++] = rx;
        if (on_rx_) on_rx_(rx, v_);
      } else if (s == Status::kTimeout) {
        if (stopping) return;
      } else {
        error_ = s;
        return;
      }
    }
  }
  SimVehicleLink& v_;
  OnRx on_rx_;
  std::vector<VehicleRx> got_;
  std::size_t n_ = 0;
  Status error_ = Status::kOk;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// Waits (at most 10 s) until the vehicle thread has read n datagrams, so that a fault switched
// next applies to the datagrams after them only.
void wait_datagrams(const SimVehicleLink& v, std::uint64_t n) {
  for (int i = 0; i < 10000 && v.counters().datagrams < n; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  REQUIRE(v.counters().datagrams == n);
}

SimVehicleLinkConfig vehicle_cfg() {
  SimVehicleLinkConfig c;
  c.port = 0;  // ephemeral: tests never collide on a fixed port
  return c;
}
// Where a test needs every ack in time, the timeout is 2 s: only a vehicle thread stalled that
// long could fail it.
SimLinkConfig station_cfg(std::uint16_t port, TimeNs timeout_ns = 2 * kNsPerS, int retries = 3) {
  SimLinkConfig c;
  c.vehicle_port = port;
  c.ack_timeout_ns = timeout_ns;
  c.max_retries = retries;
  return c;
}
CrtpPacket packet(std::uint8_t header, std::initializer_list<std::uint8_t> data) {
  CrtpPacket p;
  p.header = header;
  for (std::uint8_t b : data) p.data[p.size++] = b;
  return p;
}
bool same(const CrtpPacket& a, const CrtpPacket& b) {
  if (a.header != b.header || a.size != b.size) return false;
  for (int i = 0; i < a.size; ++i)
    if (a.data[i] != b.data[i]) return false;
  return true;
}
std::string open_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no exception)";
}

TEST_CASE("configs are validated and open() names what is wrong") {
  CHECK(SimLinkConfig{}.validate().empty());
  CHECK(SimVehicleLinkConfig{}.validate().empty());
  SimLinkConfig s;
  s.ack_timeout_ns = 0;
  CHECK(s.validate() == "ack_timeout_ns");
  s = {};
  s.max_retries = 16;
  CHECK(s.validate() == "max_retries");
  s = {};
  s.window = 0;
  CHECK(s.validate() == "window");
  SimVehicleLinkConfig v;
  v.uplink_loss = 1.5;
  CHECK(v.validate() == "uplink_loss");
  v = {};
  v.ack_loss = -0.1;
  CHECK(v.validate() == "ack_loss");

  SimLink link;
  s = {};
  s.vehicle_host = "localhost";  // not a dotted quad
  CHECK(open_error([&] { link.open(s); }).find("bad IPv4 address 'localhost'") !=
        std::string::npos);
  CHECK_FALSE(link.is_open());
  SimVehicleLink veh;
  v = vehicle_cfg();
  v.bind_host = "300.1.2.3";
  CHECK(open_error([&] { veh.open(v); }).find("bad IPv4 address") != std::string::npos);

  SimVehicleLink first, second;
  first.open(vehicle_cfg());
  v = vehicle_cfg();
  v.port = first.port();
  const std::string in_use = open_error([&] { second.open(v); });
  CHECK(in_use.find("cannot bind 127.0.0.1:" + std::to_string(first.port())) != std::string::npos);
  CHECK(in_use.find("in use") != std::string::npos);
  CHECK_FALSE(second.is_open());
}

TEST_CASE(
    "no loss: every send acked at the first try; the vehicle gets the packets byte for byte") {
  SimVehicleLink veh;
  veh.open(vehicle_cfg());
  SimLink link;
  link.open(station_cfg(veh.port()));
  VehicleThread vt(veh);
  std::vector<CrtpPacket> sent;
  const crtp::ThrustScale scale;
  for (int i = 0; i < 200; ++i) {
    CrtpPacket p;
    Control u;
    u[kCmdP] = 0.01f * static_cast<float>(i);
    u[kThrust] = 0.3f;
    REQUIRE(crtp::encode_rate_setpoint(u, crtp::RateSetpointFormat::kManual, scale, p) ==
            Status::kOk);
    if (i % 50 == 7) p = packet(0x6C, {});  // an empty payload
    if (i % 50 == 8) {                      // a full one
      p = packet(0x2F, {});
      for (int k = 0; k < kCrtpMaxPayload; ++k) p.data[p.size++] = static_cast<std::uint8_t>(k);
    }
    LinkResult r;
    REQUIRE(link.send(p, r, 1000 + i) == Status::kOk);
    CHECK(r.acked);
    CHECK(r.retries == 0);
    CHECK_FALSE(r.has_payload);
    sent.push_back(p);
  }
  vt.stop();
  link.drain();
  const LinkStats st = link.stats();
  CHECK(st.sent == 200);
  CHECK(st.acked == 200);
  CHECK(st.retries == 0);
  CHECK(st.lost == 0);
  CHECK(st.ack_rate == 1.0);
  CHECK(st.rssi_dbm == -40.0);
  CHECK(st.last_ack_ns >= 1000 + 199);
  CHECK(link.counters().attempts == 200);
  CHECK(link.counters().stale_acks == 0);
  REQUIRE(vt.count() == 200);
  for (std::size_t i = 0; i < 200; ++i) {
    CrtpPacket want = sent[i];
    want.header &= 0xF3;  // the link bits carried the sequence number
    CHECK(same(vt.got()[i].packet, want));
    CHECK_FALSE(vt.got()[i].duplicate);
    CHECK(vt.got()[i].arrival_ns > 0);
  }
  CHECK(veh.counters().acks_sent == 200);
  CHECK(vt.last_error() == Status::kOk);
}

TEST_CASE("downlink packets ride on acks, one per ack, and survive a lost ack") {
  SimVehicleLink veh;
  veh.open(vehicle_cfg());
  SimLink link;
  link.open(station_cfg(veh.port()));
  const CrtpPacket reply = packet(0xF0, {0xAA, 0xBB, 0xCC});
  VehicleThread vt(veh, [&](const VehicleRx& rx, SimVehicleLink& v) {
    if (crtp::header_port(rx.packet.header) == 15 && crtp::header_channel(rx.packet.header) == 0)
      (void)v.queue_downlink(reply);  // answered with the next ack, as on the real radio
  });
  LinkResult r;
  REQUIRE(link.send(packet(0xFC, {0xAA, 0xBB, 0xCC}), r, 0) == Status::kOk);
  CHECK(r.acked);
  CHECK_FALSE(r.has_payload);  // the queue was empty when this ack left
  REQUIRE(link.send(crtp::null_packet(), r, 0) == Status::kOk);
  CHECK(r.acked);
  REQUIRE(r.has_payload);
  CHECK(same(r.payload, reply));
  REQUIRE(link.send(crtp::null_packet(), r, 0) == Status::kOk);
  CHECK_FALSE(r.has_payload);

  // A lost ack keeps its downlink packet queued for the next one.
  REQUIRE(link.send(packet(0xFC, {1}), r, 0) == Status::kOk);
  link.open(station_cfg(veh.port(), 50 * kNsPerMs, 1));  // a short budget for the lost send
  veh.set_ack_loss(1.0);
  REQUIRE(link.send(crtp::null_packet(), r, 0) == Status::kOk);
  CHECK_FALSE(r.acked);
  CHECK(r.retries == 1);
  wait_datagrams(veh, 6);
  veh.set_ack_loss(0.0);
  REQUIRE(link.send(crtp::null_packet(), r, 0) == Status::kOk);
  CHECK(r.acked);
  REQUIRE(r.has_payload);
  CHECK(same(r.payload, reply));
  vt.stop();
  CHECK(veh.counters().downlink_sent == 2);
  CHECK(veh.counters().polls == 5);  // 2 + 2 attempts of the lost one + 1
  CHECK(vt.count() == 2);            // polls are not delivered

  SimVehicleLinkConfig small = vehicle_cfg();
  small.downlink_queue = 2;
  SimVehicleLink q;
  q.open(small);
  CHECK(q.queue_downlink(reply) == Status::kOk);
  CHECK(q.queue_downlink(reply) == Status::kOk);
  CHECK(q.queue_downlink(reply) == Status::kUnavailable);
  CHECK(q.counters().downlink_full == 1);
  CrtpPacket big = reply;
  big.size = kCrtpMaxPayload + 1;
  CHECK(q.queue_downlink(big) == Status::kInvalidArgument);
}

TEST_CASE("lost acks: the vehicle sees the resends, flagged as duplicates") {
  SimVehicleLinkConfig vc = vehicle_cfg();
  vc.ack_loss = 1.0;
  SimVehicleLink veh;
  veh.open(vc);
  SimLink link;
  link.open(station_cfg(veh.port(), 20 * kNsPerMs, 2));
  VehicleThread vt(veh);
  LinkResult r;
  const CrtpPacket p = crtp::stop_setpoint();
  REQUIRE(link.send(p, r, 0) == Status::kOk);
  CHECK_FALSE(r.acked);
  CHECK(r.retries == 2);
  wait_datagrams(veh, 3);
  veh.set_ack_loss(0.0);
  REQUIRE(link.send(p, r, 0) == Status::kOk);  // same bytes, next sequence number
  CHECK(r.acked);
  vt.stop();
  REQUIRE(vt.count() == 4);
  CHECK_FALSE(vt.got()[0].duplicate);
  CHECK(vt.got()[1].duplicate);
  CHECK(vt.got()[2].duplicate);
  CHECK_FALSE(vt.got()[3].duplicate);
  for (std::size_t i = 0; i < 4; ++i) CHECK(same(vt.got()[i].packet, packet(0x70, {0x00})));
  CHECK(link.stats().lost == 1);
  CHECK(link.stats().ack_rate == 0.5);
}

TEST_CASE("injected loss shows up as retries, losses and a lower ack rate, accounted exactly") {
  SimVehicleLinkConfig vc = vehicle_cfg();
  vc.uplink_loss = 0.3;
  vc.ack_loss = 0.1;
  vc.seed = 42;
  SimVehicleLink veh;
  veh.open(vc);
  SimLinkConfig sc = station_cfg(veh.port(), 30 * kNsPerMs, 1);
  sc.window = 1000;  // holds every send and attempt: the windowed rates are whole-run rates
  SimLink link;
  link.open(sc);
  VehicleThread vt(veh);
  constexpr int kSends = 100;
  int acked = 0;
  for (int i = 0; i < kSends; ++i) {
    LinkResult r;
    REQUIRE(link.send(packet(0x7C, {0x00}), r, 0) == Status::kOk);
    CHECK(r.retries <= 1);
    CHECK((r.acked || r.retries == 1));  // given up only after the resend
    acked += r.acked ? 1 : 0;
  }
  vt.stop();
  link.drain();  // late acks, if any, are in the socket now
  const LinkStats st = link.stats();
  const SimLinkCounters& sl = link.counters();
  const SimVehicleCounters vh = veh.counters();
  CHECK(st.sent == kSends);
  CHECK(st.acked == static_cast<std::uint64_t>(acked));
  CHECK(st.acked + st.lost == kSends);
  CHECK(sl.attempts == kSends + st.retries);
  CHECK(vh.datagrams == sl.attempts);
  // A failed attempt is a resend or the last try of a lost send; each is a drop at the vehicle
  // or an ack that missed its window (stale).
  CHECK(st.retries + st.lost == vh.dropped_uplink + vh.dropped_acks + sl.stale_acks);
  CHECK(vh.acks_sent == st.acked + sl.stale_acks);
  CHECK(vh.delivered == vh.datagrams - vh.dropped_uplink);
  // With 37 % of attempts failing (0.3 + 0.7 x 0.1) and one resend, ~14 % of sends are lost.
  CHECK(st.retries > 0);
  CHECK(st.lost > 0);
  CHECK(st.ack_rate == static_cast<double>(st.acked) / kSends);
  CHECK(st.ack_rate < 1.0);
  const double failed = static_cast<double>(st.retries + st.lost);
  CHECK(st.rssi_dbm == doctest::Approx(-40.0 - 60.0 * failed / sl.attempts).epsilon(1e-12));
  CHECK(st.rssi_dbm < -40.0);
}

TEST_CASE("link down: every send lost after its full retry budget; ack rate 0; recovery") {
  SimVehicleLink veh;
  veh.open(vehicle_cfg());
  constexpr TimeNs kTimeout = 20 * kNsPerMs;
  SimLinkConfig sc = station_cfg(veh.port(), kTimeout, 2);
  sc.window = 10;
  SimLink link;
  link.open(sc);
  VehicleThread vt(veh);
  veh.set_link_down(true);
  for (int i = 0; i < 10; ++i) {
    LinkResult r;
    const auto t0 = std::chrono::steady_clock::now();
    REQUIRE(link.send(crtp::stop_setpoint(), r, 0) == Status::kOk);
    const auto waited = std::chrono::steady_clock::now() - t0;
    CHECK_FALSE(r.acked);
    CHECK(r.retries == 2);
    // Bounded below by the budget it must spend (3 attempts x 20 ms); returns when it is spent.
    CHECK(std::chrono::duration_cast<std::chrono::nanoseconds>(waited).count() >= 3 * kTimeout);
  }
  LinkStats st = link.stats();
  CHECK(st.lost == 10);
  CHECK(st.acked == 0);
  CHECK(st.ack_rate == 0.0);
  CHECK(st.rssi_dbm == -100.0);
  CHECK(st.last_ack_ns == 0);
  CHECK(link.counters().max_send_ns >= 3 * kTimeout);

  wait_datagrams(veh, 30);
  veh.set_link_down(false);
  for (int i = 0; i < 5; ++i) {
    LinkResult r;
    REQUIRE(link.send(crtp::stop_setpoint(), r, 0) == Status::kOk);
    CHECK(r.acked);
  }
  st = link.stats();
  CHECK(st.ack_rate == 0.5);    // 5 of the last 10 sends
  CHECK(st.rssi_dbm == -70.0);  // 5 of the last 10 attempts failed
  for (int i = 0; i < 5; ++i) {
    LinkResult r;
    REQUIRE(link.send(crtp::stop_setpoint(), r, 0) == Status::kOk);
  }
  CHECK(link.stats().ack_rate == 1.0);
  CHECK(link.stats().rssi_dbm == -40.0);
  vt.stop();
  CHECK(veh.counters().dropped_link_down == 30);
  CHECK(vt.count() == 10);
}

TEST_CASE("no vehicle listening: attempts are refused, the send is lost, not an I/O error") {
  std::uint16_t port;
  {
    SimVehicleLink gone;
    gone.open(vehicle_cfg());
    port = gone.port();
  }
  SimLink link;
  link.open(station_cfg(port, 200 * kNsPerMs, 2));
  LinkResult r;
  REQUIRE(link.send(crtp::stop_setpoint(), r, 0) == Status::kOk);
  CHECK_FALSE(r.acked);
  CHECK(link.counters().refused >= 1);
  CHECK(link.stats().lost == 1);

  SimLink closed;
  CHECK(closed.send(crtp::stop_setpoint(), r, 0) == Status::kIoError);
  CrtpPacket big = crtp::stop_setpoint();
  big.size = kCrtpMaxPayload + 1;
  CHECK(link.send(big, r, 0) == Status::kInvalidArgument);
}

TEST_CASE("a cflib-style UDP client: its datagrams are CRTP packets, its 0xFF probe gets 0xFF") {
  SimVehicleLink veh;
  veh.open(vehicle_cfg());
  VehicleThread vt(veh);
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(veh.port());
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  timeval tv{2, 0};  // only so that a broken vehicle fails the test instead of hanging it
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  const std::uint8_t probe = 0xFF;
  REQUIRE(::send(fd, &probe, 1, 0) == 1);
  std::uint8_t buf[64];
  CHECK(recv(fd, buf, sizeof buf, 0) == 1);
  CHECK(buf[0] == 0xFF);
  // The note's RPYT frame as cflib sends it (link bits 11): delivered, acked with a null byte.
  const std::uint8_t frame[] = {0x3C, 0x00, 0x00, 0x20, 0x41, 0x00, 0x00, 0xA0,
                                0xC0, 0x00, 0x00, 0x00, 0x00, 0x30, 0x75};
  REQUIRE(::send(fd, frame, sizeof frame, 0) == static_cast<ssize_t>(sizeof frame));
  CHECK(recv(fd, buf, sizeof buf, 0) == 1);
  CHECK(buf[0] == 0xFF);
  ::close(fd);
  vt.stop();
  REQUIRE(vt.count() == 1);
  CrtpPacket want = crtp::pack_rpyt({10.0f, -5.0f, 0.0f, 30000});
  want.header = 0x30;
  CHECK(same(vt.got()[0].packet, want));
  CHECK(veh.counters().polls == 1);
}

TEST_CASE("the wire: sequence numbers in the link bits, kept on resends; stale and bad acks") {
  // A scripted vehicle on a raw socket, so that the station's side of the format is checked
  // against bytes written here rather than against SimVehicleLink.
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  socklen_t len = sizeof a;
  REQUIRE(getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0);
  timeval tv{5, 0};  // only so that a broken station fails the test instead of hanging it
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);

  std::vector<std::vector<std::uint8_t>> seen;
  std::thread script([&] {
    std::uint8_t buf[64];
    sockaddr_in from{};
    auto next = [&] {
      socklen_t fl = sizeof from;
      const ssize_t n = recvfrom(fd, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&from), &fl);
      seen.emplace_back(buf, buf + (n > 0 ? n : 0));
      return n > 0 ? static_cast<std::uint8_t>((buf[0] >> 2) & 3) : std::uint8_t{0};
    };
    auto reply = [&](std::vector<std::uint8_t> b) {
      sendto(fd, b.data(), b.size(), 0, reinterpret_cast<sockaddr*>(&from), sizeof from);
    };
    // Send 1: a non-ack, an oversize datagram, an ack of another sequence number, then the ack
    // with a downlink packet.
    std::uint8_t q = next();
    reply({0x3C, 0x00});
    reply(std::vector<std::uint8_t>(33, 0xF3));
    reply({static_cast<std::uint8_t>(0xF3 | (((q + 1) & 3) << 2))});
    reply({static_cast<std::uint8_t>(0xF3 | (q << 2)), 0x51, 0x07, 0x08});
    // Send 2: the first try goes unanswered; the resend is acked (empty, with a null downlink).
    next();
    q = next();
    reply({static_cast<std::uint8_t>(0xF3 | (q << 2)), 0xF3});
    // Sends 3..5: plain acks.
    for (int i = 0; i < 3; ++i) {
      q = next();
      reply({static_cast<std::uint8_t>(0xF3 | (q << 2))});
    }
  });
  SimLink link;
  link.open(station_cfg(ntohs(a.sin_port), kNsPerS, 3));  // send 2's first try waits it out
  LinkResult r;
  REQUIRE(link.send(packet(0x3C, {1, 2}), r, 0) == Status::kOk);
  CHECK(r.acked);
  CHECK(r.retries == 0);
  REQUIRE(r.has_payload);
  CHECK(same(r.payload, packet(0x51, {0x07, 0x08})));
  REQUIRE(link.send(packet(0x7C, {0}), r, 0) == Status::kOk);
  CHECK(r.acked);
  CHECK(r.retries == 1);
  CHECK_FALSE(r.has_payload);  // a null downlink is no payload (§2.2)
  for (int i = 0; i < 3; ++i) {
    REQUIRE(link.send(packet(0x6C, {9}), r, 0) == Status::kOk);
    CHECK(r.acked);
  }
  script.join();
  ::close(fd);
  CHECK(link.counters().malformed_acks == 2);
  CHECK(link.counters().stale_acks == 1);
  // Sequence 1, 2 (twice: the resend keeps it), 3, 0, 1 in bits 3..2; the rest as given.
  REQUIRE(seen.size() == 6);
  const std::vector<std::vector<std::uint8_t>> want = {{0x34, 1, 2}, {0x78, 0}, {0x78, 0},
                                                       {0x6C, 9},    {0x60, 9}, {0x64, 9}};
  for (std::size_t i = 0; i < want.size(); ++i) CHECK(seen[i] == want[i]);
}

TEST_CASE("after open(), sending and receiving allocate nothing") {
  SimVehicleLink veh;
  veh.open(vehicle_cfg());
  SimLink link;
  link.open(station_cfg(veh.port()));
  VehicleThread vt(veh, [](const VehicleRx&, SimVehicleLink& v) {
    (void)v.queue_downlink(crtp::null_packet());
  });
  LinkResult r;
  for (int i = 0; i < 5; ++i) REQUIRE(link.send(crtp::stop_setpoint(), r, 0) == Status::kOk);
  constexpr int kN = 200;
  bool ok[kN];
  const long before = test::allocations();
  for (int i = 0; i < kN; ++i) {
    const CrtpPacket p = i % 3 ? crtp::stop_setpoint() : crtp::null_packet();
    ok[i] = link.send(p, r, i) == Status::kOk && r.acked;
    (void)link.stats();
  }
  const long after = test::allocations();
  vt.stop();
  CHECK(after == before);
  int acked = 0;
  for (bool b : ok) acked += b ? 1 : 0;
  CHECK(acked == kN);
}

}  // namespace
}  // namespace pi2rh
