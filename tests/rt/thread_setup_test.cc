// The pure parts of rt/thread_setup.h, plus apply_thread() on a short-lived thread. The
// process-wide memory lock is exercised in rt_realtime_test (it changes the whole process).
#include "rt/thread_setup.h"

#include <sched.h>
#include <unistd.h>

#include <cerrno>
#include <thread>

#include <doctest/doctest.h>

using namespace pi2rh::rt;

TEST_CASE("validate(RtConfig): priority and CPU ranges") {
  RtConfig c;
  CHECK(validate(c).empty());
  c.fifo_priority = 89;
  CHECK(validate(c).empty());
  c.fifo_priority = 90;  // above the Red Hat line (realtime.md §1.3)
  CHECK_FALSE(validate(c).empty());
  c.fifo_priority = -1;
  CHECK_FALSE(validate(c).empty());
  c.fifo_priority = 0;
  c.cpus = {0};
  CHECK(validate(c).empty());
  c.cpus = {-1};
  CHECK_FALSE(validate(c).empty());
  c.cpus = {static_cast<int>(sysconf(_SC_NPROCESSORS_CONF))};
  CHECK_FALSE(validate(c).empty());
  c.cpus = {0, 0};
  CHECK_FALSE(validate(c).empty());
}

TEST_CASE("outcome_for_error: permission problems are not failures") {
  CHECK(outcome_for_error(RtItem::kScheduling, EPERM) == RtOutcome::kNoPermission);
  CHECK(outcome_for_error(RtItem::kMemoryLock, EPERM) == RtOutcome::kNoPermission);
  CHECK(outcome_for_error(RtItem::kMemoryLock, ENOMEM) == RtOutcome::kNoPermission);
  CHECK(outcome_for_error(RtItem::kScheduling, ENOMEM) == RtOutcome::kFailed);
  CHECK(outcome_for_error(RtItem::kAffinity, EINVAL) == RtOutcome::kFailed);
}

namespace {
RtReport report_of(RtOutcome sched) {
  RtReport r;
  r.checks.push_back({RtItem::kMemoryLock, RtOutcome::kOk, 0, "locked"});
  r.checks.push_back({RtItem::kScheduling, sched, sched == RtOutcome::kOk ? 0 : EPERM, "prio"});
  return r;
}
}  // namespace

TEST_CASE("realtime_ok and summarize_problems") {
  CHECK(realtime_ok(RtReport{}));  // nothing asked, nothing missing
  CHECK(realtime_ok(report_of(RtOutcome::kOk)));
  CHECK(summarize_problems(report_of(RtOutcome::kOk)).empty());
  CHECK_FALSE(realtime_ok(report_of(RtOutcome::kNoPermission)));
  CHECK_FALSE(realtime_ok(report_of(RtOutcome::kFailed)));
  CHECK(summarize_problems(report_of(RtOutcome::kNoPermission)) ==
        "scheduling no permission: prio");
}

// The start policy of issue 6, every combination.
TEST_CASE("decide_start: simulated carries on, hardware refuses unless --allow-non-rt") {
  const RtReport ok = report_of(RtOutcome::kOk);
  const RtReport bad = report_of(RtOutcome::kNoPermission);
  for (bool allow : {false, true}) {
    for (FlightKind k : {FlightKind::kSimulated, FlightKind::kHardware}) {
      const StartDecision d = decide_start(ok, k, allow);
      CHECK(d.start);
      CHECK(d.message.empty());  // nothing to say when real-time
    }
  }
  const StartDecision sim = decide_start(bad, FlightKind::kSimulated, false);
  CHECK(sim.start);
  CHECK(sim.message.find("simulated flight carries on") != std::string::npos);
  CHECK(sim.message.find("scheduling no permission") != std::string::npos);
  CHECK(decide_start(bad, FlightKind::kSimulated, true).start);
  const StartDecision hw = decide_start(bad, FlightKind::kHardware, false);
  CHECK_FALSE(hw.start);
  CHECK(hw.message.find("--allow-non-rt") != std::string::npos);
  const StartDecision hw_allowed = decide_start(bad, FlightKind::kHardware, true);
  CHECK(hw_allowed.start);
  CHECK_FALSE(hw_allowed.message.empty());
}

TEST_CASE("apply_thread on a fresh thread: each item applied and read back, or refused") {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  REQUIRE(sched_getaffinity(0, sizeof allowed, &allowed) == 0);
  int cpu = 0;
  while (!CPU_ISSET(cpu, &allowed)) ++cpu;

  RtConfig c;
  c.fifo_priority = 1;  // lowest FIFO priority: the thread only reads its own settings back
  c.cpus = {cpu};
  c.prefault_stack_bytes = 256 << 10;
  REQUIRE(validate(c).empty());
  RtReport r;
  int policy = -1;
  sched_param param{};
  cpu_set_t got;
  CPU_ZERO(&got);
  std::thread t([&] {
    apply_thread(c, r);
    // Independent read-back through the sched_* calls (tid 0 = this thread).
    policy = sched_getscheduler(0);
    sched_getparam(0, &param);
    sched_getaffinity(0, sizeof got, &got);
  });
  t.join();
  REQUIRE(r.checks.size() == 3);
  CHECK(r.checks[0].item == RtItem::kStackPrefault);
  CHECK(r.checks[1].item == RtItem::kAffinity);
  CHECK(r.checks[2].item == RtItem::kScheduling);
  for (const RtCheck& k : r.checks) {
    CAPTURE(k.message);
    CHECK_FALSE(k.message.empty());
    CHECK(k.outcome != RtOutcome::kFailed);
  }
  CHECK(r.checks[0].outcome == RtOutcome::kOk);  // an unprivileged thread may touch its stack
  if (r.checks[1].outcome == RtOutcome::kOk) {
    CHECK(CPU_COUNT(&got) == 1);
    CHECK(CPU_ISSET(cpu, &got));
  }
  if (r.checks[2].outcome == RtOutcome::kOk) {
    CHECK(policy == SCHED_FIFO);
    CHECK(param.sched_priority == 1);
  } else {
    CHECK(r.checks[2].error == EPERM);
    CHECK(policy == SCHED_OTHER);
  }
  MESSAGE("apply_thread here: " << (realtime_ok(r) ? "real-time" : summarize_problems(r)));
}

TEST_CASE("apply_thread: a stack prefault larger than the stack is refused, not attempted") {
  RtConfig c;
  c.lock_memory = false;
  c.prefault_stack_bytes = std::size_t{64} << 20;  // 64 MiB > the 8 MiB default thread stack
  RtReport r;
  std::thread t([&] { apply_thread(c, r); });
  t.join();
  REQUIRE(r.checks.size() == 1);
  CHECK(r.checks[0].outcome == RtOutcome::kFailed);
  CHECK(r.checks[0].message.find("does not fit") != std::string::npos);
}
