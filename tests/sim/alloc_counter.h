// Counts global operator new calls, to prove that real-time paths do not allocate. Replaces the
// global allocation functions: include from exactly one source file of a test executable.
#pragma once

#include <atomic>
#include <cstdlib>
#include <new>

namespace pi2rh::test {
inline std::atomic<long> g_allocations{0};
inline long allocations() { return g_allocations.load(std::memory_order_relaxed); }
}  // namespace pi2rh::test

void* operator new(std::size_t n) {
  pi2rh::test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
