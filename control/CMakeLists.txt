# Host/device headers (cost, task geometry) usable from CUDA code.
add_library(pi2rh_control_device INTERFACE)
target_link_libraries(pi2rh_control_device INTERFACE pi2rh_core pi2rh_models)

add_library(pi2rh_control STATIC optimizer.cc task.cc distance_field.cc worker_pool.cc
  cpu_optimizer.cc)
target_link_libraries(pi2rh_control PUBLIC pi2rh_control_device Threads::Threads)
pi2rh_warnings(pi2rh_control)
pi2rh_hot_loops(pi2rh_control)
# sampling_optimizer.h is a template that includers instantiate: they need the simd pragmas on.
target_compile_options(pi2rh_control PUBLIC $<$<COMPILE_LANGUAGE:CXX>:-fopenmp-simd>)
