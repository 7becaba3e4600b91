// Runs the `traverse` program for end-to-end tests, and the suite shared by
// the tests that damage copies of one simulated traverse.
#pragma once

#include <gtest/gtest.h>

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

class TempDir;

// A test suite on SharedTinySimulation(): Sim() is the shared dataset, Copy()
// a copy of it to damage, Scratch() a folder of the suite's own.
class TinySimulationSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite();
  static void TearDownTestSuite();
  static std::filesystem::path Sim() { return *sim_; }
  static const std::filesystem::path& Scratch();
  // A fresh copy of the dataset as Scratch()/name.
  static std::filesystem::path Copy(const std::string& name);

 private:
  static TempDir* dir_;
  static std::filesystem::path* sim_;
};

}  // namespace traverse::testing
