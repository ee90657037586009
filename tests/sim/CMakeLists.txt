pi2rh_test(NAME sim_truth_test SOURCES truth_sim_test.cc truth_sim_noise_test.cc truth_sim_gust_test.cc
  LIBS pi2rh_sim pi2rh_test_alloc_counter)
pi2rh_test(NAME sim_mocap_test SOURCES mocap_sim_test.cc mocap_fault_test.cc LIBS pi2rh_sim)
pi2rh_test(NAME sim_firmware_test SOURCES sim_firmware_test.cc LIBS pi2rh_sim)
pi2rh_test(NAME sim_propagation_error_test SOURCES propagation_error_test.cc LIBS pi2rh_sim)
pi2rh_test(NAME sim_crazyflie_firmware_test
  SOURCES crazyflie_firmware_test.cc crazyflie_firmware_crtp_test.cc LIBS pi2rh_sim pi2rh_drivers)
