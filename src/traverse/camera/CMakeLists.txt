traverse_module(camera
  SRCS
    cahvor.cc
    pinhole.cc
    stereo_rig.cc
  DEPS
    traverse_util traverse_geometry
    Eigen3::Eigen fmt::fmt spdlog::spdlog opencv_core opencv_calib3d opencv_imgproc
  TESTS
    camera_test.cc
)
