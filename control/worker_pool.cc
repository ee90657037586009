#include "control/worker_pool.h"

namespace pi2rh {

void WorkerPool::configure(int n_workers) {
  stop();
  n_workers_ = n_workers < 1 ? 1 : n_workers;
  quit_.store(false);
  threads_.reserve(static_cast<size_t>(n_workers_ - 1));
  // Each worker starts from the generation current now, so a run() issued before the thread is
  // scheduled is not missed.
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

void WorkerPool::run(Fn fn, void* ctx) noexcept {
  if (n_workers_ == 1) {
    fn(ctx, 0, 1);
    return;
  }
  fn_ = fn;
  ctx_ = ctx;
  pending_.store(n_workers_ - 1, std::memory_order_relaxed);
  generation_.fetch_add(1, std::memory_order_acq_rel);
  generation_.notify_all();
  fn(ctx, 0, n_workers_);
  // Spin briefly (the other workers usually finish within microseconds), then block.
  for (int spin = 0; spin < 20000 && pending_.load(std::memory_order_acquire) != 0; ++spin) {
  }
  int left;
  while ((left = pending_.load(std::memory_order_acquire)) != 0) pending_.wait(left);
}

void WorkerPool::loop(int worker, std::uint32_t seen) {
  for (;;) {
    // Spin a little before sleeping: plan() calls come every few ms in flight.
    std::uint32_t g = generation_.load(std::memory_order_acquire);
    for (int spin = 0; spin < 20000 && g == seen; ++spin)
      g = generation_.load(std::memory_order_acquire);
    while (g == seen) {
      generation_.wait(seen, std::memory_order_acquire);
      g = generation_.load(std::memory_order_acquire);
    }
    seen = g;
    if (quit_.load(std::memory_order_acquire)) return;
    fn_(ctx_, worker, n_workers_);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) pending_.notify_one();
  }
}

}  // namespace pi2rh
