// A hook that each worker thread of the CPU optimizer's pool (control/worker_pool.h) runs on
// itself when it starts: how the real-time shell gives the workers their priority, affinity and
// stack prefault without control/ linking rt/. Plain data: a function pointer and its context.
#pragma once

namespace pi2rh {

struct WorkerThreadInit {
  void (*fn)(void* ctx, int worker) = nullptr;  // worker = 1 .. n_workers - 1 (0 is the caller)
  void* ctx = nullptr;                          // outlives the pool
};

}  // namespace pi2rh
