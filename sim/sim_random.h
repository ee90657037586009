// Deterministic random numbers for the simulators. std::mt19937_64's output sequence is fixed by
// the C++ standard and the normal deviate is computed here (Box-Muller), so a seed gives the same
// run with any standard library, unlike std::normal_distribution. Each consumer takes its own
// stream id so that switching one effect on does not shift another effect's draws. No allocation.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

namespace pi2rh {

// SplitMix64 finaliser (Steele, Lea & Flood 2014): turns (seed, stream) into a well-mixed seed.
constexpr std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t stream) {
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ULL * (stream + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

class SimRng {
 public:
  void seed(std::uint64_t seed, std::uint64_t stream) {
    gen_.seed(mix_seed(seed, stream));
    has_spare_ = false;
  }

  // Uniform on [0, 1), 53 random bits.
  double uniform() noexcept { return static_cast<double>(gen_() >> 11) * 0x1.0p-53; }

  // Standard normal.
  double normal() noexcept {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - uniform();  // (0, 1]: log stays finite
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double a = 6.283185307179586 * u2;
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }

 private:
  std::mt19937_64 gen_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace pi2rh
