# Google Benchmark programs, one per hot path. Run them from a Release build
# (`make bench`); the test preset builds them only to keep them compiling.
function(traverse_bench name)
  cmake_parse_arguments(B "" "" "DEPS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${B_DEPS} benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE TRAVERSE_DEFAULT_DATA_DIR="${TRAVERSE_DATA_DIR}")
endfunction()

traverse_bench(bench_camera DEPS traverse_camera)
traverse_bench(bench_metrics DEPS traverse_odometry)
traverse_bench(bench_features DEPS traverse_features opencv_imgcodecs opencv_imgproc)
traverse_bench(bench_motion DEPS traverse_odometry)
traverse_bench(bench_render DEPS traverse_sim)
traverse_bench(bench_vo DEPS traverse_odometry traverse_sim)
traverse_bench(bench_io DEPS traverse_io opencv_imgcodecs opencv_imgproc)
traverse_bench(bench_tracking DEPS traverse_tracking traverse_sim)
