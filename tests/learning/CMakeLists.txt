pi2rh_test(NAME learning_test SOURCES lwpr_test.cc LIBS pi2rh_learning Threads::Threads)
pi2rh_test(NAME learning_bench_test SOURCES lwpr_bench_test.cc LIBS pi2rh_learning)
