// The flight arena's collision geometry, shared by the truth simulator (which ends a trial on
// contact) and the cost (whose crash indicator must see the same walls, floor and poles).
// Obstacles are vertical poles (infinite cylinders) at (x, y) with a radius; the vehicle is a
// sphere of radius vehicle_radius_m. Plain arrays: this struct is copied to the GPU.
#pragma once

#include <type_traits>

#include "core/hd.h"

namespace pi2rh {

inline constexpr int kMaxObstacles = 8;

enum class Contact : int { kNone = 0, kObstacle, kFloor, kLeftArena };

struct Arena {
  float x_min_m = -2.5f, x_max_m = 2.5f;
  float y_min_m = -2.5f, y_max_m = 2.5f;
  float z_max_m = 2.5f;  // ceiling (treated as leaving the arena)
  float floor_z_m = 0.0f;
  float vehicle_radius_m =
      0.05f;  // Crazyflie 2.1 is 92 mm motor to motor (crazyflie-protocol.md §11)
  int n_obstacles = 0;
  float obs_x_m[kMaxObstacles] = {};
  float obs_y_m[kMaxObstacles] = {};
  float obs_radius_m[kMaxObstacles] = {};
};
static_assert(std::is_trivially_copyable_v<Arena>);

// What the vehicle at position (x, y, z) touches, if anything. Obstacles take precedence.
template <typename T>
PI2RH_HD Contact arena_contact(const Arena& a, T x, T y, T z) {
  const T r = static_cast<T>(a.vehicle_radius_m);
  for (int i = 0; i < a.n_obstacles; ++i) {
    const T dx = x - static_cast<T>(a.obs_x_m[i]);
    const T dy = y - static_cast<T>(a.obs_y_m[i]);
    const T rr = static_cast<T>(a.obs_radius_m[i]) + r;
    if (dx * dx + dy * dy < rr * rr) return Contact::kObstacle;
  }
  if (z - r < static_cast<T>(a.floor_z_m)) return Contact::kFloor;
  if (x < static_cast<T>(a.x_min_m) || x > static_cast<T>(a.x_max_m) ||
      y < static_cast<T>(a.y_min_m) || y > static_cast<T>(a.y_max_m) ||
      z > static_cast<T>(a.z_max_m)) {
    return Contact::kLeftArena;
  }
  return Contact::kNone;
}

// Branch-free "touches anything" for rollouts (vectorizes across rollouts); agrees with
// arena_contact(...) != Contact::kNone. kActiveOnly (GPU threads) loops over the active obstacles
// only, with the same result.
template <typename T, bool kActiveOnly = false>
PI2RH_HD bool arena_hit(const Arena& a, T x, T y, T z) {
  const T r = static_cast<T>(a.vehicle_radius_m);
  bool hit = (z - r < static_cast<T>(a.floor_z_m)) | (x < static_cast<T>(a.x_min_m)) |
             (x > static_cast<T>(a.x_max_m)) | (y < static_cast<T>(a.y_min_m)) |
             (y > static_cast<T>(a.y_max_m)) | (z > static_cast<T>(a.z_max_m));
  if constexpr (kActiveOnly) {
    for (int i = 0; i < a.n_obstacles; ++i) {
      const T dx = x - static_cast<T>(a.obs_x_m[i]);
      const T dy = y - static_cast<T>(a.obs_y_m[i]);
      const T rr = static_cast<T>(a.obs_radius_m[i]) + r;
      hit = hit | (dx * dx + dy * dy < rr * rr);
    }
  } else {
    PI2RH_UNROLL
    for (int i = 0; i < kMaxObstacles; ++i) {  // fixed trip count: unrolls, then vectorizes
      const T dx = x - static_cast<T>(a.obs_x_m[i]);
      const T dy = y - static_cast<T>(a.obs_y_m[i]);
      const T rr = static_cast<T>(a.obs_radius_m[i]) + r;
      hit = hit | ((i < a.n_obstacles) & (dx * dx + dy * dy < rr * rr));
    }
  }
  return hit;
}

// Identifier form for files (CSV, JSON): none, obstacle, floor, left_arena.
inline const char* contact_id(Contact c) {
  switch (c) {
    case Contact::kNone: return "none";
    case Contact::kObstacle: return "obstacle";
    case Contact::kFloor: return "floor";
    case Contact::kLeftArena: return "left_arena";
  }
  return "?";
}

inline const char* to_string(Contact c) {
  switch (c) {
    case Contact::kNone: return "none";
    case Contact::kObstacle: return "obstacle";
    case Contact::kFloor: return "floor";
    case Contact::kLeftArena: return "left arena";
  }
  return "?";
}

}  // namespace pi2rh
