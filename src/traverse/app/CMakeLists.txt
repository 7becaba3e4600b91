traverse_module(app
  SRCS
    command.cc
    demo_command.cc
    eval_command.cc
    info_command.cc
    odometry_command.cc
    simulate_command.cc
    track_command.cc
  DEPS
    traverse_util traverse_camera traverse_io traverse_sim traverse_odometry traverse_tracking
    CLI11::CLI11 fmt::fmt opencv_core
)
target_compile_definitions(traverse_app PRIVATE TRAVERSE_DEFAULT_DATA_DIR="${TRAVERSE_DATA_DIR}")

# The `traverse` program, at the top of the build folder.
add_executable(traverse_cli main.cc)
target_link_libraries(traverse_cli PRIVATE traverse_app)
target_compile_definitions(traverse_cli PRIVATE TRAVERSE_VERSION="${PROJECT_VERSION}")
set_target_properties(traverse_cli PROPERTIES OUTPUT_NAME traverse RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
