#include "drivers/frame_sequencer.h"

namespace pi2rh {
namespace {

// Signed distance modulo 2^32 (two's complement conversion is defined since C++20).
std::int32_t distance(std::uint32_t from, std::uint32_t to) noexcept {
  return static_cast<std::int32_t>(to - from);
}

}  // namespace

std::string FrameSequencerConfig::validate() const {
  if (reorder_window_frames < 1 || reorder_window_frames > (1u << 30)) {
    return "reorder_window_frames must be in [1, 2^30]";
  }
  if (max_gap_frames <= reorder_window_frames || max_gap_frames > (1u << 30)) {
    return "max_gap_frames must be in (reorder_window_frames, 2^30]";
  }
  return {};
}

FrameSequencer::FrameSequencer(const FrameSequencerConfig& config) noexcept : config_(config) {}

void FrameSequencer::reset() noexcept {
  counters_ = {};
  has_last_ = false;
  last_ = 0;
  last_delivered_present_ = false;
  has_candidate_ = false;
  candidate_ = 0;
}

FrameSequencer::Step FrameSequencer::accept(std::uint32_t frame_number, bool body_present,
                                            Verdict verdict) noexcept {
  has_last_ = true;
  last_ = frame_number;
  last_delivered_present_ = body_present;
  has_candidate_ = false;
  if (!body_present) ++counters_.occluded;
  return Step{verdict, true, !body_present};
}

FrameSequencer::Step FrameSequencer::observe(std::uint32_t frame_number,
                                             bool body_present) noexcept {
  if (!has_last_) return accept(frame_number, body_present, Verdict::kFirst);
  const std::int32_t d = distance(last_, frame_number);
  const auto window = static_cast<std::int64_t>(config_.reorder_window_frames);
  if (d == 0) {
    if (body_present && !last_delivered_present_) {
      last_delivered_present_ = true;
      ++counters_.continuations;
      return Step{Verdict::kContinuation, true, false};
    }
    ++counters_.duplicate;
    return Step{Verdict::kDuplicate, false, false};
  }
  if (d > 0) {
    if (static_cast<std::uint32_t>(d) > config_.max_gap_frames) {
      ++counters_.restarts;
      return accept(frame_number, body_present, Verdict::kRestart);
    }
    counters_.gap_frames += static_cast<std::uint32_t>(d) - 1;
    if (frame_number < last_) ++counters_.wraps;
    return accept(frame_number, body_present, Verdict::kNew);
  }
  if (d >= -window) {
    ++counters_.out_of_order;
    return Step{Verdict::kOutOfOrder, false, false};
  }
  // Far behind: confirm a restart by a second datagram shortly after the candidate.
  if (has_candidate_) {
    const std::int32_t dc = distance(candidate_, frame_number);
    if (dc > 0 && dc <= window) {
      ++counters_.restarts;
      return accept(frame_number, body_present, Verdict::kRestart);
    }
  }
  has_candidate_ = true;
  candidate_ = frame_number;
  ++counters_.out_of_order;
  return Step{Verdict::kOutOfOrder, false, false};
}

}  // namespace pi2rh
