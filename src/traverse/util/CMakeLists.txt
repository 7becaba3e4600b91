traverse_module(util
  SRCS
    atomic_file.cc
    check.cc
    error.cc
    log.cc
    progress.cc
    text.cc
    thread_pool.cc
  DEPS
    spdlog::spdlog CLI11::CLI11 nlohmann_json::nlohmann_json Threads::Threads
  TESTS
    options_test.cc
    util_test.cc
)
