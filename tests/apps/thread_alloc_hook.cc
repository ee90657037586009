#include "tests/apps/thread_alloc_hook.h"

#include <cerrno>
#include <cstddef>

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);
}

namespace {
// initial-exec: the TLS slot exists before any allocation of the thread, and reading it never
// allocates (a dynamic TLS access could call malloc itself).
__attribute__((tls_model("initial-exec"))) thread_local std::atomic<long>* t_counter = nullptr;

inline void count() noexcept {
  if (t_counter != nullptr) t_counter->fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

void pi2rh::test::count_allocations_into(std::atomic<long>* counter) noexcept {
  t_counter = counter;
}

extern "C" {
void* malloc(std::size_t n) {
  count();
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) {
  count();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) {
  count();
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
void* memalign(std::size_t align, std::size_t n) {
  count();
  return __libc_memalign(align, n);
}
void* aligned_alloc(std::size_t align, std::size_t n) {
  count();
  return __libc_memalign(align, n);
}
int posix_memalign(void** out, std::size_t align, std::size_t n) {
  count();
  if (align % sizeof(void*) != 0 || (align & (align - 1)) != 0) return EINVAL;
  void* p = __libc_memalign(align, n);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
}
