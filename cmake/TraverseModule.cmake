# traverse_module(<name> SRCS ... [DEPS ...] [TESTS ...] [TEST_DEPS ...])
#
# Declares the library target traverse_<name> from an explicit source list,
# linked PUBLIC to DEPS: exactly the traverse_* modules its production files
# include (all above it in ARCHITECTURE.md's layer table) and the external
# targets they use directly; scripts/check_layers.py checks both lists. And,
# when tests are enabled, one GoogleTest program traverse_<name>_test from
# TESTS, also linked to TEST_DEPS (what only the tests use, e.g. traverse_sim
# for ground truth: modules above this one). Every test gets
# TRAVERSE_DATA_DIR in its environment and the label "unit". With
# TRAVERSE_FUZZ, the modules in TRAVERSE_FUZZ_MODULES get libFuzzer's
# coverage instrumentation.
function(traverse_module name)
  cmake_parse_arguments(M "" "" "SRCS;DEPS;TESTS;TEST_DEPS" ${ARGN})
  add_library(traverse_${name} STATIC ${M_SRCS})
  target_include_directories(traverse_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(traverse_${name} PUBLIC ${M_DEPS})
  if(TRAVERSE_FUZZ AND name IN_LIST TRAVERSE_FUZZ_MODULES)
    target_compile_options(traverse_${name} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
  set_property(GLOBAL APPEND PROPERTY TRAVERSE_MODULES traverse_${name})
  if(TRAVERSE_BUILD_TESTS AND M_TESTS)
    add_executable(traverse_${name}_test ${M_TESTS})
    target_link_libraries(traverse_${name}_test PRIVATE traverse_${name}
                          traverse_test_support ${M_TEST_DEPS} GTest::gmock GTest::gtest_main)
    gtest_discover_tests(traverse_${name}_test
      DISCOVERY_TIMEOUT 60
      PROPERTIES LABELS unit ENVIRONMENT "TRAVERSE_DATA_DIR=${TRAVERSE_DATA_DIR}")
  endif()
endfunction()
