# The safety supervisor (pure core): the decision table, geofence, command limits, hover
# controller and its references, and the commander step both shells call.
add_library(pi2rh_safety STATIC supervisor.cc geofence.cc hover_controller.cc motion_reference.cc
  vehicle_model.cc commander.cc)
target_link_libraries(pi2rh_safety PUBLIC pi2rh_core pi2rh_models pi2rh_control_device)
pi2rh_warnings(pi2rh_safety)
