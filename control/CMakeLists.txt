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

# Compile-only check that the per-step weighting and the terminal cost compile as device code
# (no GPU needed; the CUDA backend in gpu/ calls these functions).
if(PI2RH_HAVE_CUDA)
  add_library(pi2rh_control_device_check STATIC pi2_device_compile_check.cu)
  target_link_libraries(pi2rh_control_device_check PRIVATE pi2rh_control_device)
  set_target_properties(pi2rh_control_device_check PROPERTIES CUDA_ARCHITECTURES 90)
  target_compile_options(pi2rh_control_device_check PRIVATE
    $<$<COMPILE_LANGUAGE:CUDA>:--Werror=all-warnings -Xcompiler=-Wall -std=c++20>)
endif()
