// Runs the `traverse` program for end-to-end tests.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace traverse::testing {

struct CliResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

// Runs `traverse args...` (arguments are shell-quoted) and captures both streams.
CliResult RunCli(const std::vector<std::string>& args);

// Number of non-empty lines.
int CountLines(const std::string& text);

// The simulated `tiny` traverse (13 stereo pairs at 320x240, wheels, IMU,
// ground truth), simulated once per build of the CLI and shared by the test
// processes (SharedFixture); tests damage copies of it, never it.
std::filesystem::path SharedTinySimulation();

}  // namespace traverse::testing
