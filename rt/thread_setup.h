// Real-time set-up of the process and of each real-time thread, checked after the fact.
//
// Sequence (reference/realtime.md §1.2, after ROS 2 rttest `lock_and_prefault_dynamic` and
// realtime_tools `lock_memory()`): once per process, before any real-time thread starts,
// apply_process_memory() turns off malloc trimming and mmap (mallopt M_TRIM_THRESHOLD = -1,
// M_MMAP_MAX = 0), calls mlockall(MCL_CURRENT | MCL_FUTURE), then mallocs a heap pool, writes one
// byte per page and frees it, so later set-up allocations reuse locked, faulted memory. Then each
// real-time thread calls apply_thread() on itself: it prefaults a stack region (rttest
// `prefault_stack`), sets SCHED_FIFO (pthread_setschedparam) and pins itself
// (pthread_setaffinity_np). Pin a thread after it has spawned its helpers, or give the helpers
// their own settings: threads inherit the creator's affinity (realtime_tools
// `set_thread_affinity` doc, realtime.md §1.4).
//
// Every item is read back after it is applied (policy and priority with pthread_getschedparam,
// the CPU set with pthread_getaffinity_np, the lock with /proc/self/status VmLck, the prefaulted
// memory by touching it again and counting minor faults with getrusage(RUSAGE_THREAD)) and lands
// in an RtReport with one human-readable message per item. Lacking permission (EPERM, or
// RLIMIT_MEMLOCK too low) is an outcome, not an error: the shells decide with decide_start().
// Sanitizer builds report the memory lock as failed without trying it (their shadow memory is
// terabytes of reserved address space). Without CAP_IPC_LOCK and with a finite RLIMIT_MEMLOCK the
// lock is not tried either (kNoPermission): mlockall(MCL_FUTURE) would succeed while the process
// is small and then fail every later allocation past the limit.
//
// glibc gives threads other than the main one their own malloc arenas, which the heap pool does
// not cover; real-time threads must therefore not allocate after start-up at all (they do not).
// With MCL_FUTURE every thread created later has its whole stack (8 MiB by default) locked and
// resident: give real-time threads a smaller stack where there are many (realtime.md §1.2).
//
// Real-time contract: none of this is real-time code. It allocates (messages), reads /proc and
// may take milliseconds (prefaulting); call it during start-up only. Not async-signal-safe.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace pi2rh::rt {

// Highest SCHED_FIFO priority we accept. PREEMPT_RT IRQ threads run at 50, and Red Hat's RT
// tuning guide says threads above 89 must run only very short code paths (realtime.md §1.3).
inline constexpr int kMaxFifoPriority = 89;

struct RtConfig {
  // Process-wide (apply_process_memory).
  bool lock_memory = true;                     // mlockall(MCL_CURRENT | MCL_FUTURE)
  std::size_t prefault_heap_bytes = 64 << 20;  // heap pool touched once; 0 = none
  // Per thread (apply_thread, on the calling thread).
  int fifo_priority = 0;                 // 1..kMaxFifoPriority = SCHED_FIFO; 0 = leave as is
  std::vector<int> cpus;                 // CPU ids to pin to; empty = leave as is
  std::size_t prefault_stack_bytes = 0;  // bytes of this thread's stack touched once; 0 = none
};

// An empty string when the config is usable, else one line saying what is wrong.
std::string validate(const RtConfig& c);

enum class RtItem {
  kMallocTuning,
  kMemoryLock,
  kHeapPrefault,
  kStackPrefault,
  kScheduling,
  kAffinity
};
enum class RtOutcome {
  kOk,            // applied and read back as requested
  kNoPermission,  // the process may not do it here (EPERM; RLIMIT_MEMLOCK / RLIMIT_RTPRIO)
  kFailed,        // any other failure, or the read-back disagrees with the request
};

std::string_view to_string(RtItem i);
std::string_view to_string(RtOutcome o);

struct RtCheck {
  RtItem item;
  RtOutcome outcome;
  int error = 0;        // errno-style code where a call failed, else 0
  std::string message;  // one line, e.g. "SCHED_FIFO 70: read back SCHED_FIFO 70"
};

struct RtReport {
  std::vector<RtCheck> checks;  // items not requested by the config are absent
};

// Maps a failed call's error code to an outcome: EPERM (and ENOMEM from mlockall, which is
// RLIMIT_MEMLOCK for an unprivileged process, realtime_tools `lock_memory()`) => kNoPermission.
RtOutcome outcome_for_error(RtItem item, int error);

// Process-wide memory items of `c`, appended to `report`. Call once, from the main thread,
// before real-time threads start.
void apply_process_memory(const RtConfig& c, RtReport& report);

// Per-thread items of `c` (stack prefault, scheduling, affinity) applied to the calling thread.
void apply_thread(const RtConfig& c, RtReport& report);

// True when every item in the report came out kOk (an empty report is ok: nothing was asked).
bool realtime_ok(const RtReport& report);

// One line naming each item that is not kOk with its message; empty when realtime_ok().
std::string summarize_problems(const RtReport& report);

// What the shells do with a report (issue 6): simulated flight carries on with one message;
// hardware flight refuses to start unless the operator passed --allow-non-rt.
enum class FlightKind { kSimulated, kHardware };
struct StartDecision {
  bool start = true;
  std::string message;  // empty when everything is real-time; else the one line to print
};
StartDecision decide_start(const RtReport& report, FlightKind kind, bool allow_non_rt);

}  // namespace pi2rh::rt
