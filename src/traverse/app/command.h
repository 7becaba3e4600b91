// Shared plumbing of the `traverse` subcommands: one table from names to
// RunX(argc, argv) functions (main.cc), one error-handling wrapper that maps
// bad input to one line on stderr and exit status 2, and the workspace setup
// (folder, run.log with the command line). No algorithm lives in app/.
#pragma once

#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <string>

namespace traverse::app {

// Parses argv with `cli` and runs `body`. Returns the process exit status:
// 0 on success or --help; 2 for a command-line error or traverse::Error (one
// line on stderr naming file/option, field and expectation); 1 for an
// unexpected internal error.
int RunCommand(CLI::App& cli, int argc, char** argv, const std::function<int()>& body);

// Creates the workspace folder and appends this run's messages to its
// run.log, starting with the full command line.
void OpenWorkspace(const std::filesystem::path& dir, int argc, char** argv);

// Adds the common --log-level option.
void AddCommonOptions(CLI::App& cli, std::string* log_level);

int RunEval(int argc, char** argv);
int RunDemo(int argc, char** argv);
int RunInfo(int argc, char** argv);
int RunOdometry(int argc, char** argv);
int RunSimulate(int argc, char** argv);

}  // namespace traverse::app
