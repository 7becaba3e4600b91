traverse_module(tracking
  SRCS
    target_tracker.cc
    track_runner.cc
  DEPS
    traverse_util traverse_geometry traverse_io traverse_stereo traverse_odometry
    Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json
    opencv_core opencv_imgproc opencv_tracking
  TESTS
    target_tracker_test.cc
  TEST_DEPS
    traverse_sim
)
