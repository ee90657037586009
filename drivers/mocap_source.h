// Motion capture seen from the station: frames of the tracked bodies, with the receive path's
// counters. Implementations: the Vicon UDP receiver (drivers/vicon_receiver.h). A source is read by
// one thread (the mocap receiver thread); it is not thread-safe.
#pragma once

#include <cstdint>

#include "core/mocap.h"
#include "core/status.h"
#include "core/time.h"

namespace pi2rh {

// Every way a datagram or an object in it can be refused or be unusual; counted, never fatal.
struct MocapRxStats {
  std::uint64_t datagrams = 0;       // datagrams read from the socket
  std::uint64_t frames = 0;          // frames of the tracked body handed out
  std::uint64_t foreign_source = 0;  // from another address or port than the configured one
  std::uint64_t truncated = 0;       // shorter than its header or its items say
  std::uint64_t oversized = 0;       // longer than the largest Vicon block (1024 bytes)
  std::uint64_t garbage = 0;        // refused for content: non-finite/implausible values, bad names
  std::uint64_t duplicate = 0;      // same frame number as the last accepted one
  std::uint64_t out_of_order = 0;   // older than the last accepted frame
  std::uint64_t gap_frames = 0;     // frame numbers skipped between accepted frames
  std::uint64_t occluded = 0;       // frames in which the tracked body was missing
  std::uint64_t wraps = 0;          // frame-number wraps through 2^32
  std::uint64_t skipped_items = 0;  // items that are not objects (Vicon: ItemID != 0, size < 72)
  std::uint64_t restarts = 0;       // frame-number jumps taken as the stream restarting
  std::uint64_t continuations = 0;  // occluded frames completed by a later datagram (split frame)
  std::uint64_t clock_fallbacks = 0;  // arrival stamped by the read, not the kernel (no/bad stamp)
  std::uint64_t clock_reanchors = 0;  // the frame clock disagreed with the stream and restarted
  TimeNs clock_max_delay_ns = 0;      // largest arrival delay the frame clock removed
};

class MocapSource {
 public:
  virtual ~MocapSource() = default;
  // Waits at most timeout_ns for the next frame of the tracked body. kOk with `frame` filled
  // (frame.occluded set when the body was missing from that frame); kTimeout when nothing usable
  // arrived in time; kIoError when the socket failed.
  virtual Status receive(MocapFrame& frame, TimeNs timeout_ns) = 0;
  virtual MocapRxStats stats() const = 0;
};

}  // namespace pi2rh
