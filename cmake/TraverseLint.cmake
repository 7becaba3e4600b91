# Lint tests.
#
#   lint.layers      (label "lint", run by `make test` with the others)
#                    scripts/check_layers.py: includes, CMake DEPS and
#                    ARCHITECTURE.md's layer table agree.
#   lint.clang_tidy  (label "tidy", run by `make lint`, which CI runs after
#                    `make test`) clang-tidy (.clang-tidy) over the production
#                    sources of every module (src/traverse/<module>/*.cc, not
#                    the tests), from this build's compile_commands.json; any
#                    finding fails. About four minutes on two cores: kept out of
#                    the test phase so that tests report fast.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME lint.layers COMMAND Python3::Interpreter ${PROJECT_SOURCE_DIR}/scripts/check_layers.py ${PROJECT_SOURCE_DIR})
set_tests_properties(lint.layers PROPERTIES LABELS lint TIMEOUT 60)

# clang-tidy reads the compile commands that CMAKE_EXPORT_COMPILE_COMMANDS
# (top-level CMakeLists.txt) writes.
find_program(TRAVERSE_CLANG_TIDY NAMES clang-tidy-14 clang-tidy)
find_program(TRAVERSE_RUN_CLANG_TIDY NAMES run-clang-tidy-14 run-clang-tidy)
if(TRAVERSE_CLANG_TIDY AND TRAVERSE_RUN_CLANG_TIDY)
  add_test(NAME lint.clang_tidy
           COMMAND ${TRAVERSE_RUN_CLANG_TIDY} -clang-tidy-binary ${TRAVERSE_CLANG_TIDY} -p ${CMAKE_BINARY_DIR}
                   -quiet -j 2 "^${PROJECT_SOURCE_DIR}/src/traverse/[a-z_]+/[a-z0-9_]+(?<!_test)\\.cc$")
  # It runs two clang-tidy processes: ctest counts both against its -j.
  set_tests_properties(lint.clang_tidy PROPERTIES LABELS tidy PROCESSORS 2 TIMEOUT 900)
else()
  add_test(NAME lint.clang_tidy COMMAND ${CMAKE_COMMAND} -E echo
           "clang-tidy / run-clang-tidy not found: run scripts/install-deps.sh")
  set_tests_properties(lint.clang_tidy PROPERTIES LABELS tidy WILL_FAIL ON)
endif()
