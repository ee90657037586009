# The flight pipeline and its command policy, and the YAML config loaders: libraries of their own
# so that the pipeline tests link only these (the ThreadSanitizer stage of tools/run_tests.sh
# builds them alone).
add_library(pi2rh_pipeline STATIC command_policy.cc safety_policy.cc lockstep_faults.cc pipeline.cc
  pipeline_threads.cc)
target_link_libraries(pi2rh_pipeline PUBLIC pi2rh_control pi2rh_estimation pi2rh_rt pi2rh_safety)
pi2rh_warnings(pi2rh_pipeline)
add_library(pi2rh_config STATIC config_io.cc)
target_link_libraries(pi2rh_config PUBLIC pi2rh_control pi2rh_sim pi2rh_estimation pi2rh_safety
  pi2rh_pipeline yaml-cpp)
pi2rh_warnings(pi2rh_config)

add_library(pi2rh_app STATIC cli.cc lockstep.cc lockstep_io.cc experiment.cc
  bench.cc bench_lwpr.cc train.cc spawn.cc layout_generator.cc layout_runner.cc
  trial_log.cc station_config.cc flight_report.cc flight_recorder.cc fly.cc fly_summary.cc sim_vehicle.cc
  bench_pipeline.cc)
# bench_lwpr.cc instantiates the flat LWPR predictor: time it compiled as the rollouts are.
set_source_files_properties(bench_lwpr.cc PROPERTIES COMPILE_OPTIONS
  "-O3;-fno-math-errno;-fno-trapping-math;-fopenmp-simd;$<$<BOOL:${PI2RH_NATIVE}>:-march=native>")
target_link_libraries(pi2rh_app PUBLIC pi2rh_pipeline pi2rh_config pi2rh_control pi2rh_sim
  pi2rh_estimation pi2rh_models_lwpr pi2rh_safety pi2rh_rt pi2rh_drivers yaml-cpp CLI11::CLI11)
pi2rh_warnings(pi2rh_app)
# --backend cuda: the CUDA backend when this build has it; otherwise the flag says so at start-up.
if(PI2RH_HAVE_CUDA)
  target_link_libraries(pi2rh_app PUBLIC pi2rh_gpu)
  target_compile_definitions(pi2rh_app PRIVATE PI2RH_HAVE_CUDA_BACKEND=1)
endif()

add_executable(pi2rh main.cc)
target_link_libraries(pi2rh PRIVATE pi2rh_app)
pi2rh_warnings(pi2rh)

# The controller file says 1000 rollouts; the explicit --rollouts flag wins (apps/cli.h); the
# wide-gap layout keeps a quarter of the rollouts flying the paper's settings reliably. Exit codes
# are checked exactly by tests/apps/cli_exit_codes.sh.
if(PI2RH_TESTS)
  add_test(NAME cli_config_files COMMAND pi2rh experiment --trials 1 --no-plots --out ${CMAKE_BINARY_DIR}/cli_run
    --controller configs/controllers/paper_analytic.yaml --sim configs/sim/windy.yaml --rollouts 256
    --task tests/apps/data/wide_gates.yaml)
  set_tests_properties(cli_config_files PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    PASS_REGULAR_EXPRESSION "K = 256,.*completed 1/1")
endif()
