add_library(pi2rh_app STATIC config_io.cc lockstep.cc experiment.cc train.cc)
target_link_libraries(pi2rh_app PUBLIC pi2rh_control pi2rh_sim pi2rh_estimation pi2rh_models_lwpr yaml-cpp)
pi2rh_warnings(pi2rh_app)

add_executable(pi2rh main.cc)
target_link_libraries(pi2rh PRIVATE pi2rh_app CLI11::CLI11)
pi2rh_warnings(pi2rh)
