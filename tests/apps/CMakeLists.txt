pi2rh_test(NAME apps_test SOURCES config_io_test.cc lockstep_test.cc lockstep_log_test.cc cli_test.cc
  lockstep_safety_test.cc config_io_safety_test.cc spawn_test.cc layout_generator_test.cc
  flight_shell_test.cc safety_policy_test.cc LIBS pi2rh_app)
# The flight pipeline's threads with in-process fakes, and with the real drivers on loopback
# sockets (no privileges). Label `tsan`: the ThreadSanitizer stage of tools/run_tests.sh builds
# and runs it with rt_test.
pi2rh_test(NAME pipeline_test SOURCES pipeline_test.cc pipeline_drivers_test.cc
  LIBS pi2rh_pipeline pi2rh_config pi2rh_drivers LABELS tsan)
# Exit codes of the real binary, checked exactly (0 ok, 1 runtime failure, 2 bad input).
add_test(NAME cli_exit_codes COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_exit_codes.sh
  $<TARGET_FILE:pi2rh> ${CMAKE_BINARY_DIR}/cli_exit_codes)
set_tests_properties(cli_exit_codes PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
# No allocation and no page faults in the pipeline's real-time threads; replaces malloc for the
# whole executable and locks the process memory, so kept apart from apps_test.
pi2rh_test(NAME apps_realtime_test SOURCES pipeline_realtime_test.cc thread_alloc_hook.cc
  LIBS pi2rh_app LABELS rt)
# `pi2rh fly` with the simulated vehicle: bad configs exit 2 before flying, a short task completes,
# SIGINT stops cleanly (real sockets, real threads, a child process; about a minute). It flies in
# real time on the machine's cores, so it runs alone (RUN_SERIAL): beside another test under
# `ctest -j2` on two cores, 2 of 3 runs here failed (a gust flight short of the fence, a SIGINT
# landing that did not finish), which a flight on a dedicated station never sees.
add_test(NAME fly_cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fly_cli.sh
  $<TARGET_FILE:pi2rh> ${CMAKE_BINARY_DIR}/fly_cli)
set_tests_properties(fly_cli PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} LABELS flight
  TIMEOUT 600 RUN_SERIAL TRUE)
