pi2rh_test(NAME control_test SOURCES cost_test.cc optimizer_test.cc task_test.cc LIBS pi2rh_control Eigen3::Eigen)
