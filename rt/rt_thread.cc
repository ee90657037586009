#include "rt/rt_thread.h"

#include <limits.h>

#include <algorithm>
#include <cstring>

namespace pi2rh::rt {

void* RtThread::trampoline(void* self) {
  static_cast<RtThread*>(self)->fn_();
  return nullptr;
}

std::string RtThread::start(const std::string& name, std::size_t stack_bytes,
                            std::function<void()> fn) {
  if (started_) return "thread " + name + " already started";
  fn_ = std::move(fn);
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  if (stack_bytes > 0) {
    const std::size_t n = std::max<std::size_t>(stack_bytes, PTHREAD_STACK_MIN);
    if (const int e = pthread_attr_setstacksize(&attr, n); e != 0) {
      pthread_attr_destroy(&attr);
      return "thread " + name + ": stack size " + std::to_string(n) + ": " + std::strerror(e);
    }
  }
  const int e = pthread_create(&thread_, &attr, &RtThread::trampoline, this);
  pthread_attr_destroy(&attr);
  if (e != 0) return "thread " + name + ": pthread_create: " + std::strerror(e);
  started_ = true;
  pthread_setname_np(thread_, name.substr(0, 15).c_str());
  return {};
}

void RtThread::join() {
  if (!started_) return;
  pthread_join(thread_, nullptr);
  started_ = false;
}

}  // namespace pi2rh::rt
