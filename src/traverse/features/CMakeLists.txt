traverse_module(features
  SRCS
    feature.cc
    matching.cc
    opencv_features.cc
    surf.cc
  DEPS
    traverse_io traverse_image opencv_features2d
  TESTS
    features_test.cc
    surf_test.cc
)
