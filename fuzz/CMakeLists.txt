# libFuzzer targets for the parsers of external formats. Built with
# -DTRAVERSE_FUZZ=ON (clang); each is also run briefly as a test (label
# "fuzz") from its seed corpus in fuzz/corpus/<name>/.
#
#   traverse_fuzzer(<name> SRCS ... DEPS ... [MAX_LEN <bytes>])
#
# MAX_LEN (default 8192) bounds the inputs of that test run, for targets whose
# seeds or interesting inputs are larger (deeply nested JSON, attached labels).
function(traverse_fuzzer name)
  cmake_parse_arguments(F "" "MAX_LEN" "SRCS;DEPS" ${ARGN})
  if(NOT F_MAX_LEN)
    set(F_MAX_LEN 8192)
  endif()
  add_executable(${name} ${F_SRCS})
  target_link_libraries(${name} PRIVATE ${F_DEPS})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set(work ${CMAKE_CURRENT_BINARY_DIR}/corpus_work/${name})
  # A fixed seed and a fixed number of runs: the same inputs every time.
  # New inputs go to the build tree's work folder, never into the sources.
  add_test(NAME fuzz.${name}
           COMMAND sh -c "rm -rf '${work}' && mkdir -p '${work}' && exec '$<TARGET_FILE:${name}>' -seed=1 -runs=20000 -max_len=${F_MAX_LEN} -rss_limit_mb=2048 '${work}' '${corpus}'")
  set_tests_properties(fuzz.${name} PROPERTIES LABELS fuzz TIMEOUT 300)
endfunction()

traverse_fuzzer(trajectory_fuzzer SRCS trajectory_fuzzer.cc DEPS traverse_io)
traverse_fuzzer(pds3_label_fuzzer SRCS pds3_label_fuzzer.cc DEPS traverse_io)
traverse_fuzzer(dt1_fuzzer SRCS dt1_fuzzer.cc DEPS traverse_io)
traverse_fuzzer(dataset_fuzzer SRCS dataset_fuzzer.cc DEPS traverse_io MAX_LEN 65536)
traverse_fuzzer(devon_fuzzer SRCS devon_fuzzer.cc DEPS traverse_io)
traverse_fuzzer(pds3_image_fuzzer SRCS pds3_image_fuzzer.cc DEPS traverse_io MAX_LEN 65536)
traverse_fuzzer(cahvor_fuzzer SRCS cahvor_fuzzer.cc DEPS traverse_camera MAX_LEN 1024)
traverse_fuzzer(kitti_fuzzer SRCS kitti_fuzzer.cc DEPS traverse_io)
