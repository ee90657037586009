# Device drivers: the Vicon UDP receiver, the CRTP codec, the simulated radio link (UDP) and,
# later, the Crazyradio USB driver. Links the core value types and nothing from the algorithms.
add_library(pi2rh_drivers INTERFACE)
target_link_libraries(pi2rh_drivers INTERFACE pi2rh_core)
