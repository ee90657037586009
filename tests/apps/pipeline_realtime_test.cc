// Issue 6, "what this issue must show" 2, for the whole pipeline: after start-up the real-time
// threads (mocap rx, estimator, optimizer and its CPU workers, commander, radio) make no
// allocation and take no page fault while a flight runs through arming, flying and stopping with
// the real CPU optimizer. Allocations are counted per thread by the malloc hook
// (thread_alloc_hook.h), page faults by the kernel's per-thread minflt/majflt
// (getrusage(RUSAGE_THREAD) at the start, /proc/self/task/TID/stat at the end). The count starts
// when a thread reports ready (after its real-time set-up, right before its loop).
// Its own executable: the hook replaces malloc for the whole process, and the process memory is
// locked as in flight.
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "apps/crtp_encoder.h"
#include "apps/pipeline.h"
#include "control/cpu_optimizer.h"
#include "drivers/sim_link.h"
#include "drivers/vicon_receiver.h"
#include "drivers/vicon_sender.h"
#include "models/analytic_model.h"
#include "tests/apps/loopback_drivers.h"
#include "tests/apps/pipeline_fakes.h"
#include "tests/apps/thread_alloc_hook.h"

using namespace pi2rh;
using namespace pi2rh::flight;

namespace {

struct Slot {
  char name[24] = {};
  pid_t tid = 0;
  long faults_at_ready = 0;
  std::atomic<long> allocs{0};
};

// Records each real-time thread at its ready point. Fixed storage: registering allocates nothing.
class CountingProbe final : public ThreadProbe {
 public:
  void on_ready(const char* thread) noexcept override {
    const int i = n_.fetch_add(1);
    if (i >= static_cast<int>(slots_.size())) return;
    Slot& s = slots_[static_cast<size_t>(i)];
    std::strncpy(s.name, thread, sizeof s.name - 1);
    s.tid = static_cast<pid_t>(syscall(SYS_gettid));
    rusage u{};
    getrusage(RUSAGE_THREAD, &u);
    s.faults_at_ready = u.ru_minflt + u.ru_majflt;
    test::count_allocations_into(&s.allocs);  // last: from here on this thread is counted
  }
  int count() const { return std::min<int>(n_.load(), static_cast<int>(slots_.size())); }
  Slot& slot(int i) { return slots_[static_cast<size_t>(i)]; }

 private:
  std::array<Slot, 16> slots_;
  std::atomic<int> n_{0};
};

// minflt + majflt of one thread of this process (fields 10 and 12 of /proc/self/task/TID/stat).
long faults_of(pid_t tid) {
  std::ifstream in("/proc/self/task/" + std::to_string(tid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::size_t close = stat.rfind(')');  // the comm field may hold spaces
  if (close == std::string::npos) return -1;
  std::istringstream rest(stat.substr(close + 2));
  std::string f[16];
  for (std::string& x : f) rest >> x;
  // After "(comm) ": state(3) ppid(4) pgrp(5) session(6) tty(7) tpgid(8) flags(9) minflt(10)
  // cminflt(11) majflt(12): indices 7 and 9 of what follows the comm.
  return std::stol(f[7]) + std::stol(f[9]);
}

void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

TEST_CASE("the hook counts a registered thread's allocations, and only its") {
  std::atomic<long> mine{0};
  std::thread t([&] {
    test::count_allocations_into(&mine);
    // volatile and direct calls: the compiler may elide a malloc/free or new/delete pair.
    void* volatile p = std::malloc(16);
    std::free(p);
    void* volatile q = ::operator new(32);  // libstdc++ allocates with malloc
    ::operator delete(q);
    void* volatile r = std::calloc(2, 8);
    std::free(r);
  });
  t.join();
  void* volatile other = std::malloc(8);  // this thread is not registered
  std::free(other);
#if defined(__SANITIZE_ADDRESS__)
  // AddressSanitizer supplies its own operator new, which never reaches the hooked malloc (and
  // replacing it here mixes two allocators): only malloc and calloc are seen in that build.
  CHECK(mine.load() == 2);
#else
  CHECK(mine.load() == 3);
#endif
}

struct Counts {
  long allocs = 0, faults = 0;
  bool locked = false;
  PipelineReport report;
};

// Locks and prefaults the process, runs a flight (arming, flying, stopping) through a pipeline
// with the real CPU optimizer and the given mocap source, link and encoder, and counts what the
// real-time threads did after they reported ready.
Counts run_counted(MocapSource& mocap, Link& link, CommandEncoder& encoder) {
  rt::RtConfig process;
  process.lock_memory = true;
  process.prefault_heap_bytes = 32 << 20;
  rt::RtReport proc;
  rt::apply_process_memory(process, proc);
  Counts out;
  for (const rt::RtCheck& k : proc.checks) {
    MESSAGE(rt::to_string(k.item) << ": " << k.message);
    if (k.item == rt::RtItem::kMemoryLock) out.locked = k.outcome == rt::RtOutcome::kOk;
  }
  PipelineConfig cfg;
  cfg.task = load_task("configs/tasks/paper.yaml");
  // The flight configuration: SCHED_FIFO priorities as configured, stacks prefaulted.
  CountingProbe probe;
  WorkerRtSetup workers(cfg.worker_threads, &probe);
  OptimizerConfig oc;
  oc.rollouts = 256;
  oc.threads = 2;
  oc.worker_init = workers.hook();
  std::string err;
  auto optimizer = make_cpu_optimizer(oc, AnalyticModel{cfg.model_params}, cfg.task, &err);
  REQUIRE(optimizer);
  InterimCommandPolicy policy{InterimPolicyConfig{}};
  test::CollectingSink sink;  // the logger allocates; it is not real-time and not counted
  Pipeline::Parts parts;
  parts.mocap = &mocap;
  parts.link = &link;
  parts.optimizer = optimizer.get();
  parts.policy = &policy;
  parts.encoder = &encoder;
  parts.sink = &sink;
  parts.probe = &probe;
  parts.workers = &workers;
  Pipeline p(cfg, parts);
  const rt::RtReport rep = p.start();
  MESSAGE("real-time set-up: " << (rt::realtime_ok(rep) ? "all ok" : rt::summarize_problems(rep)));
  sleep_ms(300);
  p.set_phase(Phase::kFlying);
  sleep_ms(1200);
  p.set_phase(Phase::kStopping);
  sleep_ms(300);
  // Read every thread's counts while it still runs (the workers end with the optimizer).
  REQUIRE(probe.count() == 6);  // five pipeline threads and one optimizer worker
  for (int i = 0; i < probe.count(); ++i) {
    Slot& s = probe.slot(i);
    const long faults = faults_of(s.tid) - s.faults_at_ready;
    MESSAGE(s.name << ": " << s.allocs.load() << " allocations, " << faults << " page faults");
    out.allocs += s.allocs.load();
    out.faults += faults;
  }
  p.stop();
  out.report = p.report();
  return out;
}

void check_counts(const Counts& c) {
  const PipelineReport& r = c.report;
  // The flight really ran: plans and plan commands went out, through all phases.
  CHECK(r.plan_outcomes[static_cast<size_t>(PlanOutcome::kPlanned)] > 20);
  CHECK(r.command_sources[static_cast<size_t>(CommandSource::kPlan)] > 20);
  CHECK(r.command_sources[static_cast<size_t>(CommandSource::kStop)] > 0);
  CHECK(r.acks > 50);
  CHECK(c.allocs == 0);
  if (c.locked) {
    CHECK(c.faults == 0);
  } else {
    MESSAGE("memory lock not permitted here: page faults reported, not checked");
  }
}

}  // namespace

TEST_CASE("no allocation and no page fault in the real-time threads after start-up (fakes)") {
  const double p0[3] = {-1.6, -1.2, 1.0}, v[3] = {0.0, 0.0, 0.0};
  test::FakeMocap mocap(100.0, p0, v, 6 * kNsPerMs);
  test::RecordingLink link;
  test::TestEncoder encoder;
  check_counts(run_counted(mocap, link, encoder));
}

// The same with what `pi2rh fly` runs in those threads: the Vicon receiver on a loopback socket
// (fed by a sender thread of this test), the simulated link to a vehicle endpoint (served by
// another thread of this test) and the CRTP encoder.
TEST_CASE("no allocation and no page fault with the real drivers (Vicon UDP, sim link, CRTP)") {
  test::LoopbackDrivers io;
  SimVehicleLink& vehicle = io.vehicle;
  std::atomic<bool> stop{false};
  std::thread stream = io.stream_pose(stop);
  std::thread acks([&] {
    VehicleRx rx;
    while (!stop.load()) (void)vehicle.receive(rx, 20 * kNsPerMs);
  });
  crtp::ThrustScale scale;
  CrtpCommandEncoder encoder(crtp::RateSetpointFormat::kManual, scale);
  const Counts c = run_counted(io.receiver, io.link, encoder);
  stop.store(true);
  stream.join();
  acks.join();
  check_counts(c);
  CHECK(c.report.rx_ok > 100);
}
