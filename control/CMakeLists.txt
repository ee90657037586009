# Host/device headers (cost, task geometry) usable from CUDA code.
add_library(pi2rh_control_device INTERFACE)
target_link_libraries(pi2rh_control_device INTERFACE pi2rh_core pi2rh_models)
