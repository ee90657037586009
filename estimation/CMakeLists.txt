# Mocap -> full state estimation with latency compensation.
add_library(pi2rh_estimation mocap_estimator.cc)
target_link_libraries(pi2rh_estimation PUBLIC pi2rh_core pi2rh_models)
pi2rh_warnings(pi2rh_estimation)
