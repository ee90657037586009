#include "apps/command_policy.h"

namespace pi2rh::flight {

const char* to_string(Phase p) {
  switch (p) {
    case Phase::kArming: return "arming";
    case Phase::kFlying: return "flying";
    case Phase::kStopping: return "stopping";
  }
  return "unknown";
}

const char* to_string(CommandSource s) {
  switch (s) {
    case CommandSource::kPlan: return "plan";
    case CommandSource::kHold: return "hold";
    case CommandSource::kZeroThrust: return "zero_thrust";
    case CommandSource::kStop: return "stop";
    case CommandSource::kOther: return "other";
  }
  return "unknown";
}

const char* to_string(PlanOutcome o) {
  switch (o) {
    case PlanOutcome::kPlanned: return "planned";
    case PlanOutcome::kNotFlying: return "not_flying";
    case PlanOutcome::kNoEstimate: return "no_estimate";
    case PlanOutcome::kFailed: return "failed";
    case PlanOutcome::kDone: return "done";
  }
  return "unknown";
}

std::string InterimPolicyConfig::validate() const {
  std::string e;
  // The vehicle levels out after 500 ms without a setpoint (crazyflie-protocol.md §5.5); a hold
  // longer than that would outlive the reason to hold.
  if (!(hold_ms >= 0.0 && hold_ms <= 500.0)) e += "hold_ms must be in [0, 500]; ";
  if (!(stop_after_ms >= 0.0 && stop_after_ms <= 2000.0))
    e += "stop_after_ms must be in [0, 2000]; ";
  if (!e.empty()) e.resize(e.size() - 2);
  return e;
}

InterimCommandPolicy::InterimCommandPolicy(const InterimPolicyConfig& cfg)
    : hold_ns_(s_to_ns(cfg.hold_ms * 1e-3)), stop_after_ns_(s_to_ns(cfg.stop_after_ms * 1e-3)) {}

void InterimCommandPolicy::reset() noexcept {
  have_last_ = false;
  last_plan_u_ = Control{};
  holding_ = false;
  hold_since_ns_ = 0;
  stopping_ = false;
  stopping_since_ns_ = 0;
}

bool plan_covers(const Stamped<Plan>& p, TimeNs t) noexcept {
  const Plan& v = p.value;
  return v.steps >= 1 && t >= v.t0_ns && t < v.t0_ns + v.steps * v.dt_ns;
}

CommandDecision InterimCommandPolicy::step(const PolicyInput& in) noexcept {
  CommandDecision d;  // zero thrust, rates 0
  if (in.phase == Phase::kStopping) {
    if (!stopping_) {
      stopping_ = true;
      stopping_since_ns_ = in.now_ns;
    }
    if (in.now_ns - stopping_since_ns_ >= stop_after_ns_) {
      d.kind = CommandKind::kStop;
      d.source = CommandSource::kStop;
    }
    return d;
  }
  stopping_ = false;
  if (in.phase != Phase::kFlying) return d;

  if (in.plan != nullptr && in.timeliness == rt::PlanTimeliness::kOnTime) {
    holding_ = false;
    const Stamped<Plan>* use = in.plan;
    d.used = PlanUsed::kNewest;
    if (in.effect_ns < in.plan->value.t0_ns && in.previous != nullptr &&
        plan_covers(*in.previous, in.effect_ns)) {
      use = in.previous;
      d.used = PlanUsed::kPrevious;
    }
    d.u = use->value.at(in.effect_ns);
    d.source = CommandSource::kPlan;
    last_plan_u_ = d.u;
    have_last_ = true;
    return d;
  }
  // No plan on time.
  if (!holding_) {
    holding_ = true;
    hold_since_ns_ = in.now_ns;
  }
  if (have_last_ && in.now_ns - hold_since_ns_ < hold_ns_) {
    d.u = last_plan_u_;
    d.source = CommandSource::kHold;
  }
  return d;
}

}  // namespace pi2rh::flight
