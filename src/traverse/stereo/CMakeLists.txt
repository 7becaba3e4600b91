traverse_module(stereo
  SRCS
    sparse_stereo.cc
    triangulation.cc
  DEPS
    traverse_util traverse_camera
    Eigen3::Eigen fmt::fmt opencv_core opencv_imgproc
  TESTS
    sparse_stereo_test.cc
    triangulation_test.cc
)
