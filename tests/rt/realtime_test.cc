// Issue 6, "what this issue must show" 2: no allocation and no page faults in the real-time
// operations after set-up. Its own executable because it replaces the global operator new
// (alloc_hook.cc) and because apply_process_memory() locks the whole process's memory.
#include <pwd.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <new>

#include <doctest/doctest.h>

#include "rt/deadline.h"
#include "rt/latency_histogram.h"
#include "rt/latest.h"
#include "rt/periodic_timer.h"
#include "rt/spsc_ring.h"
#include "rt/thread_setup.h"
#include "tests/rt/alloc_hook.h"

using namespace pi2rh::rt;
using pi2rh::TimeNs;

namespace {

long news() { return test::global_news(); }

long thread_faults() {
  rusage u{};
  getrusage(RUSAGE_THREAD, &u);
  return u.ru_minflt + u.ru_majflt;
}

struct Frame {
  std::uint64_t seq;
  double pose[7];
};
struct Plan {
  PlanStamp stamp;
  float u[50][4];
};

// Everything a real-time thread touches, built (and allocated) once.
struct Channels {
  SpscRing<Frame, 512> ring;
  Latest<Plan> plan;
  LatencyHistogram hist;
  DeadlineMonitor stages;
  PlanDeadline plan_deadline{PlanBudget{20'000'000, 40'000'000}};
};

// One pass of real-time operations. Its values sweep every histogram bucket and fill and drain
// the ring (with drops), so a first pass touches all the memory later passes use.
void rt_pass(Channels& c, std::uint64_t pass) {
  Frame f{};
  for (std::uint64_t i = 0; i < 600; ++i) {  // 600 > 512: the last 88 pushes are counted drops
    f.seq = pass * 1000 + i;
    c.ring.push(f);
  }
  Frame out{};
  while (c.ring.pop(out)) {
  }
  for (std::size_t b = 0; b < hist::kBuckets; ++b) c.hist.record(hist::lowest_in(b));
  c.hist.record(-1);
  c.hist.record(hist::kHighestNs + 1);
  Plan p{};
  p.stamp = PlanStamp{static_cast<TimeNs>(pass) * 100, static_cast<TimeNs>(pass) * 100 + 10};
  c.plan.publish(p);
  bool fresh = false;
  const Plan& got = c.plan.read(&fresh);
  c.plan_deadline.on_plan(got.stamp);
  c.plan_deadline.check(got.stamp.produced_ns + 5);
  c.stages.record(0, 0, static_cast<TimeNs>(pass % 3) * 600);
}

bool sanitized() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  return true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
  return true;
#else
  return false;
#endif
#else
  return false;
#endif
}

}  // namespace

TEST_CASE("the allocation counter sees an allocation (so zero below means zero)") {
  const long before = news();
  void* p = ::operator new(64);  // direct calls: not elidable like a new-expression
  ::operator delete(p);
  void* q = ::operator new (64, std::align_val_t{64});
  ::operator delete (q, std::align_val_t{64});
  CHECK(news() == before + 2);
}

TEST_CASE("push, pop, publish, read, record, deadlines and periodic wait do not allocate") {
  auto c = std::make_unique<Channels>();
  const StageBudget stages[] = {{"estimate", 1000}};
  REQUIRE(c->stages.configure(stages) == pi2rh::Status::kOk);
  PeriodicTimer timer(100'000);  // 100 us
  rt_pass(*c, 0);                // warm-up
  timer.wait();
  const long before = news();
  for (std::uint64_t pass = 1; pass <= 20; ++pass) {
    rt_pass(*c, pass);
    timer.wait();
  }
  CHECK(news() - before == 0);
  CHECK(c->ring.dropped() == 21 * 88);  // the drops really happened (600 - 512 per pass)
}

TEST_CASE("no page faults in the real-time operations after prefault, lock and warm-up") {
  RtConfig cfg;
  cfg.lock_memory = !sanitized();
  cfg.prefault_heap_bytes = 16 << 20;
  RtReport report;
  apply_process_memory(cfg, report);
  for (const RtCheck& k : report.checks) MESSAGE(to_string(k.item) << ": " << k.message);
  if (!cfg.lock_memory) MESSAGE("sanitizer build: memory lock skipped; warm-up only");
  for (const RtCheck& k : report.checks) {
    if (k.item == RtItem::kMemoryLock && k.outcome == RtOutcome::kNoPermission) {
      MESSAGE("mlockall not permitted here (" << k.message << "); warm-up only");
    }
  }
  // Default-initialized (new T, not make_unique's value-initialization, which zeroes every
  // byte): the ring's storage stays untouched until used, so only prefault, lock or warm-up
  // keep its first use from faulting.
  std::unique_ptr<Channels> c(new Channels);
  const StageBudget stages[] = {{"estimate", 1000}};
  REQUIRE(c->stages.configure(stages) == pi2rh::Status::kOk);
  rt_pass(*c, 0);  // warm-up pass over all the memory the loop uses
  const long before = thread_faults();
  for (std::uint64_t pass = 1; pass <= 200; ++pass) rt_pass(*c, pass);
  const long faults = thread_faults() - before;
  CHECK(faults == 0);
}

// Lacking permission is reported, not fatal: in a child that gave up its privileges (uid nobody
// when run as root, RLIMIT_RTPRIO and RLIMIT_MEMLOCK 0) both requests come back kNoPermission
// and the hardware policy refuses to start while the simulated one carries on.
TEST_CASE("without privileges: EPERM reported per item, hardware flight refused") {
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    const rlimit zero{0, 0};
    setrlimit(RLIMIT_RTPRIO, &zero);
    setrlimit(RLIMIT_MEMLOCK, &zero);
    if (getuid() == 0) {
      const passwd* nobody = getpwnam("nobody");
      const uid_t uid = nobody != nullptr ? nobody->pw_uid : 65534;
      if (setgid(uid) != 0 || setuid(uid) != 0) _exit(64);
    }
    RtConfig cfg;
    cfg.lock_memory = true;
    cfg.prefault_heap_bytes = 0;
    cfg.fifo_priority = 10;
    RtReport r;
    apply_process_memory(cfg, r);
    apply_thread(cfg, r);
    int code = 0;
    for (const RtCheck& k : r.checks) {
      if (k.item == RtItem::kScheduling && k.outcome != RtOutcome::kNoPermission) code |= 1;
      if (k.item == RtItem::kMemoryLock && !sanitized() && k.outcome != RtOutcome::kNoPermission) {
        code |= 2;
      }
    }
    if (realtime_ok(r)) code |= 4;
    if (decide_start(r, FlightKind::kHardware, false).start) code |= 8;
    if (!decide_start(r, FlightKind::kSimulated, false).start) code |= 16;
    if (!decide_start(r, FlightKind::kHardware, true).start) code |= 32;
    _exit(code);
  }
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  REQUIRE(WIFEXITED(status));
  // Bits: 1 scheduling, 2 memory lock not kNoPermission, 4 realtime_ok, 8 hardware started,
  // 16 simulated refused, 32 --allow-non-rt refused; 64 could not drop privileges (a root without
  // CAP_SETUID, as in some containers): nothing to check then.
  if (WEXITSTATUS(status) == 64) {
    MESSAGE("could not drop root privileges here; the unprivileged case is not exercised");
    return;
  }
  CHECK(WEXITSTATUS(status) == 0);
}

// A finite RLIMIT_MEMLOCK above the process's size: mlockall(MCL_FUTURE) would succeed and then
// fail every allocation past the limit. The lock is therefore not tried (kNoPermission), and a
// large allocation afterwards still works.
TEST_CASE("a finite memlock limit without CAP_IPC_LOCK: not locked, and allocation still works") {
  if (sanitized()) return;  // the lock is never tried there
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    const rlimit lim{64u << 20, 64u << 20};
    setrlimit(RLIMIT_MEMLOCK, &lim);
    if (getuid() == 0) {
      const passwd* nobody = getpwnam("nobody");
      const uid_t uid = nobody != nullptr ? nobody->pw_uid : 65534;
      if (setgid(uid) != 0 || setuid(uid) != 0) _exit(64);
    }
    RtConfig cfg;
    cfg.lock_memory = true;
    cfg.prefault_heap_bytes = 0;
    RtReport r;
    apply_process_memory(cfg, r);
    int code = 0;
    bool seen = false;
    for (const RtCheck& k : r.checks) {
      if (k.item != RtItem::kMemoryLock) continue;
      seen = true;
      if (k.outcome != RtOutcome::kNoPermission) code |= 1;
    }
    if (!seen) code |= 2;
    // 128 MiB, beyond the 64 MiB limit: fails if the process had been locked with MCL_FUTURE.
    auto* big = static_cast<volatile char*>(std::malloc(128u << 20));
    if (big == nullptr) code |= 4;
    else
      for (std::size_t i = 0; i < (128u << 20); i += 4096) big[i] = 1;
    _exit(code);
  }
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  REQUIRE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 64) {
    MESSAGE("could not drop root privileges here; not exercised");
    return;
  }
  CHECK(WEXITSTATUS(status) == 0);  // bits: 1 not kNoPermission, 2 no lock item, 4 malloc failed
}
