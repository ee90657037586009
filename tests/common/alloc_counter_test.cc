// The shared counting allocator sees every allocation form exactly once (a counter that missed a
// form would let a "never allocates" test pass on code that allocates through that form).
#include "tests/common/alloc_counter.h"

#include <malloc.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <thread>

#include <doctest/doctest.h>

namespace pi2rh::test {
namespace {

// A volatile sink so the compiler cannot elide an allocation/free pair.
void* volatile g_sink = nullptr;
void escape(void* p) { g_sink = p; }

template <class F>
long allocations_during(F&& f) {
  const long before = allocations();
  f();
  return allocations() - before;
}

constexpr std::align_val_t kAlign{128};  // over-aligned: the align_val_t forms

TEST_CASE("the counter sees each form of operator new exactly once") {
  // clang-format off
  CHECK(allocations_during([] { void* p = ::operator new(24); escape(p); ::operator delete(p); }) == 1);
  CHECK(allocations_during([] { void* p = ::operator new[](24); escape(p); ::operator delete[](p); }) == 1);
  CHECK(allocations_during([] { void* p = ::operator new(24, std::nothrow); escape(p); ::operator delete(p); }) == 1);
  CHECK(allocations_during([] { void* p = ::operator new[](24, std::nothrow); escape(p); ::operator delete[](p); }) == 1);
  CHECK(allocations_during([] { void* p = ::operator new(24, kAlign); escape(p); ::operator delete(p, kAlign); }) == 1);
  CHECK(allocations_during([] { void* p = ::operator new[](24, kAlign); escape(p); ::operator delete[](p, kAlign); }) == 1);
  CHECK(allocations_during([] { void* p = ::operator new(24, kAlign, std::nothrow); escape(p); ::operator delete(p, kAlign); }) == 1);
  CHECK(allocations_during([] { void* p = ::operator new[](24, kAlign, std::nothrow); escape(p); ::operator delete[](p, kAlign); }) == 1);
  // clang-format on
  // New-expressions of an over-aligned type pick the aligned forms themselves.
  struct alignas(128) Big {
    char c[128];
  };
  CHECK(allocations_during([] {
          Big* b = new Big;
          escape(b);
          delete b;
        }) == 1);
  CHECK(allocations_during([] {
          Big* b = new (std::nothrow) Big[3];
          escape(b);
          delete[] b;
        }) == 1);
}

TEST_CASE("the counter sees malloc, calloc, realloc and the aligned C allocators exactly once") {
  CHECK(allocations_during([] {
          void* p = std::malloc(40);
          escape(p);
          std::free(p);
        }) == 1);
  CHECK(allocations_during([] {
          void* p = std::calloc(5, 8);
          escape(p);
          std::free(p);
        }) == 1);
  void* grow = std::malloc(8);
  escape(grow);
  CHECK(allocations_during([&] {
          grow = std::realloc(grow, 4096);
          escape(grow);
        }) == 1);
  std::free(grow);
  CHECK(allocations_during([] {
          void* p = std::aligned_alloc(64, 128);
          escape(p);
          std::free(p);
        }) == 1);
  CHECK(allocations_during([] {
          void* p = nullptr;
          REQUIRE(posix_memalign(&p, 64, 100) == 0);
          escape(p);
          std::free(p);
        }) == 1);
  CHECK(allocations_during([] {
          void* p = memalign(64, 100);
          escape(p);
          std::free(p);
        }) == 1);
  CHECK(allocations_during([] {
          void* p = valloc(100);
          escape(p);
          std::free(p);
        }) == 1);
}

TEST_CASE("the counter sees allocations made on another thread") {
  // Thread start-up and exit stay outside the count: the worker signals once it runs and waits
  // to be told to exit.
  std::atomic<int> stage{0};
  auto wait_for = [&](int s) {
    while (stage.load() != s) std::this_thread::yield();
  };
  std::thread worker([&] {
    stage.store(1);
    wait_for(2);
    void* p = std::malloc(40);
    escape(p);
    std::free(p);
    stage.store(3);
    wait_for(4);
  });
  wait_for(1);
  const long before = allocations();
  stage.store(2);
  wait_for(3);
  const long during = allocations() - before;
  stage.store(4);
  worker.join();
  CHECK(during == 1);
}

}  // namespace
}  // namespace pi2rh::test
