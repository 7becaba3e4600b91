traverse_module(tracking
  SRCS
    designation.cc
    landmark_tracker.cc
    target_tracker.cc
    track_runner.cc
    visual_servo.cc
  DEPS
    traverse_util traverse_geometry traverse_io traverse_stereo traverse_odometry
    Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json
    opencv_core opencv_imgproc opencv_tracking
  TESTS
    landmark_tracker_test.cc
    target_tracker_test.cc
    visual_servo_test.cc
  TEST_DEPS
    traverse_sim
)
