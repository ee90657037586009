# Host/device dynamics (header-only): analytic and LWPR models.
add_library(pi2rh_models INTERFACE)
target_link_libraries(pi2rh_models INTERFACE pi2rh_core pi2rh_learning_device)

# Learned-dynamics model files and their export for rollouts (host only).
add_library(pi2rh_models_lwpr STATIC lwpr_dynamics_file.cc)
target_link_libraries(pi2rh_models_lwpr PUBLIC pi2rh_models pi2rh_learning)
pi2rh_warnings(pi2rh_models_lwpr)
