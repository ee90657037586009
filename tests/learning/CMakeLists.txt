pi2rh_test(NAME learning_test SOURCES lwpr_test.cc LIBS pi2rh_learning Threads::Threads)
# The benchmark harness lives in apps/ (apps/bench_lwpr.cc); its test stays beside the library's.
pi2rh_test(NAME learning_bench_test SOURCES lwpr_bench_test.cc LIBS pi2rh_app)
