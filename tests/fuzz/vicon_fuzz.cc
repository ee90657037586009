// libFuzzer target: the Vicon datagram parser and the frame sequencer fed a stream of datagrams.
//
// Input: byte 0 picks the tracked name and the sequencer config; then chunks, each a uint16 LE
// length (taken mod 1100, so oversized lengths occur) and that many bytes (fewer at the end).
// Every chunk is parsed; well-formed ones go to the sequencer, as in the receiver. Besides
// ASan/UBSan, the invariants below abort on violation: what the parser hands out is bounded,
// finite and in range; a re-encoded datagram parses back to the same objects; the sequencer's
// verdicts follow its documented rules and its counters match them.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <string_view>

#include "drivers/frame_sequencer.h"
#include "drivers/vicon_codec.h"

namespace {

using pi2rh::FrameSequencer;
using pi2rh::FrameSequencerConfig;
using namespace pi2rh::vicon;

void check(bool ok) {
  if (!ok) __builtin_trap();
}

// R = Rz(yaw) Ry(pitch) Rx(roll), written out (independent of the codec's matrix code).
void zyx_matrix(const double a[3], double r[3][3]) {
  const double cr = std::cos(a[0]), sr = std::sin(a[0]);
  const double cp = std::cos(a[1]), sp = std::sin(a[1]);
  const double cy = std::cos(a[2]), sy = std::sin(a[2]);
  const double m[3][3] = {{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr},
                          {sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr},
                          {-sp, cp * sr, cp * cr}};
  std::memcpy(r, m, sizeof(m));
}

void check_parsed(const std::uint8_t* data, std::size_t size, ParseStatus s,
                  const ViconDatagram& d) {
  if (size > kMaxDatagramBytes) check(s == ParseStatus::kOversized);
  if (size < kHeaderBytes) check(s == ParseStatus::kTruncated);
  if (s != ParseStatus::kOk) {
    check(d.object_count == 0);
    return;
  }
  std::uint32_t frame = 0;
  std::memcpy(&frame, data, 4);  // x86: LE
  check(d.frame_number == frame);
  check(d.items_in_block == data[4]);
  check(d.object_count >= 0 && d.object_count <= kMaxObjects);
  check(d.object_count + d.skipped_items <= d.items_in_block);
  for (int i = 0; i < d.object_count; ++i) {
    const ViconObject& o = d.objects[i];
    check(o.name_length >= 1 && o.name_length <= kNameBytes && o.name[o.name_length] == '\0');
    check(std::strlen(o.name) == o.name_length);
    check(d.find(o.name_view()) == &o);  // names are unique
    for (int j = 0; j < 3; ++j) {
      check(std::isfinite(o.position_m[j]) && std::abs(o.position_m[j]) <= 1000.0);
      check(std::isfinite(o.attitude_rad[j]));
    }
    check(std::abs(o.attitude_rad[0]) <= std::numbers::pi);
    check(std::abs(o.attitude_rad[1]) <= std::numbers::pi / 2);
    check(std::abs(o.attitude_rad[2]) <= std::numbers::pi);
  }
}

// Encode the parsed objects again (into a 1024 block: 13 fit) and parse: the same objects.
void check_round_trip(const ViconDatagram& d) {
  ViconObjectPose poses[kMaxObjects];
  for (int i = 0; i < d.object_count; ++i) {
    poses[i].name = d.objects[i].name_view();
    std::memcpy(poses[i].position_m, d.objects[i].position_m, sizeof(poses[i].position_m));
    std::memcpy(poses[i].attitude_rad, d.objects[i].attitude_rad, sizeof(poses[i].attitude_rad));
  }
  static std::uint8_t buffer[kMaxDatagramBytes];
  check(encode_datagram(d.frame_number, {poses, static_cast<std::size_t>(d.object_count)}, 1024,
                        buffer) == pi2rh::Status::kOk);
  static ViconDatagram back;
  check(parse_datagram(buffer, back) == ParseStatus::kOk);
  check(back.frame_number == d.frame_number && back.object_count == d.object_count);
  for (int i = 0; i < d.object_count; ++i) {
    const ViconObject& a = d.objects[i];
    const ViconObject& b = back.objects[i];
    check(a.name_view() == b.name_view());
    for (int j = 0; j < 3; ++j) {
      // m -> mm -> m: two roundings, relative error a few ulp.
      check(std::abs(a.position_m[j] - b.position_m[j]) <=
            1e-15 * (1.0 + std::abs(a.position_m[j])));
    }
    double ra[3][3], rb[3][3];
    zyx_matrix(a.attitude_rad, ra);
    zyx_matrix(b.attitude_rad, rb);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) check(std::abs(ra[r][c] - rb[r][c]) <= 1e-12);
    }
  }
}

constexpr std::string_view kNames[4] = {"cf1", "cf2", "wand", "abcdefghijklmnopqrstuvwx"};
constexpr std::uint32_t kWindows[4] = {1, 3, 100, 1000};
constexpr std::uint32_t kMaxGaps[4] = {1001, 5000, 1u << 24, 1u << 30};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::uint8_t mode = data[0];
  const std::string_view tracked = kNames[mode & 3];
  FrameSequencerConfig config;
  config.reorder_window_frames = kWindows[(mode >> 2) & 3];
  config.max_gap_frames = kMaxGaps[(mode >> 4) & 3];
  check(config.validate().empty());
  FrameSequencer seq(config);
  pi2rh::FrameSequencerCounters tally;
  static ViconDatagram d;

  std::size_t at = 1;
  while (at + 2 <= size) {
    std::size_t len = (data[at] | (data[at + 1] << 8)) % 1100;
    at += 2;
    len = len < size - at ? len : size - at;
    const std::uint8_t* chunk = data + at;
    at += len;

    const ParseStatus s = parse_datagram({chunk, len}, d);
    check_parsed(chunk, len, s, d);
    if (s != ParseStatus::kOk) continue;
    check_round_trip(d);

    const bool present = d.find(tracked) != nullptr;
    const bool had_last = seq.has_last();
    const std::uint32_t last = seq.last_frame();
    const auto dist = static_cast<std::int32_t>(d.frame_number - last);
    const FrameSequencer::Step step = seq.observe(d.frame_number, present);
    using V = FrameSequencer::Verdict;
    check(step.deliver == (step.verdict == V::kFirst || step.verdict == V::kNew ||
                           step.verdict == V::kRestart || step.verdict == V::kContinuation));
    check(!step.occluded || (step.deliver && !present));
    check(seq.has_last());
    switch (step.verdict) {
      case V::kFirst: check(!had_last); break;
      case V::kNew:
        check(had_last && dist > 0 && static_cast<std::uint32_t>(dist) <= config.max_gap_frames);
        tally.gap_frames += static_cast<std::uint32_t>(dist) - 1;
        if (d.frame_number < last) ++tally.wraps;
        break;
      case V::kRestart:
        check(had_last && (dist > static_cast<std::int64_t>(config.max_gap_frames) ||
                           dist < -static_cast<std::int64_t>(config.reorder_window_frames)));
        ++tally.restarts;
        break;
      case V::kContinuation:
        check(had_last && dist == 0 && present);
        ++tally.continuations;
        break;
      case V::kDuplicate:
        check(had_last && dist == 0);
        ++tally.duplicate;
        break;
      case V::kOutOfOrder:
        check(had_last && dist < 0);
        ++tally.out_of_order;
        break;
    }
    if (step.deliver && step.verdict != V::kContinuation) {
      check(seq.last_frame() == d.frame_number);
      if (!present) ++tally.occluded;
    } else {
      check(seq.last_frame() == last);
    }
    const pi2rh::FrameSequencerCounters& c = seq.counters();
    check(c.gap_frames == tally.gap_frames && c.wraps == tally.wraps &&
          c.restarts == tally.restarts && c.continuations == tally.continuations &&
          c.duplicate == tally.duplicate && c.out_of_order == tally.out_of_order &&
          c.occluded == tally.occluded);
  }
  return 0;
}
