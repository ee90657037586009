#include "control/worker_pool.h"

namespace pi2rh {
namespace {

// Spins before a futex wait: plan() calls come every few ms in flight and the other workers
// usually finish within microseconds, so a short spin saves two context switches. Bounded.
constexpr int kSpins = 20000;

void bump(std::atomic<std::uint64_t>& c, int n) {
  c.store(c.load(std::memory_order_relaxed) + static_cast<std::uint64_t>(n),
          std::memory_order_relaxed);
}

}  // namespace

void WorkerPool::configure(int n_workers, WorkerThreadInit init) {
  stop();
  n_workers_ = n_workers < 1 ? 1 : n_workers;
  init_ = init;
  quit_.store(false);
  by_caller_.store(0, std::memory_order_relaxed);
  by_workers_.store(0, std::memory_order_relaxed);
  // Nothing to claim until the first run().
  next_part_.store(n_workers_, std::memory_order_relaxed);
  done_parts_.store(n_workers_, std::memory_order_relaxed);
  threads_.reserve(static_cast<size_t>(n_workers_ - 1));
  // Each worker starts from the generation current now, so a run() issued before the thread is
  // scheduled is not missed (and is not waited for either: the caller claims its part).
  const std::uint32_t gen0 = generation_.load(std::memory_order_acquire);
  for (int w = 1; w < n_workers_; ++w) threads_.emplace_back([this, w, gen0] { loop(w, gen0); });
}

void WorkerPool::stop() {
  if (threads_.empty()) return;
  quit_.store(true, std::memory_order_release);
  generation_.fetch_add(1, std::memory_order_acq_rel);
  generation_.notify_all();
  for (auto& t : threads_) t.join();
  threads_.clear();
}

int WorkerPool::drain(bool worker) noexcept {
  const int n = n_workers_;
  int ran = 0;
  for (;;) {
    // The acquire half pairs with run()'s release store of 0: a valid index comes with that
    // run's fn_ and ctx_.
    const int part = next_part_.fetch_add(1, std::memory_order_acq_rel);
    if (part >= n) break;
    fn_(ctx_, part, n);
    ++ran;
    // A worker counts its part before the release below marks it done: run() returns after its
    // acquire sees every part done, so the count is complete by then (counted after drain(), the
    // last part's count could land after run() returned: 3999 of 4000 once under load).
    if (worker) by_workers_.fetch_add(1, std::memory_order_relaxed);
    if (done_parts_.fetch_add(1, std::memory_order_acq_rel) + 1 == n) done_parts_.notify_one();
  }
  return ran;
}

void WorkerPool::run(Fn fn, void* ctx) noexcept {
  if (n_workers_ == 1) {
    fn(ctx, 0, 1);
    bump(by_caller_, 1);
    return;
  }
  // All parts of the previous run are done (run() waited for them), so no worker reads these now.
  fn_ = fn;
  ctx_ = ctx;
  done_parts_.store(0, std::memory_order_relaxed);
  next_part_.store(0, std::memory_order_release);
  generation_.fetch_add(1, std::memory_order_acq_rel);
  generation_.notify_all();
  bump(by_caller_, drain(false));
  // Only parts a worker has claimed remain; they are running.
  const int n = n_workers_;
  int done = done_parts_.load(std::memory_order_acquire);
  for (int spin = 0; spin < kSpins && done != n; ++spin)
    done = done_parts_.load(std::memory_order_acquire);
  while (done != n) {
    done_parts_.wait(done, std::memory_order_acquire);
    done = done_parts_.load(std::memory_order_acquire);
  }
}

void WorkerPool::loop(int worker, std::uint32_t seen) {
  if (init_.fn != nullptr) init_.fn(init_.ctx, worker);
  for (;;) {
    std::uint32_t g = generation_.load(std::memory_order_acquire);
    for (int spin = 0; spin < kSpins && g == seen; ++spin)
      g = generation_.load(std::memory_order_acquire);
    while (g == seen) {
      generation_.wait(seen, std::memory_order_acquire);
      g = generation_.load(std::memory_order_acquire);
    }
    seen = g;
    if (quit_.load(std::memory_order_acquire)) return;
    (void)drain(true);
  }
}

}  // namespace pi2rh
