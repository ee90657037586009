// WorkerPool: every part runs exactly once per run whoever runs it, the init hook runs once on
// each worker thread, and run() finishes without a worker that never started (the bounded-wait
// rule of control/worker_pool.h).
#include "control/worker_pool.h"

#include <atomic>
#include <chrono>
#include <set>
#include <thread>
#include <vector>

#include <doctest/doctest.h>

using namespace pi2rh;

namespace {

struct Counts {
  std::atomic<int> per_part[8] = {};
  std::atomic<int> bad_n{0};
  int expect_n = 0;
};

void count_part(void* ctx, int part, int n_parts) {
  auto* c = static_cast<Counts*>(ctx);
  if (n_parts != c->expect_n || part < 0 || part >= 8) {
    c->bad_n.fetch_add(1);
    return;
  }
  c->per_part[part].fetch_add(1);
}

struct InitLog {
  std::atomic<bool> release{true};
  std::atomic<int> calls{0};
  std::atomic<int> mask{0};
  std::thread::id caller = std::this_thread::get_id();
  std::atomic<int> on_caller{0};
};

void init_hook(void* ctx, int worker) {
  auto* l = static_cast<InitLog*>(ctx);
  l->calls.fetch_add(1);
  l->mask.fetch_or(1 << worker);
  if (std::this_thread::get_id() == l->caller) l->on_caller.fetch_add(1);
  while (!l->release.load()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

}  // namespace

TEST_CASE("each part runs exactly once per run, for 1 to 4 workers") {
  for (int n = 1; n <= 4; ++n) {
    CAPTURE(n);
    WorkerPool pool;
    pool.configure(n);
    REQUIRE(pool.size() == n);
    Counts c;
    c.expect_n = n;
    constexpr int kRuns = 2000;
    for (int r = 0; r < kRuns; ++r) pool.run(&count_part, &c);
    CHECK(c.bad_n.load() == 0);
    for (int p = 0; p < n; ++p) CHECK(c.per_part[p].load() == kRuns);
    for (int p = n; p < 8; ++p) CHECK(c.per_part[p].load() == 0);
    CHECK(pool.parts_by_caller() + pool.parts_by_workers() ==
          static_cast<std::uint64_t>(kRuns) * static_cast<std::uint64_t>(n));
  }
}

TEST_CASE("the init hook runs once on each worker thread, not on the caller") {
  InitLog log;
  {
    WorkerPool pool;
    pool.configure(4, WorkerThreadInit{&init_hook, &log});
    Counts c;
    c.expect_n = 4;
    pool.run(&count_part, &c);
    // The hooks may still be running: wait for them (bounded by the test's own patience).
    for (int i = 0; i < 5000 && log.calls.load() < 3; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  CHECK(log.calls.load() == 3);
  CHECK(log.mask.load() == 0b1110);  // workers 1, 2, 3; 0 is the caller
  CHECK(log.on_caller.load() == 0);
}

TEST_CASE("run() finishes while a worker is stuck before its loop: the caller takes its parts") {
  InitLog log;
  log.release.store(false);  // every worker blocks in its init hook
  WorkerPool pool;
  pool.configure(3, WorkerThreadInit{&init_hook, &log});
  Counts c;
  c.expect_n = 3;
  for (int r = 0; r < 50; ++r) pool.run(&count_part, &c);
  // No worker got past its init, so the caller ran every part itself.
  CHECK(pool.parts_by_workers() == 0);
  CHECK(pool.parts_by_caller() == 150);
  for (int p = 0; p < 3; ++p) CHECK(c.per_part[p].load() == 50);
  log.release.store(true);
  for (int r = 0; r < 500; ++r) pool.run(&count_part, &c);
  for (int p = 0; p < 3; ++p) CHECK(c.per_part[p].load() == 550);
  CHECK(c.bad_n.load() == 0);
}
