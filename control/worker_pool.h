// A fixed set of persistent worker threads for splitting rollouts across cores. run() executes
// fn(ctx, worker, n_workers) on every worker (the calling thread is worker 0) and returns when all
// are done. No allocation and no locks after configure(); workers block on C++20 atomic waits
// between runs. Not real-time safe to construct; run() is.
#pragma once

#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

namespace pi2rh {

class WorkerPool {
 public:
  using Fn = void (*)(void* ctx, int worker, int n_workers);

  WorkerPool() = default;
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool() { stop(); }

  // n_workers >= 1, including the caller. May be called again to resize.
  void configure(int n_workers);
  int size() const noexcept { return n_workers_; }
  void run(Fn fn, void* ctx) noexcept;

 private:
  void stop();
  void loop(int worker, std::uint32_t seen);

  int n_workers_ = 1;
  std::vector<std::thread> threads_;
  Fn fn_ = nullptr;
  void* ctx_ = nullptr;
  std::atomic<std::uint32_t> generation_{0};
  std::atomic<int> pending_{0};
  std::atomic<bool> quit_{false};
};

}  // namespace pi2rh
