// Per-thread allocation counting for the pipeline's real-time test. The hook replaces malloc,
// calloc, realloc and the aligned forms for the whole test executable (glibc "Replacing malloc":
// each forwards to glibc's own __libc_* entry, so the allocator stays glibc's); operator new
// reaches them through libstdc++. A thread that called count_allocations_into(&c) has every
// allocation it makes from then on added to c; other threads are not counted.
#pragma once

#include <atomic>

namespace pi2rh::test {

void count_allocations_into(std::atomic<long>* counter) noexcept;

}  // namespace pi2rh::test
