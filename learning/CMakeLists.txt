# LWPR: training, prediction with variance, model files, benchmarks (host), and the flat
# host/device prediction header (pi2rh_learning_device, usable from CUDA code).
add_library(pi2rh_learning_device INTERFACE)
target_link_libraries(pi2rh_learning_device INTERFACE pi2rh_core)

add_library(pi2rh_learning STATIC lwpr.cc lwpr_io.cc lwpr_bench.cc)
target_link_libraries(pi2rh_learning PUBLIC pi2rh_core pi2rh_learning_device PRIVATE Threads::Threads)
pi2rh_warnings(pi2rh_learning)
pi2rh_hot_loops(pi2rh_learning)
