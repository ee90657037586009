// ViconReceiver and ViconSender over real loopback UDP sockets. Loopback neither drops nor
// reorders a handful of datagrams, so every counter below is exact; timeouts are generous and
// nothing asserts how long anything took.
#include "drivers/vicon_receiver.h"

#include <time.h>

#include <bit>
#include <chrono>
#include <cstring>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <doctest/doctest.h>

#include "drivers/vicon_sender.h"
#include "tests/common/alloc_counter.h"

namespace pi2rh {
namespace {

static_assert(std::endian::native == std::endian::little, "the byte builders assume LE");

using Bytes = std::vector<std::uint8_t>;
constexpr TimeNs kWait = 2 * kNsPerS;           // long enough never to matter on loopback
constexpr TimeNs kNothingMore = 50 * kNsPerMs;  // "nothing else is queued" probes

TimeNs now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

// A datagram built by hand at the offsets of mocap-udp.md §1.2 (item k at 5 + 75k).
struct RawObject {
  const char* name;
  double trans_mm[3];
  double rot_rad[3];
};
Bytes raw_datagram(std::uint32_t frame, const std::vector<RawObject>& objects,
                   std::size_t size = 256) {
  Bytes b(size, 0);
  std::memcpy(&b[0], &frame, 4);
  b[4] = static_cast<std::uint8_t>(objects.size());
  for (std::size_t k = 0; k < objects.size(); ++k) {
    const std::size_t s = 75 * k;
    b[5 + s] = 0;
    const std::uint16_t size72 = 72;
    std::memcpy(&b[6 + s], &size72, 2);
    std::memcpy(&b[8 + s], objects[k].name, std::strlen(objects[k].name));
    std::memcpy(&b[32 + s], objects[k].trans_mm, 24);
    std::memcpy(&b[56 + s], objects[k].rot_rad, 24);
  }
  return b;
}

// The Tracker (sender, fixed source port), the station (receiver accepting only that port) and a
// foreign sender on another port of the same address.
struct Rig {
  ViconSender tracker;
  ViconSender foreign;
  ViconReceiver rx;
  ViconReceiverConfig config;

  explicit Rig(double latency_ms = 6.0, double clock_rate_hz = 0.0) {
    ViconSenderConfig sc;
    sc.destination_port = 9;  // placeholder until the receiver's port is known
    tracker.open(sc);
    const std::uint16_t tracker_port = tracker.bound_port();
    config.bind_address = "127.0.0.1";
    config.port = 0;
    config.source_address = "127.0.0.1";
    config.source_port = tracker_port;
    config.object_name = "cf1";
    config.latency_ms = latency_ms;
    config.clock.rate_hz = clock_rate_hz;
    rx.open(config);
    // Rebind the Tracker's (just freed) port, now aimed at the receiver.
    sc.destination_port = rx.bound_port();
    sc.source_port = tracker_port;
    sc.block_bytes = 256;
    tracker.open(sc);
    sc.source_port = 0;
    foreign.open(sc);
    REQUIRE(foreign.bound_port() != tracker_port);
  }

  void send(std::uint32_t frame, const std::vector<RawObject>& objects) {
    REQUIRE(tracker.send_raw(raw_datagram(frame, objects)) == Status::kOk);
  }
  // The frame numbers handed out until nothing more arrives.
  std::vector<std::uint32_t> drain() {
    std::vector<std::uint32_t> got;
    MocapFrame f;
    while (rx.receive(f, kNothingMore) == Status::kOk) got.push_back(f.frame_number);
    return got;
  }
};

const RawObject kCf1{"cf1", {1000.0, -2000.0, 500.0}, {0, 0, 0.5}};
const RawObject kCf2{"cf2", {1.0, 2.0, 3.0}, {0, 0, 0}};
const RawObject kWand{"wand", {-1.0, -2.0, -3.0}, {0.1, 0.2, 0.3}};

}  // namespace

TEST_CASE("good frames arrive with the right values and stamps") {
  Rig rig(6.0);
  const TimeNs before = now_ns();
  rig.send(100, {kWand, kCf1});
  rig.send(101, {kCf1, kCf2});
  MocapFrame f;
  REQUIRE(rig.rx.receive(f, kWait) == Status::kOk);
  const TimeNs after = now_ns();
  CHECK(f.frame_number == 100);
  CHECK_FALSE(f.occluded);
  CHECK(f.position_m[0] == doctest::Approx(1.0).epsilon(1e-15));
  CHECK(f.position_m[1] == doctest::Approx(-2.0).epsilon(1e-15));
  CHECK(f.position_m[2] == doctest::Approx(0.5).epsilon(1e-15));
  CHECK(f.attitude_rad[0] == 0.0);  // pure RotZ is pure yaw
  CHECK(f.attitude_rad[1] == 0.0);
  CHECK(f.attitude_rad[2] == doctest::Approx(0.5).epsilon(1e-15));
  // The kernel stamped it between our send and our read. Slack: the realtime-monotonic offset is
  // paired to ~100 ns; 1 ms is far above that and far below a wrong-clock error (decades).
  CHECK(f.arrival_ns >= before - kNsPerMs);
  CHECK(f.arrival_ns <= after);
  CHECK(f.measured_ns == f.arrival_ns - 6 * kNsPerMs);
  REQUIRE(rig.rx.receive(f, kWait) == Status::kOk);
  CHECK(f.frame_number == 101);
  CHECK(f.position_m[2] == doctest::Approx(0.5).epsilon(1e-15));
  CHECK(rig.rx.receive(f, kNothingMore) == Status::kTimeout);
  const MocapRxStats s = rig.rx.stats();
  CHECK(s.datagrams == 2);
  CHECK(s.frames == 2);
  CHECK(s.clock_fallbacks == 0);  // both stamps came from the kernel
  CHECK(s.gap_frames == 0);
}

TEST_CASE("with the stream's rate configured, a late frame is stamped by its frame number") {
  // Frames 0 and 1 leave back to back, frame 2 after 40 ms. At 100 Hz frame 2 was captured one
  // period after frame 1, and frame 1 (the earliest relative to the frame clock) sets the base, so
  // measured(2) - measured(1) is 10 ms however long the sleep; stamped at arrival it would be
  // >= 40 ms.
  for (const double rate : {100.0, 0.0}) {
    CAPTURE(rate);
    Rig rig(6.0, rate);
    rig.send(500, {kCf1});
    rig.send(501, {kCf1});
    std::this_thread::sleep_for(std::chrono::milliseconds(40));
    rig.send(502, {kCf1});
    MocapFrame f[3];
    for (MocapFrame& x : f) REQUIRE(rig.rx.receive(x, kWait) == Status::kOk);
    CHECK(f[2].frame_number == 502);
    if (rate > 0.0) {
      CHECK(f[0].measured_ns == f[0].arrival_ns - 6 * kNsPerMs);  // the first anchors
      CHECK(f[1].measured_ns == f[1].arrival_ns - 6 * kNsPerMs);  // earlier than the clock said
      // One period, plus the base's drift allowance over it (1000 ppm of 10 ms).
      CHECK(f[2].measured_ns - f[1].measured_ns == 10 * kNsPerMs + 10'000);
      CHECK(f[2].arrival_ns - f[2].measured_ns >= 6 * kNsPerMs + 30 * kNsPerMs);
      const MocapRxStats s = rig.rx.stats();
      CHECK(s.clock_reanchors == 0);
      CHECK(s.clock_max_delay_ns == f[2].arrival_ns - f[2].measured_ns - 6 * kNsPerMs);
    } else {
      for (const MocapFrame& x : f) CHECK(x.measured_ns == x.arrival_ns - 6 * kNsPerMs);
      CHECK(f[2].measured_ns - f[1].measured_ns >= 40 * kNsPerMs);
    }
  }
}

TEST_CASE("the encoder's datagrams through the sender carry the pose (our convention)") {
  Rig rig;
  vicon::ViconObjectPose p[2];
  p[0].name = "wand";
  p[1].name = "cf1";
  const double pos[3] = {0.25, -1.5, 0.75};
  const double att[3] = {0.1, -0.2, 2.5};
  for (int i = 0; i < 3; ++i) {
    p[1].position_m[i] = pos[i];
    p[1].attitude_rad[i] = att[i];
  }
  REQUIRE(rig.tracker.send(7, p) == Status::kOk);
  MocapFrame f;
  REQUIRE(rig.rx.receive(f, kWait) == Status::kOk);
  CHECK(f.frame_number == 7);
  for (int i = 0; i < 3; ++i) {
    CHECK(f.position_m[i] == doctest::Approx(pos[i]).epsilon(1e-14));
    CHECK(f.attitude_rad[i] == doctest::Approx(att[i]).epsilon(1e-12));
  }
  CHECK(rig.tracker.sent() == 1);
  p[1].name = "";
  CHECK(rig.tracker.send(8, p) == Status::kInvalidArgument);  // encoder refusal, nothing sent
  CHECK(rig.tracker.sent() == 1);
}

TEST_CASE("malformed and foreign datagrams are counted and dropped; good frames keep flowing") {
  Rig rig;
  ViconSender other_address;  // same port range, another loopback address (127/8 is loopback)
  ViconSenderConfig oc;
  oc.destination_port = rig.rx.bound_port();
  oc.source_address = "127.0.0.2";
  oc.block_bytes = 256;
  other_address.open(oc);

  rig.send(1, {kCf1});
  REQUIRE(rig.tracker.send_raw(Bytes{1, 0, 0, 0}) == Status::kOk);  // truncated: 4 bytes
  rig.send(2, {kCf1});
  REQUIRE(rig.tracker.send_raw(raw_datagram(50, {kCf1}, 1500)) == Status::kOk);  // oversized
  REQUIRE(rig.tracker.send_raw(raw_datagram(51, {kCf1}, 3000)) == Status::kOk);  // > 2 KiB buffer
  const double nan = std::numeric_limits<double>::quiet_NaN();
  REQUIRE(rig.tracker.send_raw(raw_datagram(52, {{"cf1", {1, nan, 3}, {0, 0, 0}}})) ==
          Status::kOk);  // garbage
  std::mt19937 gen(12345);
  Bytes noise(200);
  for (auto& byte : noise) byte = static_cast<std::uint8_t>(gen());
  noise[4] = 200;  // 200 items need >= 600 bytes: truncated whatever the other bytes are
  REQUIRE(rig.tracker.send_raw(noise) == Status::kOk);
  REQUIRE(rig.foreign.send_raw(raw_datagram(53, {kCf1})) == Status::kOk);    // wrong port
  REQUIRE(other_address.send_raw(raw_datagram(54, {kCf1})) == Status::kOk);  // wrong address
  // A non-object item (ItemID 1) next to the tracked object: skipped, the frame still good.
  Bytes with_other = raw_datagram(3, {kWand, kCf1});
  with_other[5] = 1;
  REQUIRE(rig.tracker.send_raw(with_other) == Status::kOk);

  CHECK(rig.drain() == std::vector<std::uint32_t>{1, 2, 3});
  const MocapRxStats s = rig.rx.stats();
  CHECK(s.datagrams == 10);
  CHECK(s.frames == 3);
  CHECK(s.truncated == 2);
  CHECK(s.oversized == 2);
  CHECK(s.garbage == 1);
  CHECK(s.foreign_source == 2);
  CHECK(s.skipped_items == 1);
  CHECK(s.gap_frames == 0);  // 50..54 never reached the sequencer
  CHECK(s.out_of_order == 0);
}

TEST_CASE("duplicate, out-of-order, gap and occlusion over the socket") {
  Rig rig;
  rig.send(10, {kCf1});
  rig.send(10, {kCf1});         // duplicate
  rig.send(9, {kCf1});          // out of order
  rig.send(13, {kCf1});         // gap: 11, 12
  rig.send(12, {kCf1});         // out of order
  rig.send(14, {kCf2, kWand});  // cf1 missing: occluded
  rig.send(15, {kCf1});
  CHECK(rig.drain() == std::vector<std::uint32_t>{10, 13, 14, 15});
  const MocapRxStats s = rig.rx.stats();
  CHECK(s.duplicate == 1);
  CHECK(s.out_of_order == 2);
  CHECK(s.gap_frames == 2);
  CHECK(s.occluded == 1);
  CHECK(s.frames == 4);
  CHECK(s.wraps == 0);
  CHECK(s.restarts == 0);

  rig.send(16, {kWand});
  MocapFrame f;
  REQUIRE(rig.rx.receive(f, kWait) == Status::kOk);
  CHECK(f.frame_number == 16);
  CHECK(f.occluded);
  CHECK(f.position_m[0] == 0.0);  // invalid pose fields are zero, never a stale pose
}

TEST_CASE("a wrap through 2^32 and a restart over the socket") {
  Rig rig;
  rig.send(0xFFFFFFFEu, {kCf1});
  rig.send(0xFFFFFFFFu, {kCf1});
  rig.send(0, {kCf1});            // wrap
  rig.send(0xFFFFFFFFu, {kCf1});  // from before the wrap: out of order
  rig.send(1, {kCf1});
  rig.send(0x10000000u, {kCf1});  // 2^28 ahead, beyond max_gap 2^24: a restart
  rig.send(0x10000001u, {kCf1});
  CHECK(rig.drain() ==
        std::vector<std::uint32_t>{0xFFFFFFFEu, 0xFFFFFFFFu, 0, 1, 0x10000000u, 0x10000001u});
  const MocapRxStats s = rig.rx.stats();
  CHECK(s.wraps == 1);
  CHECK(s.out_of_order == 1);
  CHECK(s.restarts == 1);
  CHECK(s.gap_frames == 0);
}

TEST_CASE("receive times out with nothing queued, and a zero timeout only looks") {
  Rig rig;
  MocapFrame f;
  CHECK(rig.rx.receive(f, kNothingMore) == Status::kTimeout);
  CHECK(rig.rx.receive(f, 0) == Status::kTimeout);
  CHECK(rig.rx.receive(f, -5) == Status::kTimeout);
  ViconReceiver closed;
  CHECK(closed.receive(f, 0) == Status::kIoError);

  // A zero timeout still works through a few bad datagrams to the good one behind them.
  for (int i = 0; i < 5; ++i) REQUIRE(rig.tracker.send_raw(Bytes{1, 2, 3}) == Status::kOk);
  rig.send(1, {kCf1});
  // Loopback queues a datagram within sendto() in practice; the pause only makes that certain.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  REQUIRE(rig.rx.receive(f, 0) == Status::kOk);
  CHECK(f.frame_number == 1);
  CHECK(rig.rx.stats().truncated == 5);
}

TEST_CASE("receive and send allocate nothing") {
  Rig rig;
  MocapFrame f;
  rig.send(1, {kCf1});
  REQUIRE(rig.rx.receive(f, kWait) == Status::kOk);  // warm-up outside the count
  const Bytes good = raw_datagram(0, {kWand, kCf1});
  Bytes frame = good;
  const Bytes bad{1, 2, 3};
  const long before = test::allocations();
  int ok = 0;
  for (std::uint32_t n = 2; n < 52; ++n) {
    std::memcpy(frame.data(), &n, 4);
    if (rig.tracker.send_raw(bad) != Status::kOk) break;
    if (rig.tracker.send_raw(frame) != Status::kOk) break;
    if (rig.rx.receive(f, kWait) == Status::kOk && f.frame_number == n) ++ok;
  }
  const long allocated = test::allocations() - before;
  CHECK(ok == 50);
  CHECK(allocated == 0);
}

TEST_CASE("open: clear errors for a port in use and for bad addresses") {
  Rig rig;
  ViconReceiverConfig c = rig.config;
  c.port = rig.rx.bound_port();
  ViconReceiver second;
  const std::string port = std::to_string(c.port);
  try {
    second.open(c);
    FAIL("a second receiver on the same port must not open");
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    CHECK(what.find("port " + port + " is in use") != std::string::npos);
  }
  CHECK_FALSE(second.is_open());

  auto open_error = [](const ViconReceiverConfig& cfg) {
    ViconReceiver r;
    try {
      r.open(cfg);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  c.port = 0;
  ViconReceiverConfig bad = c;
  bad.bind_address = "1.2.3";
  CHECK(open_error(bad).find("bind_address '1.2.3' is not an IPv4 address") != std::string::npos);
  bad = c;
  bad.source_address = "tracker-pc";
  CHECK(open_error(bad).find("'tracker-pc'") != std::string::npos);
  bad = c;
  bad.source_address = "";
  CHECK(open_error(bad).find("source_address") != std::string::npos);
  bad = c;
  bad.bind_address = "192.0.2.1";  // TEST-NET-1 (RFC 5737): no local interface has it
  CHECK(open_error(bad).find("no local interface has that address") != std::string::npos);
  bad = c;
  bad.object_name = "abcdefghijklmnopqrstuvwxy";  // 25 bytes
  CHECK(open_error(bad).find("object_name") != std::string::npos);
  bad = c;
  bad.latency_ms = -1.0;
  CHECK(open_error(bad).find("latency_ms") != std::string::npos);
  CHECK(open_error(c).empty());

  ViconSender s;
  ViconSenderConfig sc;
  sc.block_bytes = 300;
  CHECK_THROWS_WITH_AS(s.open(sc), doctest::Contains("block_bytes"), std::runtime_error);
  CHECK(s.send_raw(Bytes{1}) == Status::kIoError);  // not open
}

TEST_CASE("wait_for_object names what the stream holds when the tracked object is absent") {
  Rig rig;
  for (std::uint32_t n = 1; n <= 3; ++n) rig.send(n, {kWand, kCf2});
  REQUIRE(rig.foreign.send_raw(raw_datagram(9, {kCf1})) == Status::kOk);  // not from the source
  const ViconObjectCheck miss = rig.rx.wait_for_object(200 * kNsPerMs);
  CHECK_FALSE(miss.found);
  CHECK(miss.datagrams == 3);
  CHECK(miss.seen == std::vector<std::string>{"cf2", "wand"});
  CHECK(miss.message == "object 'cf1' not in the stream; seen: cf2, wand");

  rig.send(4, {kCf2, kCf1});
  const ViconObjectCheck hit = rig.rx.wait_for_object(kWait);
  CHECK(hit.found);
  CHECK(hit.message.empty());
  CHECK(hit.seen == std::vector<std::string>{"cf1", "cf2"});
  // The frames read while checking are not handed out.
  MocapFrame f;
  CHECK(rig.rx.receive(f, kNothingMore) == Status::kTimeout);
  CHECK(rig.rx.stats().frames == 0);
}

TEST_CASE("wait_for_object with no datagram from the source says so") {
  Rig rig;
  REQUIRE(rig.foreign.send_raw(raw_datagram(9, {kCf1})) == Status::kOk);
  const ViconObjectCheck c = rig.rx.wait_for_object(100 * kNsPerMs);
  CHECK_FALSE(c.found);
  CHECK(c.datagrams == 0);
  const std::string expect = "no well-formed datagram from 127.0.0.1 on UDP port " +
                             std::to_string(rig.rx.bound_port()) +
                             " within 0.1 s (1 read since open, 1 from other senders)";
  CHECK(c.message == expect);
}

}  // namespace pi2rh
