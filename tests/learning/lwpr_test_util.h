// Helpers shared by the LWPR tests: models, training streams, files.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "learning/lwpr.h"

namespace pi2rh::test {

inline Lwpr make_model(const LwprConfig& c) {
  Lwpr m;
  std::string err;
  REQUIRE_MESSAGE(m.configure(c, &err) == Status::kOk, err);
  return m;
}

// The cross function of the reference examples (lwpr.md §7):
// f(x1, x2) = max(exp(-10 x1^2), exp(-50 x2^2), 1.25 exp(-5 (x1^2 + x2^2))).
inline double cross_function(double x1, double x2) {
  return std::max({std::exp(-10.0 * x1 * x1), std::exp(-50.0 * x2 * x2),
                   1.25 * std::exp(-5.0 * (x1 * x1 + x2 * x2))});
}

inline LwprConfig cross_config() {
  LwprConfig c;
  c.n_in = 2;
  c.init_D_spherical = 50.0;
  c.init_alpha = 250.0;
  c.w_gen = 0.2;
  return c;
}

// Trains on the cross function with uniform noise; n_out outputs y_k = f + 10 k.
inline void train_cross(Lwpr& m, int n, std::uint64_t seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> y(static_cast<std::size_t>(m.n_out()));
  for (int i = 0; i < n; ++i) {
    const double x[2] = {u(g), u(g)};
    const double f = cross_function(x[0], x[1]) + 0.05 * u(g);
    for (std::size_t k = 0; k < y.size(); ++k) y[k] = f + 10.0 * static_cast<double>(k);
    REQUIRE(m.update(x, y) == Status::kOk);
  }
}

inline std::vector<std::vector<double>> random_points(int n, int dim, double lo, double hi,
                                                      std::uint64_t seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  std::vector<std::vector<double>> pts(static_cast<std::size_t>(n),
                                       std::vector<double>(static_cast<std::size_t>(dim)));
  for (auto& p : pts) {
    for (double& v : p) v = u(g);
  }
  return pts;
}

inline bool same_bits(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

// Quadrotor-like data (as the speed benchmark): roll, pitch, yaw, thrust -> accelerations.
inline void train_quad(Lwpr& m, int n, std::uint64_t seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> ua(-0.5, 0.5), uf(0.15, 0.55);
  for (int i = 0; i < n; ++i) {
    const double phi = ua(g), th = ua(g), psi = ua(g), f = uf(g);
    const double x[4] = {phi, th, psi, f};
    const double a = f / 0.033;
    const double y[3] = {
        a * (std::cos(phi) * std::sin(th) * std::cos(psi) + std::sin(phi) * std::sin(psi)),
        a * (std::cos(phi) * std::sin(th) * std::sin(psi) - std::sin(phi) * std::cos(psi)),
        a * std::cos(phi) * std::cos(th) - 9.81};
    REQUIRE(m.update(x, y) == Status::kOk);
  }
}

inline LwprConfig quad_config() {
  LwprConfig c;
  c.n_in = 4;
  c.n_out = 3;
  c.norm_in = {0.5, 0.5, 0.5, 0.2};
  c.norm_out = {5.0, 5.0, 2.0};
  c.init_D_spherical = 1.0;
  c.penalty = 0.02;
  c.w_gen = 0.1;
  return c;
}

inline std::filesystem::path temp_path(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("pi2rh_lwpr_test_" + std::to_string(::getpid()) + "_" + name);
}

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const LwprFileError& e) {
    return e.what();
  }
  return "";
}

}  // namespace pi2rh::test
