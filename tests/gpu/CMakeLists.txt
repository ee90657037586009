# GPU tests: built wherever nvcc is found, run only on a machine with a GPU (ctest label "gpu";
# tools/device_tests.sh runs them there, CI excludes the label).
# Not in sanitizer builds: nvcc links the executable without the sanitizer runtimes.
if(PI2RH_HAVE_CUDA AND NOT PI2RH_SANITIZE)
  add_executable(gpu_parity_test device_parity_test.cu ${PROJECT_SOURCE_DIR}/tests/doctest_main.cc)
  target_link_libraries(gpu_parity_test PRIVATE pi2rh_models_lwpr pi2rh_control_device doctest::doctest)
  set_target_properties(gpu_parity_test PROPERTIES CUDA_ARCHITECTURES 90)
  target_compile_options(gpu_parity_test PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-std=c++20 --Werror=all-warnings>)
  add_test(NAME gpu_parity_test COMMAND gpu_parity_test)
  set_tests_properties(gpu_parity_test PROPERTIES LABELS gpu WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})

  # The plain kernel's sampled sub-rollouts, phase by phase, against their host evaluation.
  add_executable(gpu_plain_sampled_test plain_sampled_test.cu ${PROJECT_SOURCE_DIR}/tests/doctest_main.cc)
  target_link_libraries(gpu_plain_sampled_test PRIVATE pi2rh_models_lwpr pi2rh_control_device doctest::doctest)
  set_target_properties(gpu_plain_sampled_test PROPERTIES CUDA_ARCHITECTURES 90)
  target_compile_options(gpu_plain_sampled_test PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-std=c++20 --Werror=all-warnings --fmad=false>)
  add_test(NAME gpu_plain_sampled_test COMMAND gpu_plain_sampled_test)
  set_tests_properties(gpu_plain_sampled_test PROPERTIES LABELS gpu WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})

  # The CUDA optimizer against the CPU backend, mean models and sub-rollouts (plain C++: the CUDA
  # side is behind gpu/).
  pi2rh_test(NAME gpu_optimizer_test SOURCES cuda_optimizer_test.cc cuda_subrollout_test.cc
    LIBS pi2rh_gpu pi2rh_models_lwpr pi2rh_test_alloc_counter LABELS gpu)
  pi2rh_hot_loops(gpu_optimizer_test)
endif()

# The fast kernel's phases emulated on the host against the CPU backend: no GPU, no label.
pi2rh_test(NAME gpu_emulation_test SOURCES fast_emulation_test.cc LIBS pi2rh_control pi2rh_models_lwpr)
