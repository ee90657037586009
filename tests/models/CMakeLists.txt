pi2rh_test(NAME models_test SOURCES analytic_model_test.cc LIBS pi2rh_models)
pi2rh_test(NAME models_lwpr_test SOURCES lwpr_model_test.cc ${PROJECT_SOURCE_DIR}/tests/learning/alloc_probe.cc
  LIBS pi2rh_models_lwpr)
