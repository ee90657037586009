# LWPR: training, prediction with variance, model files (host), and the flat
# host/device prediction header (pi2rh_learning_device, usable from CUDA code).
add_library(pi2rh_learning_device INTERFACE)
target_link_libraries(pi2rh_learning_device INTERFACE pi2rh_core)

add_library(pi2rh_learning STATIC lwpr.cc lwpr_update.cc lwpr_distance_metric.cc lwpr_predict.cc
  lwpr_io.cc)
target_link_libraries(pi2rh_learning PUBLIC pi2rh_core pi2rh_learning_device PRIVATE Threads::Threads)
pi2rh_warnings(pi2rh_learning)
pi2rh_hot_loops(pi2rh_learning)

if(PI2RH_HAVE_CUDA)
  # CMake 3.25 does not know nvcc 13 takes C++20: ask softly, then pass the flag ourselves (as
  # gpu/ does).
  set(CMAKE_CUDA_STANDARD 20)
  set(CMAKE_CUDA_STANDARD_REQUIRED OFF)
  add_library(pi2rh_learning_device_check STATIC lwpr_flat_device_check.cu)
  target_link_libraries(pi2rh_learning_device_check PRIVATE pi2rh_learning_device)
  set_target_properties(pi2rh_learning_device_check PROPERTIES CUDA_ARCHITECTURES 90)
  target_compile_options(pi2rh_learning_device_check PRIVATE
    $<$<COMPILE_LANGUAGE:CUDA>:--Werror=all-warnings -Xcompiler=-Wall -std=c++20>)
endif()
