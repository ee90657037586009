// The messages and log records of the real-time flight pipeline (apps/pipeline.h). Every type here
// crosses threads through an rt/ channel, so all are trivially copyable (static_assert below).
//
// Times are CLOCK_MONOTONIC ns. A Chain travels with the data from the mocap packet to the radio
// write, collecting one stamp per hand-off, so that the radio thread can take one cycle apart:
//   frame_measured   the cameras saw it (the source's measured_ns: arrival minus mocap latency)
//   frame_arrival    the datagram reached the station (kernel receive stamp)
//   frame_pushed     the mocap thread put it in the ring to the estimator
//   estimate_published  the estimator published the estimate made from it
//   plan_woke / plan_begin / plan_end / plan_published   the optimizer's cycle around plan()
// and the CommandMsg adds the commander's woke / pushed and the radio its send stamps.
#pragma once

#include <cstdint>
#include <limits>
#include <type_traits>

#include "control/optimizer.h"
#include "core/mocap.h"
#include "core/status.h"
#include "core/types.h"
#include "drivers/link.h"
#include "drivers/mocap_source.h"
#include "rt/deadline.h"

namespace pi2rh::flight {

// What the pipeline is doing, set by the shell. kArming: zero-thrust setpoints (the firmware's
// thrust lock opens on one, crazyflie-protocol.md §5.5), estimator running, no plans. kFlying:
// plans fly. kStopping: zero thrust, then notify-setpoint-stop.
enum class Phase : std::uint8_t { kArming = 0, kFlying, kStopping };
const char* to_string(Phase p);

struct Chain {
  TimeNs frame_measured_ns = 0;
  TimeNs frame_arrival_ns = 0;
  TimeNs frame_pushed_ns = 0;
  TimeNs estimate_published_ns = 0;
  TimeNs plan_woke_ns = 0;
  TimeNs plan_begin_ns = 0;
  TimeNs plan_end_ns = 0;
  TimeNs plan_published_ns = 0;
  std::uint32_t frame_number = 0;
  std::uint64_t plan_seq = 0;
};

struct FrameMsg {
  MocapFrame frame;
  TimeNs pushed_ns = 0;
};

// The estimator's output for the optimizer tick `tick_ns` (the first optimizer tick after the
// estimate was made): the state predicted to target_ns = tick_ns + expected compute + link
// latency, when the plan made at that tick starts to act (its first command takes effect), and
// the state at tick_ns itself (for the waypoint tracker and the log).
struct EstimateMsg {
  std::uint64_t seq = 0;
  bool valid = false;
  TimeNs tick_ns = 0;
  TimeNs target_ns = 0;
  State at_tick;
  State predicted;
  // For the commander: the state at the effect instant of its next cycle (commander grid +
  // link latency), where its dead reckoning takes over (safety/commander.h estimate_ns).
  TimeNs cmd_target_ns = 0;
  State cmd_predicted;
  bool frozen = false;    // MocapEstimator::frozen(): repeated identical frames
  bool diverged = false;  // MocapEstimator::diverged(): the innovation checks failed
  Chain chain;
};

struct PlanMsg {
  std::uint64_t seq = 0;
  Stamped<Plan> plan;  // plan.value.t0_ns = the estimate's target_ns
  Chain chain;
  int waypoint = 0;  // active waypoint the plan flies to
  int legs_done = 0;
};

// kSetpoint: body rates + thrust (the rate setpoint); kAttitude: roll, pitch (rad), yaw rate and
// thrust, angle mode (core/setpoint.h kAttitude: the supervisor's blind hold); kStop:
// notify-setpoint-stop. Setpoints are state (a newer one replaces them), kStop is an event.
enum class CommandKind : std::uint8_t { kSetpoint = 0, kStop, kAttitude };
inline bool is_setpoint(CommandKind k) {
  return k == CommandKind::kSetpoint || k == CommandKind::kAttitude;
}
// Why the command is what it is.
enum class CommandSource : std::uint8_t {
  kPlan = 0,    // the plan's command for when it takes effect
  kHold,        // no plan on time: the last plan command, held briefly
  kZeroThrust,  // arming, stopping, or the hold ran out
  kStop,        // notify-setpoint-stop
  kOther,       // a policy's own (e.g. the safety supervisor's hover controller)
};
const char* to_string(CommandSource s);
inline constexpr int kCommandSources = 5;

inline constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();

struct CommandMsg {
  std::uint64_t seq = 0;
  CommandKind kind = CommandKind::kSetpoint;
  CommandSource source = CommandSource::kZeroThrust;
  bool first_of_plan = false;  // the first command taken from a plan: its Chain is complete
  bool from_newest = false;    // taken from the newest plan (PlanUsed::kNewest)
  Control u;                   // rad/s, N
  TimeNs deadline_ns = 0;      // the commander's grid instant
  TimeNs woke_ns = 0;
  TimeNs pushed_ns = 0;
  TimeNs effect_ns = 0;  // when it is meant to take effect on the vehicle
  Chain chain;           // of the plan it came from (source kPlan / kHold)
  // The supervisor's mode (safety/supervisor.h Mode as int; -1: a policy without one) and the
  // hover controller's reference position it tracks (world, m; NaN when it flies a plan).
  std::int8_t supervisor_mode = -1;
  float reference_m[3] = {kNaNf, kNaNf, kNaNf};
  // What the supervisor acted on: dead reckoning when blind, else the estimate advanced to now
  // (x, y, z, vx, vy, vz; NaN for a policy without one), and its learned thrust gain.
  bool blind = false;
  float acted_on[6] = {kNaNf, kNaNf, kNaNf, kNaNf, kNaNf, kNaNf};
  float thrust_gain = kNaNf;
};

// A command as written to the link, for the estimator's forward prediction.
struct SentCommand {
  TimeNs applied_ns = 0;  // send time + link latency
  Control u;
};

// ---- log records: one per cycle of each real-time thread ----

struct RxRecord {
  Status status = Status::kOk;  // of MocapSource::receive
  bool pushed = false;          // into the ring to the estimator (false: ring full, counted)
  FrameMsg msg;
  MocapRxStats stats;
};

struct EstimateRecord {
  EstimateMsg msg;
  int frames = 0;  // frames taken from the ring for this estimate
  std::uint64_t frames_used = 0, frames_occluded = 0, frames_rejected = 0, restarts = 0;
};

enum class PlanOutcome : std::uint8_t {
  kPlanned = 0,
  kNotFlying,   // phase is not kFlying
  kNoEstimate,  // no valid estimate made since the previous tick
  kFailed,      // plan() returned an error status
  kDone,        // the task is complete; nothing more to plan
};
const char* to_string(PlanOutcome o);

struct PlanRecord {
  TimeNs tick_ns = 0;
  TimeNs woke_ns = 0;
  PlanOutcome outcome = PlanOutcome::kNotFlying;
  Status status = Status::kOk;
  std::uint64_t estimate_seq = 0;
  TimeNs estimate_tick_ns = 0;
  TimeNs target_ns = 0;
  State at_tick;  // the estimate at its tick
  bool estimate_valid = false;
  Control u0;  // the plan's first command
  int waypoint = 0;
  int legs_done = 0;
  OptimizerStats stats;
  Chain chain;
};

struct CommandRecord {
  CommandMsg msg;
  Phase phase = Phase::kArming;
  rt::PlanTimeliness timeliness = rt::PlanTimeliness::kNoPlan;
  bool pushed = false;  // into the ring to the radio (false: ring full, counted)
};

// One per command popped from the ring: written to the link, or skipped (apps/pipeline.h,
// "Radio": a setpoint with a newer command queued right behind it; then not encoded, not sent,
// send stamps = popped_ns).
struct RadioRecord {
  CommandMsg cmd;
  TimeNs popped_ns = 0;
  TimeNs send_begin_ns = 0;
  TimeNs send_end_ns = 0;
  bool skipped = false;
  bool first_written = false;       // the first command of its plan written (the latency samples)
  std::uint64_t skipped_total = 0;  // skipped so far, this one included
  bool encoded = false;             // false when skipped or when the encoder refused it
  Status status = Status::kOk;
  LinkResult result;
  LinkStats stats;
};

static_assert(std::is_trivially_copyable_v<FrameMsg>);
static_assert(std::is_trivially_copyable_v<EstimateMsg>);
static_assert(std::is_trivially_copyable_v<PlanMsg>);
static_assert(std::is_trivially_copyable_v<CommandMsg>);
static_assert(std::is_trivially_copyable_v<SentCommand>);
static_assert(std::is_trivially_copyable_v<RxRecord>);
static_assert(std::is_trivially_copyable_v<EstimateRecord>);
static_assert(std::is_trivially_copyable_v<PlanRecord>);
static_assert(std::is_trivially_copyable_v<CommandRecord>);
static_assert(std::is_trivially_copyable_v<RadioRecord>);

}  // namespace pi2rh::flight
