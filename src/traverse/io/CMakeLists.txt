traverse_module(io
  SRCS
    csv.cc
    dataset.cc
    devon.cc
    geotiff.cc
    image_file.cc
    gpr_dt1.cc
    json_file.cc
    kitti.cc
    msl.cc
    pds3.cc
    trajectory_io.cc
  DEPS
    traverse_util traverse_geometry traverse_camera
    Eigen3::Eigen fmt::fmt spdlog::spdlog nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs opencv_imgproc PNG::PNG GDAL::GDAL
  TESTS
    dataset_test.cc
    devon_test.cc
    geotiff_test.cc
    image_file_test.cc
    json_file_test.cc
    gpr_dt1_test.cc
    kitti_test.cc
    msl_test.cc
    pds3_test.cc
    trajectory_io_test.cc
)
