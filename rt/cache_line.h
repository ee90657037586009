// Destructive-interference size for padding shared counters and slots apart. It is 64 on x86-64
// (and the usual AArch64 parts); std::hardware_destructive_interference_size would say so but
// warns under GCC when used in headers (-Winterference-size), so it is spelled out.
#pragma once

#include <cstddef>

namespace pi2rh::rt {
inline constexpr std::size_t kCacheLine = 64;
}  // namespace pi2rh::rt
