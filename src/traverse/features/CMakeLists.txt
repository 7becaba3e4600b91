traverse_module(features
  SRCS
    feature.cc
    lk_tracker.cc
    matching.cc
    opencv_features.cc
    surf.cc
  DEPS
    traverse_io traverse_image opencv_features2d opencv_video
  TESTS
    features_test.cc
    lk_tracker_test.cc
    surf_test.cc
)
