// One counting allocator for every test that proves a real-time path allocates nothing. It counts
// every heap allocation of the process, from any thread: all eight forms of global operator new /
// new[] (plain, nothrow, align_val_t, align_val_t + nothrow) and malloc, calloc, realloc,
// aligned_alloc, posix_memalign, memalign, valloc and pvalloc.
//   - glibc build: alloc_counter.cc replaces those functions and forwards them to glibc's
//     __libc_malloc / __libc_calloc / __libc_realloc / __libc_memalign / __libc_free.
//   - AddressSanitizer build (PI2RH_SANITIZE): ASan owns malloc and operator new, so nothing is
//     replaced; a hook installed with __sanitizer_install_malloc_and_free_hooks counts every
//     allocation ASan's allocator makes (operator new included).
// Link the CMake target pi2rh_test_alloc_counter (tests/common/CMakeLists.txt) into the test.
#pragma once

namespace pi2rh::test {

// Heap allocations made so far by the whole process.
long allocations();

}  // namespace pi2rh::test
