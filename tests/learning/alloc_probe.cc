#include "tests/learning/alloc_probe.h"

#include <atomic>
#include <cstdlib>
#include <new>

// GCC 12 flags free() inside a replaced operator delete once both are inlined
// (-Wmismatched-new-delete); the pairing is correct: every replaced operator new uses malloc or
// aligned_alloc, both released by free().
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace {

std::atomic<long> g_calls{0}, g_refused{0};
std::atomic<std::size_t> g_bytes{0}, g_largest{0};

// Records the request; false when it must be refused.
bool record(std::size_t n) {
  g_calls.fetch_add(1, std::memory_order_relaxed);
  g_bytes.fetch_add(n, std::memory_order_relaxed);
  std::size_t prev = g_largest.load(std::memory_order_relaxed);
  while (n > prev && !g_largest.compare_exchange_weak(prev, n, std::memory_order_relaxed)) {
  }
  if (n > pi2rh::test::kRefuseBytes) {
    g_refused.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  return true;
}

void* plain(std::size_t n) noexcept { return record(n) ? std::malloc(n == 0 ? 1 : n) : nullptr; }

void* aligned(std::size_t n, std::align_val_t al) noexcept {
  if (!record(n)) return nullptr;
  const std::size_t a = static_cast<std::size_t>(al);
  const std::size_t rounded = (n + a - 1) / a * a;  // aligned_alloc wants a multiple of a
  return std::aligned_alloc(a, rounded == 0 ? a : rounded);
}

}  // namespace

pi2rh::test::AllocStats pi2rh::test::alloc_stats() {
  return {g_calls.load(), g_bytes.load(), g_largest.load(), g_refused.load()};
}

pi2rh::test::AllocStats pi2rh::test::alloc_since(const AllocStats& before) {
  const AllocStats now = alloc_stats();
  return {now.calls - before.calls, now.bytes - before.bytes,
          now.largest > before.largest ? now.largest : 0, now.refused - before.refused};
}

void* operator new(std::size_t n) {
  if (void* p = plain(n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  if (void* p = plain(n)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return plain(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return plain(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  if (void* p = aligned(n, a)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) {
  if (void* p = aligned(n, a)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return aligned(n, a);
}
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return aligned(n, a);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
