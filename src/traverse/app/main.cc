// traverse: one binary, one subcommand per stage (DESIGN.md "Command line").
#include <cstdio>
#include <cstring>
#include <string>

#include <opencv2/core/utils/logger.hpp>

#include "traverse/app/command.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"

namespace {

struct CommandEntry {
  const char* name;
  const char* summary;
  int (*run)(int argc, char** argv);
};

constexpr CommandEntry kCommands[] = {
    {"simulate", "synthetic Mars-analogue traverse with full ground truth (images, IMU, wheels, GPR, orbital)",
     traverse::app::RunSimulate},
    {"odometry", "the rover's trajectory from stereo visual odometry or wheel + gyro dead reckoning",
     traverse::app::RunOdometry},
    {"track", "follow a designated target through a stereo dataset (NCC + affine templates + stereo)",
     traverse::app::RunTrack},
    {"eval", "ATE / RPE / % of distance / KITTI segment errors of a trajectory against ground truth",
     traverse::app::RunEval},
    {"info", "describe a dataset folder, PDS3 camera product or trajectory (validating it)",
     traverse::app::RunInfo},
    {"demo", "run the built-in demonstration and print its results", traverse::app::RunDemo},
};

void PrintUsage(std::FILE* out) {
  std::fprintf(out, "usage: traverse <command> [options]   (traverse <command> --help for its options)\n\n");
  for (const CommandEntry& c : kCommands) std::fprintf(out, "  %-10s %s\n", c.name, c.summary);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    PrintUsage(stderr);
    return traverse::kExitBadInput;
  }
  const std::string name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    PrintUsage(stdout);
    return 0;
  }
  if (name == "--version") {
    std::printf("traverse %s\n", TRAVERSE_VERSION);
    return 0;
  }
  for (const CommandEntry& c : kCommands) {
    if (name == c.name) {
      traverse::InitLogging("info");
      // OpenCV would print its own warnings on stderr; every failure it can
      // meet is reported by our readers in one line of their own.
      cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
      // The subcommand sees "traverse <name>" as its program name.
      std::string program = "traverse " + name;
      argv[1] = program.data();
      return c.run(argc - 1, argv + 1);
    }
  }
  std::fprintf(stderr, "traverse: error: unknown command '%s' (see traverse --help)\n", name.c_str());
  return traverse::kExitBadInput;
}
