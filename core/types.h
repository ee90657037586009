// Shared value types. Frames and units (DESIGN.md): world z up, metres; body x forward, y left,
// z up; attitude roll phi, pitch theta, yaw psi (Z-Y-X), radians; body rates rad/s.
// State x = (p 3, v 3, phi theta psi 3, body rates pqr 3); control u = (desired body rates 3 in
// rad/s, collective thrust in N). All types here are trivially copyable so they can travel through
// lock-free channels and to the GPU.
#pragma once

#include <array>
#include <type_traits>

#include "core/time.h"

namespace pi2rh {

inline constexpr int kStateDim = 12;
inline constexpr int kControlDim = 4;
// Longest plan any optimizer may produce; fixes Plan's size so it is trivially copyable.
inline constexpr int kMaxHorizon = 128;

// Indices into a state vector.
enum StateIndex : int {
  kPx = 0,
  kPy,
  kPz,
  kVx,
  kVy,
  kVz,
  kRoll,
  kPitch,
  kYaw,
  kRateP,
  kRateQ,
  kRateR,
};

// Indices into a control vector.
enum ControlIndex : int { kCmdP = 0, kCmdQ, kCmdR, kThrust };

template <typename T>
struct StateT {
  T v[kStateDim] = {};
  T& operator[](int i) { return v[i]; }
  const T& operator[](int i) const { return v[i]; }
};
using State = StateT<double>;  // estimation and truth
using StateF = StateT<float>;  // rollouts

struct Control {
  float v[kControlDim] = {};
  float& operator[](int i) { return v[i]; }
  const float& operator[](int i) const { return v[i]; }
};

// A control sequence: u[i] applies over [t0_ns + i*dt_ns, t0_ns + (i+1)*dt_ns).
struct Plan {
  TimeNs t0_ns = 0;
  TimeNs dt_ns = 20 * 1'000'000;
  int steps = 0;
  Control u[kMaxHorizon] = {};

  // The control for time t_ns (zero-order hold); holds the last control past the end.
  // Requires steps >= 1.
  const Control& at(TimeNs t_ns) const {
    TimeNs i = t_ns <= t0_ns ? 0 : (t_ns - t0_ns) / dt_ns;
    if (i >= steps) i = steps - 1;
    return u[i];
  }
};

// A value with when it was measured (the physical instant it describes) and when it was produced
// (when the producing stage finished), both on the same clock.
template <typename T>
struct Stamped {
  T value{};
  TimeNs measured_ns = 0;
  TimeNs produced_ns = 0;
};

template <typename T>
StateT<float> to_float(const StateT<T>& s) {
  StateT<float> r;
  for (int i = 0; i < kStateDim; ++i) r.v[i] = static_cast<float>(s.v[i]);
  return r;
}

static_assert(std::is_trivially_copyable_v<State>);
static_assert(std::is_trivially_copyable_v<StateF>);
static_assert(std::is_trivially_copyable_v<Control>);
static_assert(std::is_trivially_copyable_v<Plan>);
static_assert(std::is_trivially_copyable_v<Stamped<Plan>>);

}  // namespace pi2rh
