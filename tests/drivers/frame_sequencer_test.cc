// FrameSequencer on hand-chosen frame-number sequences; every expected verdict and counter below
// is worked out by hand from the rules in drivers/frame_sequencer.h.
#include "drivers/frame_sequencer.h"

#include <cstdint>
#include <vector>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

using V = FrameSequencer::Verdict;

struct In {
  std::uint32_t frame;
  bool present = true;
};
struct Out {
  V verdict;
  bool deliver;
  bool occluded = false;
};

void run(FrameSequencer& s, const std::vector<In>& in, const std::vector<Out>& expected) {
  REQUIRE(in.size() == expected.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    CAPTURE(i);
    CAPTURE(in[i].frame);
    const FrameSequencer::Step step = s.observe(in[i].frame, in[i].present);
    CHECK(step.verdict == expected[i].verdict);
    CHECK(step.deliver == expected[i].deliver);
    CHECK(step.occluded == expected[i].occluded);
  }
}

}  // namespace

TEST_CASE("consecutive frames: all new, nothing counted") {
  FrameSequencer s;
  run(s, {{1}, {2}, {3}}, {{V::kFirst, true}, {V::kNew, true}, {V::kNew, true}});
  const FrameSequencerCounters& c = s.counters();
  CHECK(c.gap_frames == 0);
  CHECK(c.duplicate == 0);
  CHECK(c.out_of_order == 0);
  CHECK(c.wraps == 0);
  CHECK(s.last_frame() == 3);
}

TEST_CASE("gaps count the skipped frame numbers") {
  FrameSequencer s;
  run(s, {{10}, {13}, {14}, {20}},
      {{V::kFirst, true}, {V::kNew, true}, {V::kNew, true}, {V::kNew, true}});
  CHECK(s.counters().gap_frames == 2 + 0 + 5);  // 11, 12; 15..19
}

TEST_CASE("duplicates and out-of-order frames are dropped and do not move the last frame") {
  FrameSequencer s;
  run(s, {{10}, {10}, {9}, {8}, {11}, {10}, {12}},
      {{V::kFirst, true},
       {V::kDuplicate, false},
       {V::kOutOfOrder, false},
       {V::kOutOfOrder, false},
       {V::kNew, true},
       {V::kOutOfOrder, false},
       {V::kNew, true}});
  const FrameSequencerCounters& c = s.counters();
  CHECK(c.duplicate == 1);
  CHECK(c.out_of_order == 3);
  CHECK(c.gap_frames == 0);  // 10 -> 11 -> 12: the stragglers fill nothing
  CHECK(c.restarts == 0);
}

TEST_CASE("a wrap through 2^32 is counted and is not out of order") {
  FrameSequencer s;
  run(s, {{0xFFFFFFFEu}, {0xFFFFFFFFu}, {0}, {1}},
      {{V::kFirst, true}, {V::kNew, true}, {V::kNew, true}, {V::kNew, true}});
  CHECK(s.counters().wraps == 1);
  CHECK(s.counters().out_of_order == 0);
  CHECK(s.counters().gap_frames == 0);

  // A wrap with a gap: FFFFFFFD -> 2 skips FFFFFFFE, FFFFFFFF, 0, 1.
  FrameSequencer t;
  run(t, {{0xFFFFFFFDu}, {2}}, {{V::kFirst, true}, {V::kNew, true}});
  CHECK(t.counters().gap_frames == 4);
  CHECK(t.counters().wraps == 1);
  // A frame from before the wrap arriving late is out of order, not a second wrap back.
  run(t, {{0xFFFFFFFFu}}, {{V::kOutOfOrder, false}});
  CHECK(t.counters().wraps == 1);
}

TEST_CASE("crossing 2^31 is an ordinary step (a signed frame number would turn negative)") {
  FrameSequencer s;
  run(s, {{0x7FFFFFFFu}, {0x80000000u}, {0x80000001u}},
      {{V::kFirst, true}, {V::kNew, true}, {V::kNew, true}});
  CHECK(s.counters().wraps == 0);
  CHECK(s.counters().out_of_order == 0);
  CHECK(s.counters().restarts == 0);
}

TEST_CASE("a body missing from an accepted frame is handed out occluded and counted") {
  FrameSequencer s;
  run(s, {{1, true}, {2, false}, {3, false}, {4, true}, {4, false}},
      {{V::kFirst, true},
       {V::kNew, true, true},
       {V::kNew, true, true},
       {V::kNew, true},
       {V::kDuplicate, false}});
  CHECK(s.counters().occluded == 2);
  CHECK(s.counters().duplicate == 1);
}

TEST_CASE("a frame split across datagrams: the later datagram completes an occluded frame") {
  FrameSequencer s;
  run(s, {{5, false}, {5, true}, {5, true}, {5, false}, {6, true}},
      {{V::kFirst, true, true},
       {V::kContinuation, true},
       {V::kDuplicate, false},
       {V::kDuplicate, false},
       {V::kNew, true}});
  CHECK(s.counters().occluded == 1);
  CHECK(s.counters().continuations == 1);
  CHECK(s.counters().duplicate == 2);
  // Absent twice: the second is a duplicate, not a second occlusion.
  run(s, {{7, false}, {7, false}}, {{V::kNew, true, true}, {V::kDuplicate, false}});
  CHECK(s.counters().occluded == 2);
}

TEST_CASE("a far backward jump confirmed by the next frame is a restart; one frame is lost") {
  FrameSequencer s;  // window 100
  run(s, {{5000}, {5001}, {0}, {1}, {2}, {4}},
      {{V::kFirst, true},
       {V::kNew, true},
       {V::kOutOfOrder, false},
       {V::kRestart, true},
       {V::kNew, true},
       {V::kNew, true}});
  const FrameSequencerCounters& c = s.counters();
  CHECK(c.restarts == 1);
  CHECK(c.out_of_order == 1);  // the candidate 0
  CHECK(c.gap_frames == 1);    // 3 only: nothing counted across the restart
  CHECK(c.wraps == 0);
}

TEST_CASE("a lone stale straggler far behind is never handed out") {
  FrameSequencer s;
  run(s, {{5000}, {4800}, {5001}, {4801}, {5002}},
      {{V::kFirst, true},
       {V::kOutOfOrder, false},
       {V::kNew, true},
       {V::kOutOfOrder, false},
       {V::kNew, true}});
  CHECK(s.counters().restarts == 0);  // 4801 follows 4800, but 5001 came between: no restart
  CHECK(s.counters().out_of_order == 2);

  // A candidate is confirmed only by a frame 1..window after it, not by one older or far ahead.
  FrameSequencer t;
  run(t, {{5000}, {100}, {99}, {300}, {301}},
      {{V::kFirst, true},
       {V::kOutOfOrder, false},
       {V::kOutOfOrder, false},
       {V::kOutOfOrder, false},
       {V::kRestart, true}});
  CHECK(t.counters().restarts == 1);
  CHECK(t.last_frame() == 301);
}

TEST_CASE("within the reorder window a backward step is out of order, past it a candidate") {
  FrameSequencerConfig cfg;
  cfg.reorder_window_frames = 10;
  cfg.max_gap_frames = 1000;
  REQUIRE(cfg.validate().empty());
  FrameSequencer s(cfg);
  // 100 -> 90 is exactly the window: reordering. 89 is past it: a candidate. 91 follows the
  // candidate, but it lies within the window of 100, so it is out of order before anything else.
  run(s, {{100}, {90}, {89}, {91}, {101}},
      {{V::kFirst, true},
       {V::kOutOfOrder, false},
       {V::kOutOfOrder, false},
       {V::kOutOfOrder, false},
       {V::kNew, true}});
  CHECK(s.counters().restarts == 0);
}

TEST_CASE("forward jumps beyond max_gap_frames are restarts, not gaps or wraps") {
  FrameSequencerConfig cfg;
  cfg.reorder_window_frames = 10;
  cfg.max_gap_frames = 1000;
  FrameSequencer s(cfg);
  run(s, {{100}, {1100}, {2101}}, {{V::kFirst, true}, {V::kNew, true}, {V::kRestart, true}});
  CHECK(s.counters().gap_frames == 999);  // 100 -> 1100 is exactly max_gap: a gap of 999
  CHECK(s.counters().restarts == 1);

  // A restart to 5 from 3e9 is 2^32 - 3e9 + 5 = 1294967301 frames "ahead" modulo 2^32.
  FrameSequencer t;  // default max_gap 2^24
  run(t, {{3'000'000'000u}, {5}, {6}}, {{V::kFirst, true}, {V::kRestart, true}, {V::kNew, true}});
  CHECK(t.counters().restarts == 1);
  CHECK(t.counters().wraps == 0);
  CHECK(t.counters().gap_frames == 0);
}

TEST_CASE("reset forgets the last frame and the counters") {
  FrameSequencer s;
  run(s, {{10}, {12}, {12}}, {{V::kFirst, true}, {V::kNew, true}, {V::kDuplicate, false}});
  s.reset();
  CHECK_FALSE(s.has_last());
  CHECK(s.counters().gap_frames == 0);
  CHECK(s.counters().duplicate == 0);
  run(s, {{3}}, {{V::kFirst, true}});  // would be out of order without the reset
}

TEST_CASE("config validation") {
  FrameSequencerConfig c;
  CHECK(c.validate().empty());
  c.reorder_window_frames = 0;
  CHECK_FALSE(c.validate().empty());
  c.reorder_window_frames = 100;
  c.max_gap_frames = 100;
  CHECK_FALSE(c.validate().empty());
  c.max_gap_frames = (1u << 30) + 1;
  CHECK_FALSE(c.validate().empty());
}

}  // namespace pi2rh
