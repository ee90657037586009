# Tests of drivers/: one executable per component.
# Vicon UDP object stream: the pure codec and sequencer (Eigen only as the rotation reference),
# and the receiver/sender over loopback sockets.
pi2rh_test(NAME drivers_vicon_codec_test SOURCES vicon_codec_test.cc frame_sequencer_test.cc
  frame_clock_test.cc
  LIBS pi2rh_drivers Eigen3::Eigen)
pi2rh_test(NAME drivers_vicon_receiver_test SOURCES vicon_receiver_test.cc
  LIBS pi2rh_drivers pi2rh_test_alloc_counter)
# CRTP encoder: the note's frames, thrust map, signs, round trips.
pi2rh_test(NAME drivers_crtp_test SOURCES crtp_test.cc LIBS pi2rh_drivers)
# Simulated radio link: station and vehicle endpoints over loopback sockets.
pi2rh_test(NAME drivers_sim_link_test SOURCES sim_link_test.cc
  LIBS pi2rh_drivers pi2rh_test_alloc_counter Threads::Threads)
