cmake_minimum_required(VERSION 3.25)
project(pi2rh VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PI2RH_NATIVE "Tune the CPU rollouts for this machine (-march=native)" ON)
option(PI2RH_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(PI2RH_TSAN "Build with ThreadSanitizer (clang; tools/run_tests.sh builds only the rt tests so)" OFF)
option(PI2RH_TESTS "Build the tests" ON)

include(cmake/pi2rh.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)

# CUDA is optional: when nvcc is found, the shared host/device headers are compiled by it too
# (gpu/ compile check), so device-side breakage shows up on machines without a GPU.
include(CheckLanguage)
check_language(CUDA)
if(CMAKE_CUDA_COMPILER)
  enable_language(CUDA)
  set(PI2RH_HAVE_CUDA ON)
  # CMake 3.25 does not know nvcc 13 takes C++20: ask softly, then targets pass -std=c++20.
  set(CMAKE_CUDA_STANDARD 20)
  set(CMAKE_CUDA_STANDARD_REQUIRED OFF)
  message(STATUS "pi2rh: CUDA compiler found (${CMAKE_CUDA_COMPILER}); compiling device checks")
else()
  set(PI2RH_HAVE_CUDA OFF)
  message(STATUS "pi2rh: no CUDA compiler; host-only build")
endif()

if(PI2RH_TESTS)
  find_package(doctest REQUIRED)
  enable_testing()
endif()

add_subdirectory(core)
add_subdirectory(models)
add_subdirectory(learning)
add_subdirectory(control)
add_subdirectory(estimation)
add_subdirectory(sim)
add_subdirectory(rt)
if(PI2RH_HAVE_CUDA)
  add_subdirectory(gpu)
endif()
add_subdirectory(apps)

if(PI2RH_TESTS)
  add_subdirectory(tests)
endif()
