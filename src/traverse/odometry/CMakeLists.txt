traverse_module(odometry
  SRCS
    dead_reckoning.cc
    devon_odometry.cc
    image_source.cc
    metrics.cc
    mono_vo.cc
    motion_estimation.cc
    odometry_report.cc
    stereo_vo.cc
    vo_runner.cc
  DEPS
    traverse_util traverse_geometry traverse_camera traverse_image traverse_io traverse_features traverse_stereo
    Eigen3::Eigen fmt::fmt spdlog::spdlog nlohmann_json::nlohmann_json
    opencv_core opencv_calib3d opencv_imgcodecs opencv_imgproc
  TESTS
    dead_reckoning_test.cc
    metrics_test.cc
    mono_vo_test.cc
    motion_estimation_test.cc
    stereo_vo_test.cc
    vo_runner_test.cc
  TEST_DEPS
    traverse_sim
)
