# Modules, lowest layer first (ARCHITECTURE.md). A module may link only the
# modules added before it.
if(TRAVERSE_BUILD_TESTS)
  add_subdirectory(${PROJECT_SOURCE_DIR}/tests/support ${CMAKE_BINARY_DIR}/tests/support)
endif()
add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(camera)
add_subdirectory(image)
add_subdirectory(io)
add_subdirectory(features)
add_subdirectory(stereo)
add_subdirectory(odometry)
add_subdirectory(sim)
add_subdirectory(app)

# libtraverse: every module in one link target.
get_property(modules GLOBAL PROPERTY TRAVERSE_MODULES)
add_library(traverse INTERFACE)
target_link_libraries(traverse INTERFACE ${modules})
