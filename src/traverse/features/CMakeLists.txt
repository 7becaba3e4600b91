traverse_module(features
  SRCS
    feature.cc
    lk_tracker.cc
    matching.cc
    opencv_features.cc
    surf.cc
  DEPS
    traverse_util traverse_image
    Eigen3::Eigen fmt::fmt opencv_core opencv_features2d opencv_video
  TESTS
    features_test.cc
    lk_tracker_test.cc
    surf_test.cc
  TEST_DEPS
    opencv_imgcodecs opencv_imgproc
)
