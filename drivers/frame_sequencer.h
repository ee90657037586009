// Wrap-aware frame-number logic for one tracked body of a mocap stream. Pure: the receiver feeds
// it (frame number, was the body in the datagram) per well-formed datagram, and it says whether to
// hand out a frame and whether that frame is occluded.
//
// Rules (mocap-udp.md §2.3), with d = (int32)(frame - last accepted), i.e. modulo 2^32:
//   first datagram               accept (kFirst).
//   0 < d <= max_gap_frames      newer: accept (kNew); d - 1 frames counted as skipped; when the
//                                frame number is numerically smaller than the last, that is a
//                                wrap through 2^32 (counted), not an out-of-order frame.
//   d > max_gap_frames           a jump too large to be a gap (includes a restart that lands more
//                                than 2^31 behind): accept as a stream restart (kRestart).
//   d == 0                       the same frame again. When the body was already handed out for
//                                it, or is absent again: a duplicate, dropped. When it was handed
//                                out occluded and this datagram carries it: a continuation of a
//                                frame split across datagrams (§1.3, UNCONFIRMED for Tracker),
//                                handed out (kContinuation).
//   -reorder_window <= d < 0     older: out of order, dropped.
//   d < -reorder_window          older than any reordering explains: either a stale straggler or
//                                Tracker restarting its counter (§2.3). Dropped and remembered as
//                                a restart candidate; the next datagram 1..reorder_window frames
//                                after the candidate confirms the restart (kRestart). A straggler
//                                is thus never handed out, and a real restart costs one frame.
// A body missing from an accepted frame is handed out with occluded = true (and counted).
//
// Real-time: observe() is noexcept, O(1), allocation-free. Not thread-safe: one owner.
#pragma once

#include <cstdint>
#include <string>

namespace pi2rh {

struct FrameSequencerConfig {
  // Largest backward step still taken for UDP reordering rather than a counter restart. 100
  // frames: 1 s at 100 Hz, 50 ms at 2 kHz (Tracker's top rate, §2.1); a LAN reorders by a few.
  std::uint32_t reorder_window_frames = 100;
  // Largest forward step taken for a gap (lost datagrams) rather than a restart: 2^24 frames,
  // 46 h at 100 Hz, 2.3 h at 2 kHz. Both are accepted; only the counters differ.
  std::uint32_t max_gap_frames = 1u << 24;

  std::string validate() const;  // empty when valid
};

struct FrameSequencerCounters {
  std::uint64_t duplicate = 0;      // d == 0, dropped
  std::uint64_t out_of_order = 0;   // d < 0, dropped (restart candidates included)
  std::uint64_t gap_frames = 0;     // frame numbers skipped between consecutive accepted frames
  std::uint64_t wraps = 0;          // accepted steps through 2^32
  std::uint64_t restarts = 0;       // jumps accepted as a counter restart
  std::uint64_t occluded = 0;       // frames handed out with the body missing
  std::uint64_t continuations = 0;  // occluded frames completed by a later datagram
};

class FrameSequencer {
 public:
  enum class Verdict : std::uint8_t {
    kFirst,
    kNew,
    kRestart,
    kContinuation,
    kDuplicate,
    kOutOfOrder,
  };
  struct Step {
    Verdict verdict;
    bool deliver;   // hand out a frame for this datagram
    bool occluded;  // that frame has the body missing (only with deliver)
  };

  explicit FrameSequencer(const FrameSequencerConfig& config = {}) noexcept;

  // Forgets the last frame and the restart candidate; counters to zero.
  void reset() noexcept;
  Step observe(std::uint32_t frame_number, bool body_present) noexcept;

  const FrameSequencerCounters& counters() const noexcept { return counters_; }
  bool has_last() const noexcept { return has_last_; }
  std::uint32_t last_frame() const noexcept { return last_; }

 private:
  Step accept(std::uint32_t frame_number, bool body_present, Verdict verdict) noexcept;

  FrameSequencerConfig config_;
  FrameSequencerCounters counters_;
  bool has_last_ = false;
  std::uint32_t last_ = 0;
  bool last_delivered_present_ = false;  // the body was handed out (not occluded) for last_
  bool has_candidate_ = false;
  std::uint32_t candidate_ = 0;
};

}  // namespace pi2rh
