# The optimizer tests also fly the LWPR model's tile path, so they link the learned-model library.
pi2rh_test(NAME control_test
  SOURCES cost_test.cc noise_test.cc optimizer_test.cc optimizer_runtime_test.cc subrollout_test.cc
    task_test.cc worker_pool_test.cc pi2_weighting_test.cc distance_field_test.cc
  LIBS pi2rh_control pi2rh_models_lwpr pi2rh_test_alloc_counter Eigen3::Eigen)
