traverse_module(odometry
  SRCS
    dead_reckoning.cc
    metrics.cc
    motion_estimation.cc
    stereo_vo.cc
    synthetic_drift.cc
    vo_runner.cc
  DEPS
    traverse_stereo opencv_video
  TESTS
    dead_reckoning_test.cc
    metrics_test.cc
    motion_estimation_test.cc
    stereo_vo_test.cc
  TEST_DEPS
    traverse_sim
)
