// Rigid-body kinematics shared by every model and by the truth simulator:
// Z-Y-X Euler angles driven by body rates, and thrust along body z.
// Host/device, templated on the scalar (float in rollouts, double in the simulator).
#pragma once

#include <cmath>

#include "core/fast_math.h"
#include "core/hd.h"
#include "core/types.h"

namespace pi2rh {

template <typename T>
struct SinCos3 {
  T sphi, cphi, sth, cth, spsi, cpsi;
};

// float: the vectorizable polynomials of core/fast_math.h; double: libm.
template <typename T>
PI2RH_HD SinCos3<T> sincos3(T phi, T theta, T psi) {
  SinCos3<T> s;
  sincos_any(phi, &s.sphi, &s.cphi);
  sincos_any(theta, &s.sth, &s.cth);
  sincos_any(psi, &s.spsi, &s.cpsi);
  return s;
}

// World-frame direction of body z (third column of R = Rz(psi) Ry(theta) Rx(phi)).
template <typename T>
PI2RH_HD void body_z_world(const SinCos3<T>& s, T out[3]) {
  out[0] = s.cpsi * s.sth * s.cphi + s.spsi * s.sphi;
  out[1] = s.spsi * s.sth * s.cphi - s.cpsi * s.sphi;
  out[2] = s.cth * s.cphi;
}

// Euler-angle rates from body rates (p, q, r). Singular at theta = ±pi/2; callers keep |theta|
// below that (the cost and the limits make it unreachable in practice).
template <typename T>
PI2RH_HD void euler_rates(const SinCos3<T>& s, T p, T q, T r, T out[3]) {
  const T inv_cth = T(1) / s.cth;
  const T tth = s.sth * inv_cth;
  out[0] = p + (s.sphi * q + s.cphi * r) * tth;
  out[1] = s.cphi * q - s.sphi * r;
  out[2] = (s.sphi * q + s.cphi * r) * inv_cth;
}

// R = Rz(psi) Ry(theta) Rx(phi), row-major.
template <typename T>
PI2RH_HD void rotation_matrix(const SinCos3<T>& s, T r[3][3]) {
  r[0][0] = s.cpsi * s.cth;
  r[1][0] = s.spsi * s.cth;
  r[2][0] = -s.sth;
  r[0][1] = s.cpsi * s.sth * s.sphi - s.spsi * s.cphi;
  r[1][1] = s.spsi * s.sth * s.sphi + s.cpsi * s.cphi;
  r[2][1] = s.cth * s.sphi;
  r[0][2] = s.cpsi * s.sth * s.cphi + s.spsi * s.sphi;
  r[1][2] = s.spsi * s.sth * s.cphi - s.cpsi * s.sphi;
  r[2][2] = s.cth * s.cphi;
}

// Rotate a world-frame vector into the body frame: R^T w.
template <typename T>
PI2RH_HD void world_to_body(const SinCos3<T>& s, const T w[3], T b[3]) {
  T r[3][3];
  rotation_matrix(s, r);
  for (int i = 0; i < 3; ++i) b[i] = r[0][i] * w[0] + r[1][i] * w[1] + r[2][i] * w[2];
}

// Rotate a body-frame vector into the world frame: R b.
template <typename T>
PI2RH_HD void body_to_world(const SinCos3<T>& s, const T b[3], T w[3]) {
  T r[3][3];
  rotation_matrix(s, r);
  for (int i = 0; i < 3; ++i) w[i] = r[i][0] * b[0] + r[i][1] * b[1] + r[i][2] * b[2];
}

// Rigid-body state derivative with a first-order rate response toward rate_cmd and collective
// thrust thrust_n along body z: m a = R e3 F - m g e3 + f_ext. f_ext (world frame, N) may be null.
template <typename T>
PI2RH_HD void rigid_body_derivative(const T x[kStateDim], const T rate_cmd[3], T thrust_n,
                                    T mass_kg, T gravity, T rate_gain, const T* f_ext,
                                    T xdot[kStateDim]) {
  const SinCos3<T> s = sincos3(x[kRoll], x[kPitch], x[kYaw]);
  T bz[3];
  body_z_world(s, bz);
  const T a = thrust_n / mass_kg;
  xdot[kPx] = x[kVx];
  xdot[kPy] = x[kVy];
  xdot[kPz] = x[kVz];
  xdot[kVx] = a * bz[0];
  xdot[kVy] = a * bz[1];
  xdot[kVz] = a * bz[2] - gravity;
  if (f_ext != nullptr) {
    xdot[kVx] += f_ext[0] / mass_kg;
    xdot[kVy] += f_ext[1] / mass_kg;
    xdot[kVz] += f_ext[2] / mass_kg;
  }
  euler_rates(s, x[kRateP], x[kRateQ], x[kRateR], &xdot[kRoll]);
  xdot[kRateP] = rate_gain * (rate_cmd[0] - x[kRateP]);
  xdot[kRateQ] = rate_gain * (rate_cmd[1] - x[kRateQ]);
  xdot[kRateR] = rate_gain * (rate_cmd[2] - x[kRateR]);
}

}  // namespace pi2rh
