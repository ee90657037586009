// Replaced global operator new for the learning and model tests (add alloc_probe.cc to the test
// executable): counts calls and bytes of every form (plain, array, nothrow, aligned, aligned
// nothrow), remembers the largest single request, and refuses any single request above
// kRefuseBytes with std::bad_alloc, so that a test of a crafted file that would make a reader
// allocate gigabytes fails quickly instead of exhausting memory. malloc() itself is not counted.
#pragma once

#include <cstddef>

namespace pi2rh::test {

inline constexpr std::size_t kRefuseBytes = std::size_t{256} << 20;

struct AllocStats {
  long calls = 0;
  std::size_t bytes = 0;    // sum of requested sizes
  std::size_t largest = 0;  // largest single request, refused ones included
  long refused = 0;
};

AllocStats alloc_stats();
// Difference of two snapshots (largest: that of `after` if it grew, else 0).
AllocStats alloc_since(const AllocStats& before);

}  // namespace pi2rh::test
