# Real-time building blocks for the flight shells: thread set-up, periodic timer, channels
# (SPSC ring, latest-value triple buffer), latency histograms, deadlines. Links nothing from the
# cores; the cores never link this.
find_package(Boost 1.74 REQUIRED)
add_library(pi2rh_rt
  thread_setup.cc
  periodic_timer.cc
  latency_histogram.cc
  deadline.cc
  doorbell.cc
  rt_thread.cc)
target_link_libraries(pi2rh_rt PUBLIC pi2rh_core Boost::headers Threads::Threads)
pi2rh_warnings(pi2rh_rt)
