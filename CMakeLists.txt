cmake_minimum_required(VERSION 3.25)
project(traverse VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# Modules form a strict layer order (ARCHITECTURE.md); CMake refuses cycles.
set_property(GLOBAL PROPERTY GLOBAL_DEPENDS_NO_CYCLES ON)

option(TRAVERSE_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(TRAVERSE_FUZZ "Build libFuzzer targets for the external-format parsers (clang only)" OFF)
option(TRAVERSE_BUILD_TESTS "Build the unit and end-to-end tests" ON)
option(TRAVERSE_BUILD_BENCH "Build the Google Benchmark programs" ON)
set(TRAVERSE_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder of the real data sets read by tests (absent: those tests are skipped)")

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

if(TRAVERSE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(TRAVERSE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TRAVERSE_FUZZ needs clang (libFuzzer); configure with the 'test' preset")
  endif()
  # Coverage instrumentation for the library code the fuzzers drive (the
  # modules traverse_io links; traverse_module adds it to those), not for
  # every module: instrumenting the estimators too made the sanitizer tests
  # several times slower for no fuzzing benefit.
  set(TRAVERSE_FUZZ_MODULES util geometry camera io)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d video tracking)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(GDAL REQUIRED)
find_package(PNG REQUIRED)
find_package(Threads REQUIRED)
if(TRAVERSE_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  enable_testing()
endif()
if(TRAVERSE_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()

include(cmake/TraverseModule.cmake)

add_subdirectory(src/traverse)
if(TRAVERSE_BUILD_TESTS)
  add_subdirectory(tests)
  include(cmake/TraverseLint.cmake)
endif()
if(TRAVERSE_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(TRAVERSE_FUZZ)
  add_subdirectory(fuzz)
endif()
