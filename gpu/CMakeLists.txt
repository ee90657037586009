# The CUDA backend arrives with a later issue. Until then this target proves, on every build where
# nvcc is present, that the host/device model and cost headers compile as device code.
if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES OR CMAKE_CUDA_ARCHITECTURES STREQUAL "")
  set(CMAKE_CUDA_ARCHITECTURES 90)
endif()
add_library(pi2rh_gpu_compile_check STATIC device_compile_check.cu)
target_link_libraries(pi2rh_gpu_compile_check PRIVATE pi2rh_models pi2rh_control_device)
set_target_properties(pi2rh_gpu_compile_check PROPERTIES CUDA_ARCHITECTURES 90)
target_compile_options(pi2rh_gpu_compile_check PRIVATE
  $<$<COMPILE_LANGUAGE:CUDA>:--Werror=all-warnings -Xcompiler=-Wall -std=c++20>)
