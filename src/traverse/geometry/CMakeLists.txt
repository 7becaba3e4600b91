traverse_module(geometry
  SRCS
    covariance.cc
    ransac.cc
    rigid3.cc
    se3.cc
    trajectory.cc
  DEPS
    traverse_util Eigen3::Eigen
  TESTS
    geometry_test.cc
    ransac_test.cc
)
