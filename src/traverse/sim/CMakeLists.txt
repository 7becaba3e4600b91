traverse_module(sim
  SRCS
    baked_surface.cc
    gpr_sim.cc
    motion.cc
    noise.cc
    orbital.cc
    placed_rocks.cc
    render.cc
    scenario.cc
    sensors.cc
    simulate.cc
    surface.cc
    terrain.cc
  DEPS
    traverse_util traverse_geometry traverse_camera traverse_io
    Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json opencv_core opencv_imgproc
  TESTS
    baked_surface_test.cc
    gpr_sim_test.cc
    motion_test.cc
    orbital_test.cc
    render_test.cc
    simulate_test.cc
    terrain_test.cc
  TEST_DEPS
    opencv_features2d opencv_imgcodecs
)
