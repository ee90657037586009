# The estimator is exercised on simulated flights, so its test also links the simulator.
pi2rh_test(NAME estimation_test
  SOURCES mocap_estimator_test.cc estimator_health_test.cc
  LIBS pi2rh_estimation pi2rh_sim pi2rh_test_alloc_counter)
