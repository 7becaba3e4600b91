# Modules, lowest layer first, in the order of ARCHITECTURE.md's layer table.
# A module links exactly the modules its production files include, all added
# before it; scripts/check_layers.py (ctest label "lint") keeps the table, the
# includes and the DEPS lists in agreement.
if(TRAVERSE_BUILD_TESTS)
  add_subdirectory(${PROJECT_SOURCE_DIR}/tests/support ${CMAKE_BINARY_DIR}/tests/support)
endif()
add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(camera)
add_subdirectory(image)
add_subdirectory(io)
add_subdirectory(sim)
add_subdirectory(features)
add_subdirectory(stereo)
add_subdirectory(odometry)
add_subdirectory(tracking)
add_subdirectory(app)

# libtraverse: every module in one link target.
get_property(modules GLOBAL PROPERTY TRAVERSE_MODULES)
add_library(traverse INTERFACE)
target_link_libraries(traverse INTERFACE ${modules})
