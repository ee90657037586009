add_library(pi2rh_app STATIC config_io.cc lockstep.cc experiment.cc train.cc bench_lwpr.cc)
# bench_lwpr.cc instantiates the flat LWPR predictor: time it compiled as the rollouts are.
set_source_files_properties(bench_lwpr.cc PROPERTIES COMPILE_OPTIONS
  "-O3;-fno-math-errno;-fno-trapping-math;-fopenmp-simd;$<$<BOOL:${PI2RH_NATIVE}>:-march=native>")
target_link_libraries(pi2rh_app PUBLIC pi2rh_control pi2rh_sim pi2rh_estimation pi2rh_models_lwpr yaml-cpp)
pi2rh_warnings(pi2rh_app)

add_executable(pi2rh main.cc)
target_link_libraries(pi2rh PRIVATE pi2rh_app CLI11::CLI11)
pi2rh_warnings(pi2rh)

# Command-line checks: bad input gives a one-line message and a non-zero exit.
if(PI2RH_TESTS)
  add_test(NAME cli_missing_task COMMAND pi2rh experiment --task configs/tasks/missing.yaml --trials 1)
  add_test(NAME cli_bad_option COMMAND pi2rh experiment --rollouts -5)
  add_test(NAME cli_unknown_model COMMAND pi2rh experiment --model quantum --trials 1)
  add_test(NAME cli_bad_model_file COMMAND pi2rh experiment --model lwpr:configs/tasks/paper.yaml --trials 1)
  set_tests_properties(cli_missing_task cli_bad_option cli_unknown_model cli_bad_model_file PROPERTIES
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} WILL_FAIL TRUE)
  add_test(NAME cli_config_files COMMAND pi2rh experiment --trials 1 --no-plots --out ${CMAKE_BINARY_DIR}/cli_run
    --controller configs/controllers/paper_analytic.yaml --sim configs/sim/windy.yaml --rollouts 256)
  set_tests_properties(cli_config_files PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    PASS_REGULAR_EXPRESSION "completed 1/1")
endif()
