pi2rh_test(NAME apps_test SOURCES config_io_test.cc lockstep_test.cc lockstep_log_test.cc cli_test.cc
  lockstep_safety_test.cc config_io_safety_test.cc
  spawn_test.cc LIBS pi2rh_app)
# Exit codes of the real binary, checked exactly (0 ok, 1 runtime failure, 2 bad input).
add_test(NAME cli_exit_codes COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_exit_codes.sh
  $<TARGET_FILE:pi2rh> ${CMAKE_BINARY_DIR}/cli_exit_codes)
set_tests_properties(cli_exit_codes PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
