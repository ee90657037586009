# The safety supervisor (pure core): state machine, geofence, command limits, hover controller.
add_library(pi2rh_safety INTERFACE)
target_link_libraries(pi2rh_safety INTERFACE pi2rh_core)
