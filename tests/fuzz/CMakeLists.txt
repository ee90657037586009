# libFuzzer targets, built only with -DPI2RH_FUZZ=ON (clang; cmake/pi2rh.cmake instruments every
# target of such a build). tools/run_tests.sh builds them in build-fuzz and runs each briefly.
if(NOT PI2RH_FUZZ)
  return()
endif()
add_executable(vicon_fuzz vicon_fuzz.cc)
target_link_libraries(vicon_fuzz PRIVATE pi2rh_drivers)
target_link_options(vicon_fuzz PRIVATE -fsanitize=fuzzer)
pi2rh_warnings(vicon_fuzz)
