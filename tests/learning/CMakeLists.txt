pi2rh_test(NAME learning_test SOURCES lwpr_test.cc alloc_probe.cc LIBS pi2rh_learning Threads::Threads)
pi2rh_test(NAME learning_io_test SOURCES lwpr_io_test.cc alloc_probe.cc LIBS pi2rh_learning)
# The benchmark harness lives in apps/ (apps/bench_lwpr.cc); its test stays beside the library's.
pi2rh_test(NAME learning_bench_test SOURCES lwpr_bench_test.cc LIBS pi2rh_app)
