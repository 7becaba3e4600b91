traverse_module(image
  SRCS
    gradient.cc
    integral.cc
    pyramid.cc
  DEPS
    traverse_camera opencv_imgproc
  TESTS
    image_test.cc
)
