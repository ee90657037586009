// The safety commander (safety/commander.h) as the real-time pipeline's CommandPolicy
// (apps/command_policy.h): `pi2rh fly` decides every command through it, so the real-time shell
// runs the same supervisor, hover controller and geofence as the lockstep shell.
//
// Per phase of the flight shell:
//   kArming    zero thrust, rates 0 (the thrust lock opens; the simulated vehicle is held at hover
//              until a command has thrust, as a hand launch). The commander is not stepped.
//   kFlying    the first cycle with a fresh estimate resets the commander airborne at it
//              (Commander::Start::kAirborne: hover-hold, then the optimizer after handback_plans
//              on-time plans); every cycle after that is one Commander::step(): the plan's command
//              in kFlying, the hover controller otherwise, every mode switch logged with its cause.
//   kStopping  a land request (the commander lands on the hover controller and confirms
//              touchdown); once it is landed or stopped, zero thrust for stop_after_ms, then
//              notify-setpoint-stop. A stop request (second signal) cuts the motors at once.
// The commander's clock is the instant a command written now takes effect (PolicyInput::effect_ns),
// so the plan's command is taken for when the vehicle flies it. The estimate is the estimator's
// prediction to the next plan's effect instant (EstimateMsg::predicted: within one commander
// period of effect_ns); it counts as usable while the newest frame that made it arrived no more
// than stale_ms ago (the estimator publishes only on frames, so a dropout shows as an estimate that
// ages).
//
// Commander events (every transition, link loss, trapped report, fallback request) go to a
// lock-free ring the shell drains (pop_event); mode() is readable from any thread; stats() once the
// pipeline has stopped. Real-time: step() noexcept, allocation-free, bounded.
#pragma once

#include <atomic>
#include <string>

#include "apps/command_policy.h"
#include "control/task.h"
#include "rt/spsc_ring.h"
#include "safety/commander.h"

namespace pi2rh::flight {

struct SafetyPolicyConfig {
  CommanderConfig commander;
  double stale_ms = 50.0;        // an estimate from a frame older than this is not usable
  double stop_after_ms = 100.0;  // landed: zero thrust this long before notify-setpoint-stop
  std::string validate() const;
};

class SafetyCommandPolicy final : public CommandPolicy {
 public:
  // kInvalidArgument (with *why) when the config is out of range or the fence does not fit.
  Status configure(const SafetyPolicyConfig& cfg, const QuadParams& params, const Task& task,
                   std::string* why);
  void reset() noexcept override;
  CommandDecision step(const PolicyInput& in) noexcept override;

  // Any thread.
  Mode mode() const noexcept { return static_cast<Mode>(mode_.load(std::memory_order_acquire)); }
  bool started() const noexcept { return started_flag_.load(std::memory_order_acquire); }
  // On the ground (landed, stopped, or never started).
  bool down() const noexcept {
    const Mode m = mode();
    return !started() || m == Mode::kLanded || m == Mode::kStopped;
  }
  // The shell's thread (one consumer).
  bool pop_event(CommanderEvent* e) noexcept { return events_.pop(*e); }
  std::uint64_t events_dropped() const noexcept { return events_.dropped(); }
  // After the pipeline has stopped (the commander thread joined).
  const CommanderStats& stats() const noexcept { return commander_.stats(); }
  const Commander& commander() const noexcept { return commander_; }

 private:
  // On the ground in kStopping: d for stop_after_ms from the first such cycle, then kStop.
  CommandDecision stop_after_down(TimeNs now_ns, const CommandDecision& d) noexcept;

  SafetyPolicyConfig cfg_;
  Task task_;
  Commander commander_;
  TimeNs stale_ns_ = 0, stop_after_ns_ = 0;
  bool started_ = false;
  bool landed_ = false;
  TimeNs landed_since_ns_ = 0;
  std::atomic<int> mode_{static_cast<int>(Mode::kIdle)};
  std::atomic<bool> started_flag_{false};
  rt::SpscRing<CommanderEvent, 1024> events_;
};

}  // namespace pi2rh::flight
