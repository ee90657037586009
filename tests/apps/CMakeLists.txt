pi2rh_test(NAME apps_test SOURCES config_io_test.cc lockstep_test.cc lockstep_log_test.cc LIBS pi2rh_app)
