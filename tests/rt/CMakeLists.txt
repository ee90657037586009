# Label `rt`: the ThreadSanitizer stage of tools/run_tests.sh builds rt_test alone and runs it.
pi2rh_test(NAME rt_test
  SOURCES periodic_timer_test.cc spsc_ring_test.cc latest_test.cc latency_histogram_test.cc
          deadline_test.cc thread_setup_test.cc doorbell_test.cc
  LIBS pi2rh_rt LABELS rt)
# Allocation counting and page faults; locks the process memory, so kept out of rt_test.
pi2rh_test(NAME rt_realtime_test SOURCES realtime_test.cc alloc_hook.cc LIBS pi2rh_rt LABELS rt)
