# Tests of safety/: the supervisor, geofence, limits and hover controller.
pi2rh_test(NAME safety_test
  SOURCES supervisor_test.cc geofence_test.cc hover_controller_test.cc motion_reference_test.cc
    vehicle_model_test.cc commander_test.cc commander_estimate_test.cc
  LIBS pi2rh_safety pi2rh_test_alloc_counter)
# The hover controller's tuning and the dead reckoner on the truth simulator (integration tests:
# they link the simulator).
pi2rh_test(NAME safety_closed_loop_test SOURCES hover_closed_loop_test.cc dead_reckoner_truth_test.cc
  LIBS pi2rh_safety pi2rh_sim)
