// Counts global operator new calls, to prove that real-time paths do not allocate. The replacement
// allocation functions live in alloc_counter.cc: add that file to the test executable's sources.
#pragma once

namespace pi2rh::test {
long allocations();
}  // namespace pi2rh::test
