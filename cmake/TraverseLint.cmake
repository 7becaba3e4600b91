# Lint tests (ctest label "lint"), run by `make test` with the others.
#
#   lint.layers      scripts/check_layers.py: includes, CMake DEPS and
#                    ARCHITECTURE.md's layer table agree.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME lint.layers COMMAND Python3::Interpreter ${PROJECT_SOURCE_DIR}/scripts/check_layers.py ${PROJECT_SOURCE_DIR})
set_tests_properties(lint.layers PROPERTIES LABELS lint TIMEOUT 60)
