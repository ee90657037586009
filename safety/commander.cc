#include "safety/commander.h"

#include <algorithm>
#include <cmath>

#include "core/range_check.h"

namespace pi2rh {
namespace {

// The thrust gain estimator's prior and bounds: the truth simulator's per-flight gain is clipped
// to [0.6, 1.4] (sim/truth_sim.h), so a learned value outside it is a bad estimate.
constexpr double kGainPriorS = 0.2;
constexpr double kGainMin = 0.6;
constexpr double kGainMax = 1.4;
// Touchdown: nearly still vertically; take-off: within 10 cm of the height, nearly at rest.
constexpr double kTouchdownSpeed = 0.1;    // m/s
constexpr double kTakeoffTolerance = 0.1;  // m
constexpr double kTakeoffSpeed = 0.3;      // m/s
// The thrust gain is learned only this far above the resting height (no floor reaction).
constexpr double kGainMinHeight = 0.1;  // m
// ... and only from this long after reset(): the estimator's first velocities are off by up to
// 0.07 m/s (pi2rh fly, the short task), and the sum of velocity changes keeps its first value's
// error, 0.07 / (g x 0.5 s) = 1.4 % of gain at the end of the start hold.
constexpr double kGainSettleS = 0.2;
// A commander step longer than this is treated as this long (a stalled shell must not make the
// reference or the dead reckoner jump).
constexpr double kMaxStepS = 0.1;

bool finite_state(const State& x) {
  for (int i = 0; i < kStateDim; ++i) {
    if (!std::isfinite(x[i])) return false;
  }
  return true;
}

}  // namespace

std::string CommanderConfig::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // 1 ms to 1 s (a 1 Hz planner); the shell also keeps it inside its own cycle.
  check(in_range("plan_deadline_ms", plan_deadline_ms, 1.0, 1000.0, "ms"));
  // 1 plan (no hysteresis) to 50 (1 s at the paper's 50 Hz).
  check(in_range("handback_plans", handback_plans, 1, 50, "plans"));
  check(in_range("start_hold_s", start_hold_s, 0.0, 30.0, "s"));
  // Blind flight drifts (safety/vehicle_model.h): up to 3 s of hold before landing.
  check(in_range("mocap_stale_hold_s", mocap_stale_hold_s, 0.0, 3.0, "s"));
  // PX4's COM_FAIL_ACT_T range is 0-25 s (realtime.md §3.3).
  check(in_range("hold_timeout_s", hold_timeout_s, 0.0, 25.0, "s"));
  check(in_range("armed_timeout_s", armed_timeout_s, 1.0, 300.0, "s"));
  // Below the firmware's 500 ms level-out (crazyflie-protocol.md §5.5), or the report comes after
  // the vehicle already acted on its own.
  check(in_range("link_timeout_ms", link_timeout_ms, 10.0, 500.0, "ms"));
  check(in_range("takeoff_height_m", takeoff_height_m, 0.2, 3.0, "m"));
  check(in_range("touchdown_tolerance_m", touchdown_tolerance_m, 0.005, 0.2, "m"));
  check(in_range("touchdown_confirm_s", touchdown_confirm_s, 0.0, 2.0, "s"));
  check(in_range("blind_touchdown_wait_s", blind_touchdown_wait_s, 0.0, 10.0, "s"));
  // Up to an hour (0: off); at least 1 cm of progress, at most the size of an arena.
  check(in_range("trap_time_s", trap_time_s, 0.0, 3600.0, "s"));
  check(in_range("trap_progress_m", trap_progress_m, 0.01, 5.0, "m"));
  // A few command cycles to a minute: battery sag is 0.2 %/s (sim/truth_sim.h).
  check(in_range("thrust_gain_time_constant_s", thrust_gain_time_constant_s, 0.2, 60.0, "s"));
  // The firmware's attitude kp is 6 (§5.4); 1-25 /s covers retuned vehicles.
  check(in_range("onboard_attitude_gain_per_s", onboard_attitude_gain_per_s, 1.0, 25.0, "1/s"));
  // 0 (no lag) to 0.2 s: a CF 2.0's whole 0 -> 25k rpm step takes ~180 ms (§11).
  check(in_range("motor_tau_up_s", motor_tau_up_s, 0.0, 0.2, "s"));
  check(in_range("motor_tau_down_s", motor_tau_down_s, 0.0, 0.2, "s"));
  // At least ~6 deg (1 m/s^2 of braking), at most the hover controller's own limit.
  check(in_range("blind_max_tilt_rad", blind_max_tilt_rad, 0.1, 1.2, "rad"));
  if (std::string s = fence.validate(); !s.empty()) check(s);
  if (std::string s = hover.validate(); !s.empty()) check(s);
  if (std::string s = reference.validate(); !s.empty()) check(s);
  return e;
}

const char* to_string(EventKind k) {
  switch (k) {
    case EventKind::kTransition: return "transition";
    case EventKind::kLinkLost: return "link_lost";
    case EventKind::kLinkRestored: return "link_restored";
    case EventKind::kTrapped: return "trapped";
    case EventKind::kFallbackRequested: return "fallback_requested";
  }
  return "?";
}

Status Commander::configure(const CommanderConfig& config, const QuadParams& params,
                            const Arena& arena) {
  configured_ = false;
  if (!config.validate().empty() || !params.valid()) return Status::kInvalidArgument;
  if (fence_.configure(config.fence, arena) != Status::kOk) return Status::kInvalidArgument;
  if (hover_.configure(config.hover, params) != Status::kOk) return Status::kInvalidArgument;
  HoverGains blind = config.hover;
  blind.max_tilt_rad = std::min(config.hover.max_tilt_rad, config.blind_max_tilt_rad);
  blind.max_accel_xy_m_s2 =
      std::min(blind.max_accel_xy_m_s2, params.gravity_m_s2 * std::tan(blind.max_tilt_rad));
  if (blind_hover_.configure(blind, params) != Status::kOk) return Status::kInvalidArgument;
  blind_reference_ = config.reference;
  blind_reference_.brake_accel_m_s2 =
      std::min(config.reference.brake_accel_m_s2, blind.max_accel_xy_m_s2);
  blind_reference_.max_accel_m_s2 =
      std::min(config.reference.max_accel_m_s2, blind.max_accel_xy_m_s2);
  cfg_ = config;
  params_ = params;
  ref_.configure(config.reference);
  reckoner_.configure(params, config.onboard_attitude_gain_per_s, config.hover.drag_linear_per_s,
                      config.hover.drag_quadratic_per_m);
  gain_.configure(params, config.thrust_gain_time_constant_s, kGainPriorS, kGainMin, kGainMax,
                  config.motor_tau_up_s, config.motor_tau_down_s);
  progress_.configure(s_to_ns(config.trap_time_s), config.trap_progress_m);
  touchdown_z_ = static_cast<double>(arena.floor_z_m) + static_cast<double>(arena.vehicle_radius_m);
  configured_ = true;
  reset(0, Start::kOnGround, nullptr);
  return Status::kOk;
}

void Commander::reset(TimeNs now_ns, Start start, const State* initial) noexcept {
  stats_ = CommanderStats{};
  reset_ns_ = last_now_ = mode_since_ns_ = last_ok_ns_ = now_ns;
  first_step_ = true;
  had_estimate_ = false;
  last_estimate_seq_ = 0;
  was_blind_ = true;
  last_sp_ = Setpoint{};
  seen_plan_ = false;
  newest_accepted_ = false;
  consecutive_ = 0;
  link_lost_ = false;
  fallback_requested_ = false;
  touch_since_ns_ = -1;
  gain_.reset();
  progress_.reset();
  trapped_ = false;
  State x0;
  if (initial != nullptr) x0 = *initial;
  for (int i = kVx; i <= kVz; ++i) x0[i] = 0.0;
  for (int i = kRateP; i <= kRateR; ++i) x0[i] = 0.0;
  reckoner_.reset(x0);
  blind_ = true;
  pending_start_ = start == Start::kAirborne && initial != nullptr;
  started_flying_ = false;
  mode_ = pending_start_ ? Mode::kHoverHold : Mode::kIdle;
  if (pending_start_) {
    // The vehicle hovers there: the setpoint in effect is level at the model's hover thrust.
    last_sp_.mode = SetpointMode::kAttitude;
    last_sp_.u[kThrust] = params_.hover_thrust_n();
    start_reference(ReferenceKind::kHold);
  }
}

void Commander::emit(CommanderOutput* out, const CommanderEvent& e) noexcept {
  if (out->n_events < kMaxCommanderEvents)
    out->events[static_cast<std::size_t>(out->n_events++)] = e;
}

void Commander::start_reference(ReferenceKind kind) noexcept {
  ref_.configure(blind_ ? blind_reference_ : cfg_.reference);
  const State& x = reckoner_.state();
  double a[3] = {0.0, 0.0, 0.0};
  if (kind != ReferenceKind::kTakeoff) reckoner_.acceleration(last_sp_, gain_.gain(), a);
  ref_.start(kind, &x[kPx], &x[kVx], a, x[kYaw], &fence_, touchdown_z_, cfg_.takeoff_height_m);
}

void Commander::enter(Mode to, Cause cause, TimeNs now, CommanderOutput* out) noexcept {
  emit(out, CommanderEvent{now, EventKind::kTransition, mode_, to, cause});
  ++stats_.switches_by_cause[static_cast<int>(cause)];
  mode_ = to;
  mode_since_ns_ = now;
  if (to == Mode::kFlying) started_flying_ = true;
  touch_since_ns_ = -1;
  switch (to) {
    case Mode::kHoverHold:
      ++stats_.hover_engagements;
      start_reference(ReferenceKind::kHold);
      break;
    case Mode::kLanding: start_reference(ReferenceKind::kLand); break;
    case Mode::kTakeoff: start_reference(ReferenceKind::kTakeoff); break;
    default: break;
  }
}

void Commander::track_plan(const CommanderInput& in, bool est_ok) noexcept {
  if (in.plan != nullptr && (!seen_plan_ || in.plan->measured_ns != last_plan_ns_)) {
    seen_plan_ = true;
    last_plan_ns_ = in.plan->measured_ns;
    ++stats_.plans_seen;
    const StopModel stop{cfg_.reference.max_accel_m_s2, cfg_.reference.lag_s,
                         cfg_.reference.max_jerk_m_s3, cfg_.fence.stop_check};
    const PlanCheck check = fence_.plan_check(in.plan->value, reckoner_.state(), in.now_ns, params_,
                                              gain_.gain(), stop);
    newest_accepted_ = check == PlanCheck::kInside;
    if (!newest_accepted_) ++stats_.plans_rejected;
    if (!in.plan_on_time) ++stats_.plans_late;
    consecutive_ = (in.plan_on_time && newest_accepted_) ? consecutive_ + 1 : 0;
  }
  // A late plan, a failed plan() call or a spell without a usable estimate breaks the run of good
  // plans the hand-back counts: it counts plans made since things were in order again.
  if (!in.plan_on_time || in.optimizer_status != Status::kOk || !est_ok) consecutive_ = 0;
}

Conditions Commander::conditions(const CommanderInput& in, bool est_ok) noexcept {
  const TimeNs now = in.now_ns;
  const State& x = reckoner_.state();
  Conditions c = 0;
  if (est_ok) c |= kCondEstimateOk;
  if (!est_ok && now - last_ok_ns_ > s_to_ns(cfg_.mocap_stale_hold_s)) c |= kCondEstimateLost;
  if (in.estimator_diverged) c |= kCondDiverged;
  if (in.plan != nullptr) {
    if (in.plan_on_time && newest_accepted_) c |= kCondPlanUsable;
    if (!newest_accepted_) c |= kCondPlanRejected;
  }
  // The start hold lasts at least start_hold_s: hover data for the thrust gain before the
  // optimizer flies.
  if (consecutive_ >= cfg_.handback_plans &&
      (started_flying_ || now - reset_ns_ >= s_to_ns(cfg_.start_hold_s)))
    c |= kCondRecovered;
  if (in.optimizer_status != Status::kOk) c |= kCondOptimizerError;
  if (!fence_.contains(&x[kPx])) c |= kCondOutsideFence;
  if (fence_.far_outside(&x[kPx])) c |= kCondFarOutside;
  if (mode_ == Mode::kHoverHold && now - mode_since_ns_ > s_to_ns(cfg_.hold_timeout_s))
    c |= kCondHoldTimeout;
  if (in.land_requests >= 1) c |= kCondLandRequest;
  if (in.stop_request || in.land_requests >= 2) c |= kCondStopRequest;
  if (in.arm_request) c |= kCondArmRequest;
  if (in.takeoff_request) c |= kCondTakeoffRequest;
  if (mode_ == Mode::kArmed && now - mode_since_ns_ > s_to_ns(cfg_.armed_timeout_s))
    c |= kCondArmedTimeout;
  if (mode_ == Mode::kTakeoff && ref_.takeoff_reached() &&
      std::abs(x[kPz] - cfg_.takeoff_height_m) < kTakeoffTolerance &&
      std::sqrt(x[kVx] * x[kVx] + x[kVy] * x[kVy] + x[kVz] * x[kVz]) < kTakeoffSpeed)
    c |= kCondTakeoffDone;
  if (mode_ == Mode::kLanding) {
    // Seeing: at rest at the resting height for touchdown_confirm_s. Blind: the reference reached
    // the floor blind_touchdown_wait_s ago.
    const bool down = est_ok ? (x[kPz] <= touchdown_z_ + cfg_.touchdown_tolerance_m &&
                                std::abs(x[kVz]) < kTouchdownSpeed)
                             : ref_.ref().p[2] <= touchdown_z_;
    if (!down) {
      touch_since_ns_ = -1;
    } else if (touch_since_ns_ < 0) {
      touch_since_ns_ = now;
    }
    const double wait = est_ok ? cfg_.touchdown_confirm_s : cfg_.blind_touchdown_wait_s;
    if (touch_since_ns_ >= 0 && now - touch_since_ns_ >= s_to_ns(wait)) c |= kCondTouchdown;
  }
  return c;
}

Setpoint Commander::limit(const Setpoint& sp) noexcept {
  Setpoint o = sp;
  if (o.mode == SetpointMode::kStop) {
    o.u = Control{};
    return o;
  }
  bool finite = true;
  for (int c = 0; c < kControlDim; ++c) finite = finite && std::isfinite(o.u[c]);
  if (!finite) {
    // Never let a NaN reach the radio: a level hover at the learned hover thrust instead.
    ++stats_.nonfinite_commands;
    o.mode = SetpointMode::kAttitude;
    o.u = Control{};
    o.u[kThrust] = static_cast<float>(params_.hover_thrust_n() / gain_.gain());
    return o;
  }
  const double rp =
      o.mode == SetpointMode::kRate ? params_.max_rate_rp_rad_s : cfg_.hover.max_tilt_rad;
  const double ry = params_.max_rate_yaw_rad_s;
  const float lim[kControlDim][2] = {{static_cast<float>(-rp), static_cast<float>(rp)},
                                     {static_cast<float>(-rp), static_cast<float>(rp)},
                                     {static_cast<float>(-ry), static_cast<float>(ry)},
                                     {params_.min_thrust_n, params_.max_thrust_n()}};
  bool changed = false;
  for (int c = 0; c < kControlDim; ++c) {
    const float v = std::clamp(o.u[c], lim[c][0], lim[c][1]);
    changed = changed || v != o.u[c];
    o.u[c] = v;
  }
  if (changed) ++stats_.limited_commands;
  return o;
}

Setpoint Commander::command(const CommanderInput& in, bool blind) noexcept {
  Setpoint sp;
  switch (mode_) {
    case Mode::kIdle:
    case Mode::kLanded:
    case Mode::kStopped: return sp;                               // kStop
    case Mode::kArmed: sp.mode = SetpointMode::kRate; return sp;  // zero thrust: the unlock
    case Mode::kFlying:
      if (in.plan != nullptr) {
        sp.mode = SetpointMode::kRate;
        sp.u = in.plan->value.at(in.now_ns);
        return sp;
      }
      break;  // unreachable: kFlying without a usable plan leaves kFlying in this step
    default: break;
  }
  HoverCommand hc;
  (blind ? blind_hover_ : hover_).compute(reckoner_.state(), ref_.ref(), gain_.gain(), &hc);
  sp.mode = blind ? SetpointMode::kAttitude : SetpointMode::kRate;
  sp.u = blind ? hc.attitude : hc.rates;
  return sp;
}

void Commander::step(const CommanderInput& in, CommanderOutput* out) noexcept {
  out->n_events = 0;
  out->request_fallback = false;
  if (!configured_) {
    out->setpoint = Setpoint{};
    out->mode = mode_;
    out->motors_allowed = false;
    return;
  }
  const TimeNs now = in.now_ns;
  const double dt =
      first_step_ ? 0.0 : std::clamp(static_cast<double>(now - last_now_) * 1e-9, 0.0, kMaxStepS);
  if (pending_start_) {
    emit(out, CommanderEvent{now, EventKind::kTransition, Mode::kIdle, mode_, Cause::kStart});
    ++stats_.switches_by_cause[static_cast<int>(Cause::kStart)];
    pending_start_ = false;
  }

  // The state to act on: the estimate when usable, else the dead reckoning from the last one.
  reckoner_.step(dt, last_sp_, gain_.gain());
  const bool est_ok =
      in.estimate_valid && !in.mocap_frozen && !in.estimator_diverged && finite_state(in.estimate);
  const bool new_estimate = in.estimate_seq == 0 || in.estimate_seq != last_estimate_seq_;
  if (est_ok && new_estimate) {
    const TimeNs at = in.estimate_ns >= 0 ? in.estimate_ns : now;
    const double dt_est = had_estimate_ ? static_cast<double>(at - prev_estimate_ns_) * 1e-9 : 0.0;
    if (had_estimate_ && dt_est > 0.0 && dt_est <= kMaxStepS && airborne(mode_) &&
        now - reset_ns_ >= s_to_ns(kGainSettleS) && last_sp_.mode == SetpointMode::kRate &&
        in.estimate[kPz] > touchdown_z_ + kGainMinHeight) {
      gain_.update(
          dt_est, in.estimate[kVz] - prev_estimate_[kVz], last_sp_.u[kThrust], in.estimate[kRoll],
          in.estimate[kPitch],
          std::sqrt(in.estimate[kVx] * in.estimate[kVx] + in.estimate[kVy] * in.estimate[kVy] +
                    in.estimate[kVz] * in.estimate[kVz]));
    }
    reckoner_.reset(in.estimate);
    if (now > at)
      reckoner_.step(std::min(static_cast<double>(now - at) * 1e-9, kMaxStepS), last_sp_,
                     gain_.gain());
    prev_estimate_ = in.estimate;
    prev_estimate_ns_ = at;
    last_estimate_seq_ = in.estimate_seq;
    had_estimate_ = true;
  }
  if (est_ok) {
    last_ok_ns_ = now;
  } else {
    had_estimate_ = false;
  }
  const bool blind = !est_ok;
  blind_ = blind;
  if (blind) ++stats_.blind_steps;

  track_plan(in, est_ok);

  // Link: reported, never acted on (the vehicle's own watchdogs remain, §5.5).
  const TimeNs ack_age = now - (in.link_last_ack_ns > 0 ? in.link_last_ack_ns : reset_ns_);
  const bool lost = static_cast<double>(ack_age) * 1e-6 > cfg_.link_timeout_ms;
  if (lost != link_lost_) {
    emit(out, CommanderEvent{now, lost ? EventKind::kLinkLost : EventKind::kLinkRestored, mode_,
                             mode_, Cause::kNone});
    if (lost) ++stats_.link_losses;
    link_lost_ = lost;
  }

  const Conditions c = conditions(in, est_ok);
  const SupervisorDecision d = supervisor_next(mode_, c);
  if (d.mode != mode_) {
    enter(d.mode, d.cause, now, out);
  } else if (blind != was_blind_ &&
             (mode_ == Mode::kHoverHold || mode_ == Mode::kLanding || mode_ == Mode::kTakeoff)) {
    // The state source changed (dead reckoning <-> estimate): a reference anchored in the other
    // one would make the vehicle jump, so it restarts from where the vehicle is now.
    start_reference(mode_ == Mode::kHoverHold ? ReferenceKind::kHold
                    : mode_ == Mode::kLanding ? ReferenceKind::kLand
                                              : ReferenceKind::kTakeoff);
  }
  if ((c & kCondOptimizerError) != 0 && cfg_.fallback_backend && !fallback_requested_ &&
      airborne(mode_)) {
    fallback_requested_ = true;
    out->request_fallback = true;
    ++stats_.fallback_requests;
    emit(out,
         CommanderEvent{now, EventKind::kFallbackRequested, mode_, mode_, Cause::kOptimizerError});
  }
  if (mode_ == Mode::kHoverHold || mode_ == Mode::kLanding || mode_ == Mode::kTakeoff)
    ref_.step(dt);

  bool trapped = false;
  if (in.has_goal && est_ok && (mode_ == Mode::kFlying || mode_ == Mode::kHoverHold)) {
    trapped = progress_.update(now, &reckoner_.state()[kPx], in.goal.position_m);
    if (trapped && !trapped_) {
      ++stats_.trapped_reports;
      emit(out, CommanderEvent{now, EventKind::kTrapped, mode_, mode_, Cause::kNone});
    }
    trapped_ = trapped;
  }

  Setpoint sp = limit(command(in, blind));
  if (!motors_allowed(mode_)) sp = Setpoint{};  // the one final gate

  out->setpoint = sp;
  out->mode = mode_;
  out->motors_allowed = motors_allowed(mode_);
  out->blind = blind;
  out->link_lost = link_lost_;
  out->trapped = trapped;
  out->thrust_gain = gain_.gain();
  out->acted_on = reckoner_.state();
  out->reference = ref_.ref();
  for (int i = 0; i < 3; ++i) out->hold_target_m[i] = ref_.target()[i];

  last_sp_ = sp;
  was_blind_ = blind;
  last_now_ = now;
  first_step_ = false;
  ++stats_.steps;
  ++stats_.steps_in_mode[static_cast<int>(mode_)];
}

}  // namespace pi2rh
