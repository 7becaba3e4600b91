add_library(traverse_test_support STATIC test_support.cc)
target_include_directories(traverse_test_support PUBLIC ${PROJECT_SOURCE_DIR}/tests/support ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(traverse_test_support PUBLIC GTest::gtest)
target_compile_definitions(traverse_test_support PRIVATE
  TRAVERSE_DEFAULT_DATA_DIR="${TRAVERSE_DATA_DIR}"
  TRAVERSE_TEST_CACHE_DIR="${CMAKE_BINARY_DIR}/test-cache")
