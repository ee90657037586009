// Helpers for reading YAML config files with messages that name the file, the key and what is
// wrong (ConfigError). Shared by the config readers of apps/ (config_io.cc, station_config.cc).
// Set-up code: allocates and throws.
#pragma once

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>
#include <string>

#include <yaml-cpp/yaml.h>

#include "apps/config_io.h"

namespace pi2rh::yaml {

[[noreturn]] inline void fail(const std::string& path, const std::string& what) {
  throw ConfigError(path + ": " + what);
}

inline YAML::Node load_file(const std::string& path) {
  if (!std::filesystem::exists(path)) fail(path, "file not found");
  try {
    YAML::Node n = YAML::LoadFile(path);
    if (!n.IsMap()) fail(path, "expected a mapping at the top level");
    return n;
  } catch (const YAML::Exception& e) {
    fail(path, std::string("malformed YAML: ") + e.what());
  }
}

template <typename T>
T get(const std::string& path, const YAML::Node& n, const std::string& key) {
  try {
    return n.as<T>();
  } catch (const YAML::Exception&) {
    std::ostringstream m;
    m << "key '" << key << "' (line " << n.Mark().line + 1 << ") has the wrong type";
    fail(path, m.str());
  }
}

// A number in [lo, hi]: finite as a double and as the float it becomes (1e39 passes the first test
// and is inf as a float), and inside the physically meaningful range the caller states.
inline double number_in(const std::string& path, const YAML::Node& n, const std::string& key,
                        double lo, double hi) {
  const double v = get<double>(path, n, key);
  if (!std::isfinite(v) || !(v >= lo && v <= hi)) {
    std::ostringstream m;
    m << "key '" << key << "' must be in [" << lo << ", " << hi << "] (got " << v << ")";
    fail(path, m.str());
  }
  return v;
}

inline float float_in(const std::string& path, const YAML::Node& n, const std::string& key,
                      double lo, double hi) {
  return static_cast<float>(number_in(path, n, key, lo, hi));
}

// Any number a float holds; the cores' validate() applies the physical ranges.
inline constexpr double kFloatMax = 3.0e38;

inline void check_keys(const std::string& path, const YAML::Node& n,
                       const std::set<std::string>& allowed, const std::string& where) {
  if (!n.IsMap())
    fail(path, (where.empty() ? std::string("the file") : where) + " must be a mapping");
  for (const auto& kv : n) {
    if (!kv.first.IsScalar())
      fail(path, "a key " + (where.empty() ? "" : "in " + where + " ") + "is not a name");
    const std::string k = kv.first.as<std::string>();
    if (!allowed.count(k))
      fail(path, "unknown key '" + k + "'" + (where.empty() ? "" : " in " + where));
  }
}

inline void read_pair(const std::string& path, const YAML::Node& n, const std::string& key,
                      float* lo, float* hi) {
  if (!n.IsSequence() || n.size() != 2) fail(path, "key '" + key + "' must be [min, max]");
  *lo = float_in(path, n[0], key, -kFloatMax, kFloatMax);
  *hi = float_in(path, n[1], key, -kFloatMax, kFloatMax);
  if (!(*lo < *hi)) fail(path, "key '" + key + "' must have min < max");
}

inline float any_float(const std::string& path, const YAML::Node& n, const std::string& key) {
  return float_in(path, n, key, -kFloatMax, kFloatMax);
}

// Runs a reader; any YAML error it meets (a sequence where a number belongs, a key that is not a
// name) becomes a ConfigError naming the file, never a YAML exception.
template <class Fn>
auto guarded(const std::string& path, Fn fn) {
  const YAML::Node root = load_file(path);
  try {
    return fn(root);
  } catch (const YAML::Exception& e) {
    fail(path, std::string("unexpected YAML structure: ") + e.what());
  }
}

}  // namespace pi2rh::yaml
