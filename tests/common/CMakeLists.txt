# The counting allocator shared by every test that proves a real-time path allocates nothing
# (alloc_counter.h). An object library, so its replacement allocation functions always link.
add_library(pi2rh_test_alloc_counter OBJECT alloc_counter.cc)
target_link_libraries(pi2rh_test_alloc_counter PUBLIC pi2rh_core)
pi2rh_warnings(pi2rh_test_alloc_counter)

pi2rh_test(NAME alloc_counter_test SOURCES alloc_counter_test.cc LIBS pi2rh_test_alloc_counter)
