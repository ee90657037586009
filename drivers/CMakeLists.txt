# Device drivers: the Vicon UDP receiver, the CRTP codec, the simulated radio link (UDP) and,
# later, the Crazyradio USB driver. Links the core value types and nothing from the algorithms.
add_library(pi2rh_drivers)
target_link_libraries(pi2rh_drivers PUBLIC pi2rh_core)
pi2rh_warnings(pi2rh_drivers)
# Vicon Tracker UDP Object Stream (mocap-udp.md): codec, frame sequencer, receiver, sender.
target_sources(pi2rh_drivers PRIVATE
  vicon_codec.cc frame_sequencer.cc frame_clock.cc vicon_receiver.cc vicon_sender.cc)
# CRTP (crazyflie-protocol.md): the station-side encoder and the simulated radio link over UDP.
target_sources(pi2rh_drivers PRIVATE crtp.cc sim_link.cc)
