// A minimal counting global operator new for rt_realtime_test (replacement functions in
// alloc_hook.cc, a translation unit of their own so that no call site inlines them).
#pragma once

namespace pi2rh::rt::test {
long global_news();  // operator new / new[] calls so far, all threads
}  // namespace pi2rh::rt::test
