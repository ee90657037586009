// A joinable thread with a chosen stack size and name, for the real-time shells. std::thread
// cannot set the stack size, and under mlockall(MCL_FUTURE) every thread's whole stack (8 MiB by
// default) is locked and resident, so real-time threads get a smaller one (realtime.md §1.2).
// The thread applies its own priority and affinity (rt/thread_setup.h apply_thread) once running.
// Set-up code: start() allocates; join() blocks until the thread returns.
#pragma once

#include <pthread.h>

#include <cstddef>
#include <functional>
#include <string>

namespace pi2rh::rt {

class RtThread {
 public:
  RtThread() = default;
  RtThread(const RtThread&) = delete;
  RtThread& operator=(const RtThread&) = delete;
  ~RtThread() { join(); }

  // Runs fn on a new thread named `name` (at most 15 characters are kept) with a stack of
  // stack_bytes (0: the system default; else at least PTHREAD_STACK_MIN). Empty on success, else
  // why not. One start() per object until join().
  std::string start(const std::string& name, std::size_t stack_bytes, std::function<void()> fn);
  void join();
  bool running() const { return started_; }

 private:
  static void* trampoline(void* self);
  pthread_t thread_{};
  bool started_ = false;
  std::function<void()> fn_;
};

}  // namespace pi2rh::rt
