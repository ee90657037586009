pi2rh_test(NAME core_test SOURCES fast_math_test.cc arena_test.cc LIBS pi2rh_core)
