# End-to-end tests: the `traverse` program run on simulated and real data,
# checked against ground truth, exit codes and products.
add_executable(traverse_e2e_test
  cli_eval_test.cc
  cli_info_test.cc
  cli_mono_odometry_test.cc
  cli_odometry_test.cc
  cli_reliability_test.cc
  cli_simulate_test.cc
  cli_track_test.cc
  cli_support.cc
  synthetic_drift.cc
)
target_link_libraries(traverse_e2e_test PRIVATE traverse traverse_test_support GTest::gtest_main)
target_compile_definitions(traverse_e2e_test PRIVATE TRAVERSE_CLI="$<TARGET_FILE:traverse_cli>")
add_dependencies(traverse_e2e_test traverse_cli)
gtest_discover_tests(traverse_e2e_test
  DISCOVERY_TIMEOUT 60
  PROPERTIES LABELS e2e ENVIRONMENT "TRAVERSE_DATA_DIR=${TRAVERSE_DATA_DIR}")
