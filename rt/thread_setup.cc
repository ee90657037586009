#include "rt/thread_setup.h"

#include <alloca.h>
#include <linux/capability.h>
#include <sys/syscall.h>
#include <malloc.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>
#include <string>

// Sanitizer runtimes reserve terabytes of shadow memory; mlockall(MCL_CURRENT) on such a process
// tries to populate it. Sanitizer builds therefore report the lock as failed instead of trying.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define PI2RH_RT_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || \
    __has_feature(memory_sanitizer)
#define PI2RH_RT_SANITIZED 1
#endif
#endif
#ifndef PI2RH_RT_SANITIZED
#define PI2RH_RT_SANITIZED 0
#endif

namespace pi2rh::rt {
namespace {

// Stack the prefault must leave untouched below it for the frames that follow (signal handlers,
// libc calls of the thread's own work).
constexpr std::size_t kStackMargin = 64 << 10;

std::string strf(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
std::string strf(const char* fmt, ...) {
  char buf[512];
  va_list ap;
  va_start(ap, fmt);
  std::vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  return buf;
}

std::size_t page_size() { return static_cast<std::size_t>(sysconf(_SC_PAGESIZE)); }

long thread_faults() {
  rusage u{};
  getrusage(RUSAGE_THREAD, &u);
  return u.ru_minflt + u.ru_majflt;
}

// Writes one byte per page of `n` bytes at `p` (volatile: the stores must happen even though the
// memory is freed or popped right after).
void touch(volatile unsigned char* p, std::size_t n) {
  const std::size_t page = page_size();
  for (std::size_t i = 0; i < n; i += page) p[i] = 0;
  if (n > 0) p[n - 1] = 0;
}

// Touches `n` bytes of stack below this frame. noinline, so that two calls from the same caller
// reach the same addresses (the second one is the read-back).
__attribute__((noinline)) void touch_stack(std::size_t n) {
  auto* p = static_cast<volatile unsigned char*>(alloca(n));
  touch(p, n);
}

// /proc/self/status "VmLck:" in kB, or -1 where it cannot be read.
long locked_kb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmLck:", 0) == 0) return std::strtol(line.c_str() + 6, nullptr, 10);
  }
  return -1;
}

// Whether a fresh anonymous mapping is resident before it is touched, which only MCL_FUTURE
// locking does (mlock(2): locked pages are faulted in when the mapping is created).
int future_mappings_populated() {
  const std::size_t page = page_size();
  void* p = mmap(nullptr, page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) return -1;
  unsigned char resident = 0;
  const int rc = mincore(p, page, &resident);
  munmap(p, page);
  if (rc != 0) return -1;
  return resident & 1;
}

void add(RtReport& r, RtItem item, RtOutcome o, int error, std::string message) {
  r.checks.push_back(RtCheck{item, o, error, std::move(message)});
}

std::string errno_text(int e) { return strf("%s (%s)", strerrorname_np(e), std::strerror(e)); }

std::string cpu_list(const cpu_set_t& s) {
  std::string out;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (!CPU_ISSET(c, &s)) continue;
    if (!out.empty()) out += ',';
    out += std::to_string(c);
  }
  return out.empty() ? "none" : out;
}

void apply_malloc_tuning(RtReport& r) {
  // rttest lock_and_prefault_dynamic: never give freed memory back, never serve malloc from mmap
  // (realtime.md §1.2; glibc defaults 128 KiB / 64).
  const int trim = mallopt(M_TRIM_THRESHOLD, -1);
  const int mmap_max = mallopt(M_MMAP_MAX, 0);
  // Read-back of M_MMAP_MAX: a 1 MiB block (above the 128 KiB default mmap threshold) must not
  // add an mmapped chunk.
  const std::size_t hblks_before = mallinfo2().hblks;
  void* probe = std::malloc(1 << 20);
  const std::size_t hblks_during = mallinfo2().hblks;
  std::free(probe);
  const bool no_mmap = hblks_during == hblks_before;
  if (trim == 1 && mmap_max == 1 && no_mmap) {
    add(r, RtItem::kMallocTuning, RtOutcome::kOk, 0,
        "mallopt M_TRIM_THRESHOLD=-1, M_MMAP_MAX=0: a 1 MiB malloc stayed off mmap");
  } else {
    add(r, RtItem::kMallocTuning, RtOutcome::kFailed, 0,
        strf("mallopt M_TRIM_THRESHOLD=-1 -> %d, M_MMAP_MAX=0 -> %d, 1 MiB malloc %s", trim,
             mmap_max, no_mmap ? "stayed off mmap" : "was mmapped"));
  }
}

// Whether this process holds CAP_IPC_LOCK (effective), which lifts RLIMIT_MEMLOCK.
bool has_ipc_lock() {
  __user_cap_header_struct hdr{};
  hdr.version = _LINUX_CAPABILITY_VERSION_3;
  __user_cap_data_struct data[2] = {};
  if (syscall(SYS_capget, &hdr, data) != 0) return false;
  return (data[CAP_IPC_LOCK / 32].effective & (1u << (CAP_IPC_LOCK % 32))) != 0;
}

void apply_memory_lock(RtReport& r) {
  if (PI2RH_RT_SANITIZED) {
    add(r, RtItem::kMemoryLock, RtOutcome::kFailed, 0,
        "mlockall skipped: sanitizer build (its shadow memory cannot be locked)");
    return;
  }
  // With a finite RLIMIT_MEMLOCK and no CAP_IPC_LOCK, mlockall(MCL_FUTURE) succeeds while the
  // process is small and then makes every later mapping past the limit fail (brk and mmap return
  // EAGAIN: malloc fails, std::bad_alloc). So do not lock then: report it as missing permission.
  rlimit lim{};
  if (getrlimit(RLIMIT_MEMLOCK, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY && !has_ipc_lock()) {
    add(r, RtItem::kMemoryLock, RtOutcome::kNoPermission, EPERM,
        strf("mlockall not tried: RLIMIT_MEMLOCK is %llu kB and there is no CAP_IPC_LOCK, so "
             "MCL_FUTURE would make allocations beyond the limit fail; needs CAP_IPC_LOCK or an "
             "unlimited RLIMIT_MEMLOCK (ulimit -l unlimited, LimitMEMLOCK=infinity)",
             static_cast<unsigned long long>(lim.rlim_cur >> 10)));
    return;
  }
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    const int e = errno;
    const RtOutcome o = outcome_for_error(RtItem::kMemoryLock, e);
    add(r, RtItem::kMemoryLock, o, e,
        "mlockall(MCL_CURRENT|MCL_FUTURE): " + errno_text(e) +
            (o == RtOutcome::kNoPermission
                 ? "; needs CAP_IPC_LOCK or a larger RLIMIT_MEMLOCK (ulimit -l, LimitMEMLOCK=)"
                 : ""));
    return;
  }
  const long kb = locked_kb();
  const int future = future_mappings_populated();
  if (kb > 0 && future == 1) {
    add(r, RtItem::kMemoryLock, RtOutcome::kOk, 0,
        strf("mlockall(MCL_CURRENT|MCL_FUTURE): VmLck %ld kB, new mappings come resident", kb));
  } else {
    add(r, RtItem::kMemoryLock, RtOutcome::kFailed, 0,
        strf("mlockall returned 0 but VmLck is %ld kB and a new mapping is %s", kb,
             future == 1 ? "resident" : "not resident"));
  }
}

void apply_heap_prefault(std::size_t n, RtReport& r) {
  auto* pool = static_cast<volatile unsigned char*>(std::malloc(n));
  if (pool == nullptr) {
    add(r, RtItem::kHeapPrefault, RtOutcome::kFailed, ENOMEM,
        strf("heap prefault: malloc(%zu) failed", n));
    return;
  }
  touch(pool, n);
  std::free(const_cast<unsigned char*>(pool));
  // Read-back: the same request again must land on the pages just touched (trimming and mmap are
  // off), so touching it costs no page fault.
  const long before = thread_faults();
  auto* again = static_cast<volatile unsigned char*>(std::malloc(n));
  if (again != nullptr) touch(again, n);
  const long faults = thread_faults() - before;
  std::free(const_cast<unsigned char*>(again));
  if (again != nullptr && faults == 0) {
    add(r, RtItem::kHeapPrefault, RtOutcome::kOk, 0,
        strf("heap prefault %zu MiB: re-touch took 0 page faults", n >> 20));
  } else {
    add(r, RtItem::kHeapPrefault, RtOutcome::kFailed, 0,
        strf("heap prefault %zu MiB: re-touch took %ld page faults (memory went back to the OS?)",
             n >> 20, faults));
  }
}

void apply_stack_prefault(std::size_t n, RtReport& r) {
  pthread_attr_t attr;
  void* stack_lo = nullptr;
  std::size_t stack_size = 0;
  if (pthread_getattr_np(pthread_self(), &attr) != 0) {
    add(r, RtItem::kStackPrefault, RtOutcome::kFailed, 0,
        "stack prefault: pthread_getattr_np failed");
    return;
  }
  pthread_attr_getstack(&attr, &stack_lo, &stack_size);
  pthread_attr_destroy(&attr);
  const char here = 0;
  const auto room = static_cast<std::size_t>(&here - static_cast<const char*>(stack_lo));
  if (n + kStackMargin > room) {
    add(r, RtItem::kStackPrefault, RtOutcome::kFailed, 0,
        strf("stack prefault of %zu kB does not fit: %zu kB left on this thread's stack "
             "(keep %zu kB spare)",
             n >> 10, room >> 10, kStackMargin >> 10));
    return;
  }
  touch_stack(n);
  const long before = thread_faults();
  touch_stack(n);
  const long faults = thread_faults() - before;
  if (faults == 0) {
    add(r, RtItem::kStackPrefault, RtOutcome::kOk, 0,
        strf("stack prefault %zu kB: re-touch took 0 page faults", n >> 10));
  } else {
    add(r, RtItem::kStackPrefault, RtOutcome::kFailed, 0,
        strf("stack prefault %zu kB: re-touch took %ld page faults", n >> 10, faults));
  }
}

void apply_affinity(const std::vector<int>& cpus, RtReport& r) {
  cpu_set_t want;
  CPU_ZERO(&want);
  for (int c : cpus) CPU_SET(c, &want);
  const int e = pthread_setaffinity_np(pthread_self(), sizeof want, &want);
  if (e != 0) {
    add(r, RtItem::kAffinity, outcome_for_error(RtItem::kAffinity, e), e,
        "pthread_setaffinity_np(" + cpu_list(want) + "): " + errno_text(e) +
            (e == EINVAL ? "; a CPU outside this process's cpuset?" : ""));
    return;
  }
  cpu_set_t got;
  CPU_ZERO(&got);
  const int g = pthread_getaffinity_np(pthread_self(), sizeof got, &got);
  if (g == 0 && CPU_EQUAL(&want, &got)) {
    add(r, RtItem::kAffinity, RtOutcome::kOk, 0, "CPU affinity " + cpu_list(got) + ": read back");
  } else {
    add(r, RtItem::kAffinity, RtOutcome::kFailed, g,
        "CPU affinity " + cpu_list(want) + " requested, read back " + cpu_list(got));
  }
}

void apply_scheduling(int priority, RtReport& r) {
  sched_param p{};
  p.sched_priority = priority;
  const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
  if (e != 0) {
    const RtOutcome o = outcome_for_error(RtItem::kScheduling, e);
    add(r, RtItem::kScheduling, o, e,
        strf("pthread_setschedparam(SCHED_FIFO %d): ", priority) + errno_text(e) +
            (o == RtOutcome::kNoPermission
                 ? "; needs CAP_SYS_NICE or RLIMIT_RTPRIO (ulimit -r, LimitRTPRIO=); under "
                   "systemd also no RestrictRealtime= and no RT group scheduling (realtime.md §5.3)"
                 : ""));
    return;
  }
  int policy = -1;
  sched_param got{};
  const int g = pthread_getschedparam(pthread_self(), &policy, &got);
  if (g == 0 && policy == SCHED_FIFO && got.sched_priority == priority) {
    add(r, RtItem::kScheduling, RtOutcome::kOk, 0,
        strf("SCHED_FIFO %d: read back SCHED_FIFO %d", priority, got.sched_priority));
  } else {
    add(r, RtItem::kScheduling, RtOutcome::kFailed, g,
        strf("SCHED_FIFO %d requested, read back policy %d priority %d", priority, policy,
             got.sched_priority));
  }
}

}  // namespace

std::string validate(const RtConfig& c) {
  if (c.fifo_priority < 0 || c.fifo_priority > kMaxFifoPriority) {
    return strf(
        "fifo_priority %d outside 0..%d (0 = not real-time; above 89 only for very short "
        "code paths, realtime.md §1.3)",
        c.fifo_priority, kMaxFifoPriority);
  }
  const long ncpu = sysconf(_SC_NPROCESSORS_CONF);
  std::set<int> seen;
  for (int cpu : c.cpus) {
    // realtime_tools set_thread_affinity rejects ids outside [0, nproc) (realtime.md §1.4).
    if (cpu < 0 || cpu >= ncpu || cpu >= CPU_SETSIZE) {
      return strf("cpu %d outside 0..%ld", cpu, ncpu - 1);
    }
    if (!seen.insert(cpu).second) return strf("cpu %d listed twice", cpu);
  }
  return {};
}

std::string_view to_string(RtItem i) {
  switch (i) {
    case RtItem::kMallocTuning: return "malloc tuning";
    case RtItem::kMemoryLock: return "memory lock";
    case RtItem::kHeapPrefault: return "heap prefault";
    case RtItem::kStackPrefault: return "stack prefault";
    case RtItem::kScheduling: return "scheduling";
    case RtItem::kAffinity: return "affinity";
  }
  return "unknown";
}

std::string_view to_string(RtOutcome o) {
  switch (o) {
    case RtOutcome::kOk: return "ok";
    case RtOutcome::kNoPermission: return "no permission";
    case RtOutcome::kFailed: return "failed";
  }
  return "unknown";
}

RtOutcome outcome_for_error(RtItem item, int error) {
  if (error == EPERM) return RtOutcome::kNoPermission;
  if (item == RtItem::kMemoryLock && error == ENOMEM) return RtOutcome::kNoPermission;
  return RtOutcome::kFailed;
}

void apply_process_memory(const RtConfig& c, RtReport& report) {
  if (c.lock_memory || c.prefault_heap_bytes > 0) apply_malloc_tuning(report);
  if (c.lock_memory) apply_memory_lock(report);
  if (c.prefault_heap_bytes > 0) apply_heap_prefault(c.prefault_heap_bytes, report);
}

void apply_thread(const RtConfig& c, RtReport& report) {
  // Prefault before going SCHED_FIFO, so the page faults are taken at normal priority.
  if (c.prefault_stack_bytes > 0) apply_stack_prefault(c.prefault_stack_bytes, report);
  if (!c.cpus.empty()) apply_affinity(c.cpus, report);
  if (c.fifo_priority > 0) apply_scheduling(c.fifo_priority, report);
}

bool realtime_ok(const RtReport& report) {
  for (const RtCheck& c : report.checks) {
    if (c.outcome != RtOutcome::kOk) return false;
  }
  return true;
}

std::string summarize_problems(const RtReport& report) {
  std::string out;
  for (const RtCheck& c : report.checks) {
    if (c.outcome == RtOutcome::kOk) continue;
    if (!out.empty()) out += "; ";
    out +=
        std::string(to_string(c.item)) + " " + std::string(to_string(c.outcome)) + ": " + c.message;
  }
  return out;
}

StartDecision decide_start(const RtReport& report, FlightKind kind, bool allow_non_rt) {
  if (realtime_ok(report)) return {true, {}};
  const std::string problems = summarize_problems(report);
  if (kind == FlightKind::kSimulated) {
    return {true, "not real-time (" + problems + "); simulated flight carries on"};
  }
  if (allow_non_rt) {
    return {true, "not real-time (" + problems + "); flying hardware anyway (--allow-non-rt)"};
  }
  return {false, "not real-time (" + problems +
                     "); refusing to fly hardware: fix the permissions or pass --allow-non-rt"};
}

}  // namespace pi2rh::rt
