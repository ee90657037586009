#include "apps/safety_policy.h"

#include <algorithm>
#include <sstream>

namespace pi2rh::flight {

std::string SafetyPolicyConfig::validate() const {
  std::ostringstream e;
  if (std::string s = commander.validate(); !s.empty()) e << s << "; ";
  // The estimator's own staleness default is 50 ms (estimation/mocap_estimator.h); Vicon streams
  // at 100-300 Hz, so 10 ms is a frame or two and 1 s is far longer than the stale hold.
  if (!(stale_ms >= 10.0 && stale_ms <= 1000.0)) e << "stale_ms must be in [10, 1000]; ";
  if (!(stop_after_ms >= 0.0 && stop_after_ms <= 10000.0))
    e << "stop_after_ms must be in [0, 10000]; ";
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

Status SafetyCommandPolicy::configure(const SafetyPolicyConfig& cfg, const QuadParams& params,
                                      const Task& task, std::string* why) {
  if (std::string s = cfg.validate(); !s.empty()) {
    if (why) *why = s;
    return Status::kInvalidArgument;
  }
  if (commander_.configure(cfg.commander, params, task.arena) != Status::kOk) {
    if (why) *why = "the geofence does not fit the arena (fence.margin_m too large?)";
    return Status::kInvalidArgument;
  }
  cfg_ = cfg;
  task_ = task;
  stale_ns_ = s_to_ns(cfg.stale_ms * 1e-3);
  stop_after_ns_ = s_to_ns(cfg.stop_after_ms * 1e-3);
  reset();
  return Status::kOk;
}

void SafetyCommandPolicy::reset() noexcept {
  started_ = false;
  landed_ = false;
  landed_since_ns_ = 0;
  mode_.store(static_cast<int>(Mode::kIdle), std::memory_order_release);
  started_flag_.store(false, std::memory_order_release);
}

namespace {

CommandDecision zero_thrust() {
  CommandDecision d;
  d.kind = CommandKind::kSetpoint;
  d.source = CommandSource::kZeroThrust;
  return d;
}

}  // namespace

CommandDecision SafetyCommandPolicy::step(const PolicyInput& in) noexcept {
  if (in.phase == Phase::kArming) return zero_thrust();
  const EstimateMsg* e = in.estimate;
  const bool fresh = e != nullptr && e->valid && in.now_ns - e->chain.frame_arrival_ns <= stale_ns_;
  if (!started_) {
    // Nothing flew yet: the vehicle is still held. Stopping before the start: zero thrust, then
    // notify-setpoint-stop as after a landing.
    if (in.phase == Phase::kStopping) return stop_after_down(in.now_ns, zero_thrust());
    if (!fresh) return zero_thrust();
    commander_.reset(in.effect_ns, Commander::Start::kAirborne, &e->cmd_predicted);
    started_ = true;
    started_flag_.store(true, std::memory_order_release);
  }
  CommanderInput ci;
  ci.now_ns = in.effect_ns;
  if (e != nullptr) {
    ci.estimate = e->cmd_predicted;
    ci.estimate_ns = e->cmd_target_ns;
    ci.estimate_seq = e->seq;
  }
  ci.estimate_valid = fresh;
  ci.mocap_frozen = e != nullptr && e->frozen;
  ci.estimator_diverged = e != nullptr && e->diverged;
  ci.plan = in.plan;
  ci.plan_on_time = in.timeliness == rt::PlanTimeliness::kOnTime;
  ci.optimizer_status = in.optimizer_status;
  ci.link_last_ack_ns = in.link_last_ack_ns;
  ci.has_goal = in.waypoint >= 0 && in.waypoint < task_.n_waypoints;
  if (ci.has_goal) {
    for (int i = 0; i < 3; ++i) ci.goal.position_m[i] = task_.waypoints_m[in.waypoint][i];
  }
  // The shell's stopping phase (task complete, time out) lands as a first signal does.
  ci.land_requests = std::max(in.land_requests, in.phase == Phase::kStopping ? 1u : 0u);
  ci.stop_request = in.stop_request;
  CommanderOutput out;
  commander_.step(ci, &out);
  mode_.store(static_cast<int>(out.mode), std::memory_order_release);
  for (int i = 0; i < out.n_events; ++i) (void)events_.push(out.events[static_cast<size_t>(i)]);

  CommandDecision d;
  d.request_fallback = out.request_fallback;
  d.supervisor_mode = static_cast<std::int8_t>(out.mode);
  d.blind = out.blind;
  for (int i = 0; i < 6; ++i) d.acted_on[i] = static_cast<float>(out.acted_on[kPx + i]);
  d.thrust_gain = static_cast<float>(out.thrust_gain);
  if (out.mode == Mode::kHoverHold || out.mode == Mode::kLanding || out.mode == Mode::kTakeoff) {
    for (int i = 0; i < 3; ++i) d.reference_m[i] = static_cast<float>(out.reference.p[i]);
  }
  switch (out.setpoint.mode) {
    case SetpointMode::kStop:  // motors off: a zero-thrust setpoint (the firmware idles)
      d.kind = CommandKind::kSetpoint;
      d.source = CommandSource::kZeroThrust;
      break;
    case SetpointMode::kRate:
      d.kind = CommandKind::kSetpoint;
      d.u = out.setpoint.u;
      if (out.mode == Mode::kFlying) {
        d.source = CommandSource::kPlan;
        d.used = PlanUsed::kNewest;
      } else {
        d.source = CommandSource::kOther;
      }
      break;
    case SetpointMode::kAttitude:
      d.kind = CommandKind::kAttitude;
      d.u = out.setpoint.u;
      d.source = CommandSource::kOther;
      break;
  }
  if (d.kind == CommandKind::kSetpoint && d.source == CommandSource::kZeroThrust) d.u = Control{};
  const bool down = out.mode == Mode::kLanded || out.mode == Mode::kStopped;
  if (down && in.phase == Phase::kStopping) return stop_after_down(in.now_ns, d);
  return d;
}

CommandDecision SafetyCommandPolicy::stop_after_down(TimeNs now_ns,
                                                     const CommandDecision& d) noexcept {
  if (!landed_) {
    landed_ = true;
    landed_since_ns_ = now_ns;
  }
  if (now_ns - landed_since_ns_ < stop_after_ns_) return d;
  CommandDecision s = d;
  s.kind = CommandKind::kStop;
  s.source = CommandSource::kStop;
  s.u = Control{};
  return s;
}

}  // namespace pi2rh::flight
