traverse_module(image
  SRCS
    gradient.cc
    integral.cc
    pyramid.cc
  DEPS
    traverse_util
    fmt::fmt opencv_core opencv_imgproc
  TESTS
    image_test.cc
)
