# Truth simulator, simulated mocap, the Crazyflie firmware's command handling (its header includes
# drivers/link.h for CrtpPacket only), and the offline model-error tools (Table 1).
add_library(pi2rh_sim
  truth_sim.cc
  mocap_sim.cc
  propagation_error.cc
  excitation_flight.cc
  sim_firmware.cc
  crazyflie_firmware.cc)
target_link_libraries(pi2rh_sim PUBLIC pi2rh_core pi2rh_models)
pi2rh_warnings(pi2rh_sim)
