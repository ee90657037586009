# The CUDA backend of the optimizer (built wherever nvcc is found; CI compiles it for sm_90 without
# a GPU), and a compile check that the host/device model and cost headers compile as device code.
if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES OR CMAKE_CUDA_ARCHITECTURES STREQUAL "")
  set(CMAKE_CUDA_ARCHITECTURES 90)
endif()
find_package(CUDAToolkit REQUIRED)
add_library(pi2rh_gpu_compile_check STATIC device_compile_check.cu)
target_link_libraries(pi2rh_gpu_compile_check PRIVATE pi2rh_models pi2rh_control_device)
set_target_properties(pi2rh_gpu_compile_check PROPERTIES CUDA_ARCHITECTURES 90)
target_compile_options(pi2rh_gpu_compile_check PRIVATE
  $<$<COMPILE_LANGUAGE:CUDA>:--Werror=all-warnings -Xcompiler=-Wall -std=c++20>)

# --fmad=false: no FMA contraction, so rollouts round as the CPU backend's (gpu/cuda_optimizer.h).
add_library(pi2rh_gpu STATIC cuda_optimizer.cu)
target_link_libraries(pi2rh_gpu PUBLIC pi2rh_control PRIVATE CUDA::cudart_static)
set_target_properties(pi2rh_gpu PROPERTIES CUDA_ARCHITECTURES 90 POSITION_INDEPENDENT_CODE ON)
target_compile_options(pi2rh_gpu PRIVATE
  $<$<COMPILE_LANGUAGE:CUDA>:--Werror=all-warnings -Xcompiler=-Wall -std=c++20 --fmad=false -lineinfo>)
