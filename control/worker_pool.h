// A fixed set of persistent worker threads for splitting rollouts across cores. run(fn, ctx)
// executes fn(ctx, part, n_parts) once for every part in [0, n_parts), n_parts = size(), and
// returns when all parts are done. A part is not tied to a thread: the caller and the woken
// workers claim parts from one atomic counter until none is left, so what fn computes for a part
// must depend on the part index only (the optimizer's are: fixed tile and block ranges).
//
// Bounded wait: run() never waits for a worker that has not started. A worker that is asleep,
// not yet scheduled or preempted before it claimed anything leaves its part to the caller, which
// then runs that part itself; run() waits only for parts some worker has already claimed and is
// executing (a futex wait, never a spin, so a caller of higher priority on the same core cannot
// starve that worker). With the workers at real-time priority on their own cores that wait is
// one part's compute time.
//
// Worker set-up: configure() may pass a WorkerThreadInit, which each worker thread calls on
// itself before its loop (the real-time shell uses it for SCHED_FIFO priority, CPU affinity and
// stack prefault; control/ links nothing from rt/). It runs on the worker while run() may already
// be called: a worker that is still in its init simply claims no parts.
//
// No allocation and no locks after configure(); idle workers block on C++20 atomic waits between
// runs (waiting for work is their job, not part of run()). Not real-time safe to construct or
// configure; run() is noexcept and allocation-free. One caller thread at a time.
#pragma once

#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

#include "control/worker_thread_init.h"

namespace pi2rh {

class WorkerPool {
 public:
  using Fn = void (*)(void* ctx, int part, int n_parts);

  WorkerPool() = default;
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool() { stop(); }

  // n_workers >= 1, including the caller. May be called again to resize.
  void configure(int n_workers, WorkerThreadInit init = {});
  int size() const noexcept { return n_workers_; }
  void run(Fn fn, void* ctx) noexcept;

  // Parts run by the calling thread and by workers since configure() (any thread; diagnostics).
  std::uint64_t parts_by_caller() const noexcept {
    return by_caller_.load(std::memory_order_relaxed);
  }
  std::uint64_t parts_by_workers() const noexcept {
    return by_workers_.load(std::memory_order_relaxed);
  }

 private:
  void stop();
  void loop(int worker, std::uint32_t seen);
  // Claims and runs parts of the current run until none is left; returns how many it ran. A
  // worker (worker = true) counts each in parts_by_workers() before marking it done.
  int drain(bool worker) noexcept;

  int n_workers_ = 1;
  std::vector<std::thread> threads_;
  WorkerThreadInit init_{};
  Fn fn_ = nullptr;
  void* ctx_ = nullptr;
  std::atomic<std::uint32_t> generation_{0};
  std::atomic<int> next_part_{0};
  std::atomic<int> done_parts_{0};
  std::atomic<bool> quit_{false};
  std::atomic<std::uint64_t> by_caller_{0};
  std::atomic<std::uint64_t> by_workers_{0};
};

}  // namespace pi2rh
