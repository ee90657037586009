#include "estimation/mocap_estimator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "core/range_check.h"
#include "models/rigid_body.h"

namespace pi2rh {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Initial uncertainty of the unobserved rate and acceleration states at a (re)start.
constexpr double kInitVelStd = 3.0;      // m/s
constexpr double kInitAccStd = 10.0;     // m/s^2
constexpr double kInitRateStd = 5.0;     // rad/s
constexpr double kInitAngAccStd = 50.0;  // rad/s^2

double wrap_pi(double a) {
  a = std::remainder(a, 2.0 * kPi);
  return a <= -kPi ? a + 2.0 * kPi : a;
}

// Body rates (p, q, r) from Z-Y-X Euler-angle rates: the inverse of euler_rates().
void body_rates_from_euler_rates(double phi, double theta, const double e[3], double pqr[3]) {
  const double sphi = std::sin(phi), cphi = std::cos(phi);
  const double sth = std::sin(theta), cth = std::cos(theta);
  pqr[0] = e[0] - sth * e[2];
  pqr[1] = cphi * e[1] + sphi * cth * e[2];
  pqr[2] = -sphi * e[1] + cphi * cth * e[2];
}

template <typename Axis>
void init_axis(Axis& a, double z, double r, double rate_std, double acc_std) {
  a.x[0] = z;
  a.x[1] = 0.0;
  a.x[2] = 0.0;
  for (auto& row : a.p) row[0] = row[1] = row[2] = 0.0;
  a.p[0][0] = r;
  a.p[1][1] = rate_std * rate_std;
  a.p[2][2] = acc_std * acc_std;
}

// x = F x, P = F P F^T + Q for the white-jerk constant-acceleration model.
template <typename Axis>
void predict_axis(Axis& a, double dt, double q) {
  const double dt2 = dt * dt, dt3 = dt2 * dt;
  a.x[0] += dt * a.x[1] + 0.5 * dt2 * a.x[2];
  a.x[1] += dt * a.x[2];
  const double f[3][3] = {{1.0, dt, 0.5 * dt2}, {0.0, 1.0, dt}, {0.0, 0.0, 1.0}};
  double fp[3][3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      fp[i][j] = f[i][0] * a.p[0][j] + f[i][1] * a.p[1][j] + f[i][2] * a.p[2][j];
    }
  }
  const double qm[3][3] = {{dt3 * dt2 / 20.0, dt2 * dt2 / 8.0, dt3 / 6.0},
                           {dt2 * dt2 / 8.0, dt3 / 3.0, dt2 / 2.0},
                           {dt3 / 6.0, dt2 / 2.0, dt}};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      a.p[i][j] = fp[i][0] * f[j][0] + fp[i][1] * f[j][1] + fp[i][2] * f[j][2] + q * qm[i][j];
    }
  }
}

// Measurement of the value state with innovation `innov` and variance r.
template <typename Axis>
void update_axis(Axis& a, double innov, double r) {
  const double s = a.p[0][0] + r;
  const double k[3] = {a.p[0][0] / s, a.p[1][0] / s, a.p[2][0] / s};
  for (int i = 0; i < 3; ++i) a.x[i] += k[i] * innov;
  const double p0[3] = {a.p[0][0], a.p[0][1], a.p[0][2]};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) a.p[i][j] -= k[i] * p0[j];
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = i + 1; j < 3; ++j) a.p[i][j] = a.p[j][i] = 0.5 * (a.p[i][j] + a.p[j][i]);
  }
}

template <typename Axis>
bool axis_finite(const Axis& a) {
  return std::isfinite(a.x[0]) && std::isfinite(a.x[1]) && std::isfinite(a.x[2]) &&
         std::isfinite(a.p[0][0]) && std::isfinite(a.p[1][1]) && std::isfinite(a.p[2][2]);
}

}  // namespace

std::string MocapEstimatorConfig::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // The measurement stds must be > 0 (the Kalman gain divides by them); beyond 5 cm / 0.1 rad a
  // frame is not a motion-capture measurement (MocapSimConfig's bounds).
  check(in_range("position_noise_m", position_noise_m, 1e-6, 0.05, "m"));
  check(in_range("attitude_noise_rad", attitude_noise_rad, 1e-6, 0.1, "rad"));
  // > 0 or the filter stops following manoeuvres; 1e4 x the tuned 20 and 300: beyond that the
  // filter ignores its motion model and just differentiates frames.
  check(in_range("position_jerk_psd", position_jerk_psd, 1e-6, 2e5, "(m/s^3)^2/Hz"));
  check(in_range("attitude_jerk_psd", attitude_jerk_psd, 1e-6, 3e6, "(rad/s^3)^2/Hz"));
  // Up to 10 s of frames at 100 Hz.
  check(in_range("min_frames", min_frames, 1, 1000, "frames"));
  // The prediction past the last frame is open loop; 500 ms is the worst mocap latency reported
  // (mocap-udp.md §2.2).
  check(in_range("stale_timeout_ms", stale_timeout_ms, 1.0, 500.0, "ms"));
  // At least the stale timeout, at most 10 s.
  check(in_range("restart_gap_ms", restart_gap_ms, stale_timeout_ms, 10000.0,
                 "ms (from stale_timeout_ms)"));
  // RK4 step: 10 ms is k h = 0.25 on the 25 /s rate pole, ~1e-5 of a rate change per step; the
  // lower bound keeps estimate() at most 1000 steps over the stale_timeout_ms horizon.
  check(in_range("prediction_step_ms", prediction_step_ms, stale_timeout_ms / 1000.0,
                 std::min(10.0, stale_timeout_ms),
                 "ms (stale_timeout_ms / 1000 .. min(10, stale_timeout_ms))"));
  // 1 repeat is already suspicious; 100 frames is a second at 100 Hz.
  check(in_range("freeze_frames", freeze_frames, 1, 100, "frames"));
  // chi^2(1) 99.9 % is 10.8; below 9 (3 sigma) healthy flights trip it, above 1e6 nothing does.
  check(in_range("innovation_gate", innovation_gate, 9.0, 1e6, ""));
  check(in_range("max_gated_run", max_gated_run, 0, 100, ""));
  check(in_range("divergence_frames", divergence_frames, 1, MocapEstimator::kDivergenceWindow,
                 "frames (of the last 10)"));
  return e;
}

Status MocapEstimator::configure(const MocapEstimatorConfig& config, const QuadParams& params) {
  configured_ = false;
  if (!config.validate().empty()) return Status::kInvalidArgument;
  if (!params.valid()) return Status::kInvalidArgument;
  cfg_ = config;
  params_ = params;
  configured_ = true;
  reset();
  return Status::kOk;
}

void MocapEstimator::reset() noexcept {
  running_ = false;
  last_ns_ = 0;
  frames_since_start_ = 0;
  cmd_head_ = 0;
  cmd_count_ = 0;
  frames_used_ = frames_occluded_ = frames_rejected_ = restarts_ = commands_rejected_ = 0;
  frames_frozen_ = frames_outlier_ = frames_gated_ = 0;
  gated_run_ = 0;
  repeats_ = 0;
  outlier_bits_ = 0;
  last_nis_ = 0.0;
}

void MocapEstimator::start(const MocapFrame& f) noexcept {
  const double r_p = cfg_.position_noise_m * cfg_.position_noise_m;
  const double r_a = cfg_.attitude_noise_rad * cfg_.attitude_noise_rad;
  for (int i = 0; i < 3; ++i) {
    init_axis(pos_[i], f.position_m[i], r_p, kInitVelStd, kInitAccStd);
    init_axis(att_[i], wrap_pi(f.attitude_rad[i]), r_a, kInitRateStd, kInitAngAccStd);
  }
  running_ = true;
  last_ns_ = f.measured_ns;
  frames_since_start_ = 1;
  outlier_bits_ = 0;
  gated_run_ = 0;
}

void MocapEstimator::on_frame(const MocapFrame& f) noexcept {
  if (!configured_) return;
  if (f.occluded) {
    ++frames_occluded_;
    return;
  }
  bool finite = true;
  for (int i = 0; i < 3; ++i)
    finite = finite && std::isfinite(f.position_m[i]) && std::isfinite(f.attitude_rad[i]);
  if (!finite || (running_ && f.measured_ns <= last_ns_)) {
    ++frames_rejected_;
    return;
  }
  const double pose[6] = {f.position_m[0],   f.position_m[1],   f.position_m[2],
                          f.attitude_rad[0], f.attitude_rad[1], f.attitude_rad[2]};
  if (running_ && std::equal(pose, pose + 6, last_pose_)) {
    ++frames_frozen_;
    ++repeats_;
  } else {
    repeats_ = 0;
    std::copy(pose, pose + 6, last_pose_);
  }
  const double gap_ms = static_cast<double>(f.measured_ns - last_ns_) * 1e-6;
  if (!running_ || gap_ms > cfg_.restart_gap_ms) {
    ++frames_used_;
    if (running_) ++restarts_;
    start(f);
    return;
  }
  const double dt = gap_ms * 1e-3;
  const double r_p = cfg_.position_noise_m * cfg_.position_noise_m;
  const double r_a = cfg_.attitude_noise_rad * cfg_.attitude_noise_rad;
  // The gate: the position NIS against the prediction, before anything is changed.
  Axis pred[3];
  double nis = 0.0;
  for (int i = 0; i < 3; ++i) {
    pred[i] = pos_[i];
    predict_axis(pred[i], dt, cfg_.position_jerk_psd);
    const double ip = f.position_m[i] - pred[i].x[0];
    nis = std::max(nis, ip * ip / (pred[i].p[0][0] + r_p));
  }
  last_nis_ = nis;
  const bool outlier = nis > cfg_.innovation_gate;
  if (outlier) ++frames_outlier_;
  outlier_bits_ = static_cast<std::uint16_t>(((outlier_bits_ << 1) | (outlier ? 1u : 0u)) &
                                             ((1u << kDivergenceWindow) - 1u));
  if (outlier && gated_run_ < cfg_.max_gated_run) {
    ++gated_run_;
    ++frames_gated_;
    return;  // not fused: the filter stays at the last measurement
  }
  gated_run_ = 0;
  ++frames_used_;
  bool ok = true;
  for (int i = 0; i < 3; ++i) {
    pos_[i] = pred[i];
    update_axis(pos_[i], f.position_m[i] - pos_[i].x[0], r_p);
    predict_axis(att_[i], dt, cfg_.attitude_jerk_psd);
    update_axis(att_[i], wrap_pi(f.attitude_rad[i] - att_[i].x[0]), r_a);
    att_[i].x[0] = wrap_pi(att_[i].x[0]);
    ok = ok && axis_finite(pos_[i]) && axis_finite(att_[i]);
  }
  if (!ok) {
    ++restarts_;
    start(f);
    return;
  }
  last_ns_ = f.measured_ns;
  ++frames_since_start_;
}

void MocapEstimator::on_command(TimeNs applied_ns, const Control& cmd) noexcept {
  if (cmd_count_ > 0) {
    Command& last = cmds_[(cmd_head_ + cmd_count_ - 1) % kCommandHistory];
    if (applied_ns < last.applied_ns) {
      ++commands_rejected_;
      return;
    }
    if (applied_ns == last.applied_ns) {
      last.u = cmd;
      return;
    }
  }
  if (cmd_count_ == kCommandHistory) {
    cmd_head_ = (cmd_head_ + 1) % kCommandHistory;
    --cmd_count_;
  }
  cmds_[(cmd_head_ + cmd_count_) % kCommandHistory] = Command{applied_ns, cmd};
  ++cmd_count_;
}

bool MocapEstimator::valid(TimeNs now_ns) const noexcept {
  if (!configured_ || !running_ || frames_since_start_ < cfg_.min_frames) return false;
  return static_cast<double>(now_ns - last_ns_) * 1e-6 <= cfg_.stale_timeout_ms;
}

void MocapEstimator::acceleration_m_s2(double out[3]) const noexcept {
  for (int i = 0; i < 3; ++i) out[i] = running_ ? pos_[i].x[2] : 0.0;
}

void MocapEstimator::filtered_state(State* s) const noexcept {
  double euler_rate[3];
  for (int i = 0; i < 3; ++i) {
    (*s)[kPx + i] = pos_[i].x[0];
    (*s)[kVx + i] = pos_[i].x[1];
    (*s)[kRoll + i] = att_[i].x[0];
    euler_rate[i] = att_[i].x[1];
  }
  body_rates_from_euler_rates(att_[0].x[0], att_[1].x[0], euler_rate, &(*s)[kRateP]);
}

void MocapEstimator::predict(TimeNs from_ns, TimeNs to_ns, State* s) const noexcept {
  const double mass = params_.mass_kg, g = params_.gravity_m_s2, k = params_.rate_gain_per_s;
  const double acc[3] = {pos_[0].x[2], pos_[1].x[2], pos_[2].x[2]};
  const auto step_ns = std::max<TimeNs>(1, static_cast<TimeNs>(cfg_.prediction_step_ms * 1e6));

  // Newest command applied at or before from_ns (-1: none yet).
  int j = cmd_count_ - 1;
  while (j >= 0 && command(j).applied_ns > from_ns) --j;

  // d/dt of the state: the analytic model under command u, or kinematic extrapolation without one.
  auto deriv = [&](const double* x, const Control* u, double* xdot) {
    if (u != nullptr) {
      const double rate_cmd[3] = {(*u)[kCmdP], (*u)[kCmdQ], (*u)[kCmdR]};
      rigid_body_derivative<double>(x, rate_cmd, static_cast<double>((*u)[kThrust]), mass, g, k,
                                    nullptr, xdot);
      return;
    }
    const SinCos3<double> sc = sincos3(x[kRoll], x[kPitch], x[kYaw]);
    for (int i = 0; i < 3; ++i) {
      xdot[kPx + i] = x[kVx + i];
      xdot[kVx + i] = acc[i];
      xdot[kRateP + i] = 0.0;
    }
    euler_rates(sc, x[kRateP], x[kRateQ], x[kRateR], &xdot[kRoll]);
  };

  TimeNs t = from_ns;
  while (t < to_ns) {
    const Control* u = j >= 0 ? &command(j).u : nullptr;
    TimeNs seg_end = to_ns;
    if (j + 1 < cmd_count_) seg_end = std::min(seg_end, command(j + 1).applied_ns);
    while (t < seg_end) {
      const TimeNs h_ns = std::min(step_ns, seg_end - t);
      const double h = static_cast<double>(h_ns) * 1e-9;
      double k1[kStateDim], k2[kStateDim], k3[kStateDim], k4[kStateDim], tmp[kStateDim];
      deriv(s->v, u, k1);
      for (int i = 0; i < kStateDim; ++i) tmp[i] = s->v[i] + 0.5 * h * k1[i];
      deriv(tmp, u, k2);
      for (int i = 0; i < kStateDim; ++i) tmp[i] = s->v[i] + 0.5 * h * k2[i];
      deriv(tmp, u, k3);
      for (int i = 0; i < kStateDim; ++i) tmp[i] = s->v[i] + h * k3[i];
      deriv(tmp, u, k4);
      for (int i = 0; i < kStateDim; ++i)
        s->v[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
      t += h_ns;
    }
    ++j;
  }
}

bool MocapEstimator::estimate_at(const TimeNs* times_ns, int n, State* out) const noexcept {
  if (!configured_ || !running_ || out == nullptr || times_ns == nullptr || n < 0 ||
      n > kMaxInstants)
    return false;
  int order[kMaxInstants];
  for (int i = 0; i < n; ++i) order[i] = i;
  std::sort(order, order + n, [&](int a, int b) { return times_ns[a] < times_ns[b]; });
  State s;
  filtered_state(&s);
  const TimeNs end = last_ns_ + static_cast<TimeNs>(cfg_.stale_timeout_ms * 1e6);
  TimeNs t = last_ns_;
  for (int k = 0; k < n; ++k) {
    const TimeNs to = std::min(times_ns[order[k]], end);
    if (cfg_.compensate_latency && to > t) {
      predict(t, to, &s);
      t = to;
    }
    State o = s;
    for (int i = kRoll; i <= kYaw; ++i) o[i] = wrap_pi(o[i]);
    out[order[k]] = o;
  }
  return true;
}

bool MocapEstimator::estimate(TimeNs now_ns, State* out) const noexcept {
  return estimate_at(&now_ns, 1, out) && valid(now_ns);
}

}  // namespace pi2rh
