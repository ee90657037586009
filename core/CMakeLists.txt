add_library(pi2rh_core INTERFACE)
target_include_directories(pi2rh_core INTERFACE ${PROJECT_SOURCE_DIR})
