// `traverse simulate` and `traverse demo`: a scenario override out of range
// is one line naming its flag, exit status 2, and nothing is written.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "cli_support.h"
#include "test_support.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

using testing::RunCli;
namespace fs = std::filesystem;

struct BadOverride {
  std::vector<std::string> args;
  std::string message;  // all of stderr, without its newline
};

void ExpectOneLineNamingTheFlag(const BadOverride& c, const fs::path& out) {
  std::vector<std::string> args = c.args;
  args.insert(args.end(), {"--out", out.string()});
  const auto r = RunCli(args);
  EXPECT_EQ(r.exit_code, 2) << c.message << ": " << r.err;
  EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
  EXPECT_EQ(r.err, c.message + "\n");
  EXPECT_FALSE(fs::exists(out)) << c.message;
}

TEST(CliSimulate, OutOfRangeOverridesNameTheirFlag) {
  testing::TempDir dir;
  const std::vector<BadOverride> cases = {
      {{"simulate", "--scenario", "flat-arc", "--arc-deg", "30"},
       "traverse simulate: error: --arc-deg: expected a turn between 45 and 280 degrees"},
      {{"simulate", "--scenario", "flat-arc", "--arc-radius", "20"},
       "traverse simulate: error: --arc-radius: expected a radius between 0.5 and 8 m"},
      {{"simulate", "--scenario", "tiny", "--frames", "-1"},
       "traverse simulate: error: --frames: expected a non-negative frame limit"},
      {{"simulate", "--scenario", "tiny", "--resolution", "640by480"},
       "traverse simulate: error: --resolution: expected WIDTHxHEIGHT, e.g. 640x480 or 1280x960; got '640by480'"},
      {{"simulate", "--scenario", "flat-straight", "--resolution", "320x240"},
       "traverse simulate: error: --resolution: expected no resolution for the fixed 640x480 side camera"},
      {{"simulate", "--scenario", "tiny", "--illumination-change", "0.95"},
       "traverse simulate: error: --illumination-change: expected a relative amplitude in [0, 0.9)"},
      {{"simulate", "--scenario", "tiny", "--bake-cache-mb", "10"},
       "traverse simulate: error: --bake-cache-mb: expected at least 64 MB, got 10"},
      {{"simulate", "--scenario", "tiny", "--renderer", "raster"},
       "traverse simulate: error: --renderer: expected one of baked, exact, got 'raster' (see --help)"},
      // Impossible values are refused, never replaced by the preset's.
      {{"simulate", "--scenario", "flat-straight", "--speed", "0"},
       "traverse simulate: error: --speed: expected a rover speed in (0, 5] m/s"},
      {{"simulate", "--scenario", "flat-arc", "--speed", "-0.1"},
       "traverse simulate: error: --speed: expected a rover speed in (0, 5] m/s"},
      {{"simulate", "--scenario", "flat-arc", "--fps", "0"},
       "traverse simulate: error: --fps: expected a camera rate in (0, 1000] Hz"},
      {{"simulate", "--scenario", "flat-arc", "--arc-deg", "0"},
       "traverse simulate: error: --arc-deg: expected a turn between 45 and 280 degrees"},
      {{"simulate", "--scenario", "flat-arc", "--arc-radius", "-2"},
       "traverse simulate: error: --arc-radius: expected a radius between 0.5 and 8 m"},
      {{"simulate", "--scenario", "tiny", "--illumination-change", "-0.2"},
       "traverse simulate: error: --illumination-change: expected a relative amplitude in [0, 0.9)"},
      // ... and so are values for a scenario they do not apply to.
      {{"simulate", "--scenario", "tiny", "--speed", "0.05"},
       "traverse simulate: error: --speed: expected a flat-straight or flat-arc scenario; tiny sets its own"},
      {{"simulate", "--scenario", "mock-rover", "--fps", "5"},
       "traverse simulate: error: --fps: expected a flat-straight or flat-arc scenario; mock-rover sets its own"},
      {{"simulate", "--scenario", "flat-straight", "--arc-deg", "90"},
       "traverse simulate: error: --arc-deg: expected the flat-arc scenario; flat-straight sets its own"},
      {{"simulate", "--scenario", "tiny", "--relief", "alpine"},
       "traverse simulate: error: --relief: expected one of gentle, rough; got 'alpine'"},
      {{"simulate", "--scenario", "tiny", "--rocks", "sand"},
       "traverse simulate: error: --rocks: expected one of pebbles, boulders; got 'sand'"},
      {{"simulate", "--scenario", "flat-arc", "--rocks", "boulders"},
       "traverse simulate: error: --rocks: expected a scenario on polygon terrain; flat-arc is on flat ground"},
      {{"demo", "--frames", "-1"}, "traverse demo: error: --frames: expected a non-negative frame limit"},
      {{"demo", "--resolution", "12x12"},
       "traverse demo: error: --resolution: expected an image size between 16 and 8192 px per side"},
  };
  int k = 0;
  for (const BadOverride& c : cases) ExpectOneLineNamingTheFlag(c, dir / ("out" + std::to_string(k++)));
}

// A folder no file can be created in (here /proc/self, which exists and
// refuses new entries even to root), and a dataset folder where a file
// stands in the place of an image folder: one line naming the path, exit 2,
// before any work.
TEST(CliOutputs, FoldersThatTakeNoFilesAreOneLineAndExitTwo) {
  const fs::path closed = "/proc/self";
  if (!fs::is_directory(closed)) GTEST_SKIP() << "no /proc on this machine";
  std::vector<std::vector<std::string>> runs = {
      {"simulate", "--scenario", "tiny", "--frames", "2", "--out", (closed / "ds").string()},
      {"demo", "--frames", "3", "--out", (closed / "ws").string()},
  };
  if (fs::exists(testing::DataDir() / "devon_island")) {
    runs.push_back({"odometry", (testing::DataDir() / "devon_island").string(), "--out", (closed / "ws").string()});
  }
  for (const std::vector<std::string>& args : runs) {
    const auto r = RunCli(args);
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.err;
    EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
    // The staging folder cannot be made beside a dataset or demo workspace,
    // nor the workspace of a stage.
    EXPECT_NE(r.err.find("error: /proc/self"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(": --out: expected a folder "), std::string::npos) << r.err;
  }
  // A folder holding other things is never replaced by a product.
  testing::TempDir dir;
  const fs::path out = dir / "ds";
  fs::create_directories(out);
  { std::ofstream(out / "left") << "not a folder"; }
  const auto r = RunCli({"simulate", "--scenario", "tiny", "--frames", "2", "--log-level", "warn", "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(r.err, "traverse simulate: error: " + out.string() +
                       ": --out: expected a new or empty folder, or a previous product of this command (with its "
                       "dataset.json) to replace; it holds other files (left untouched)\n");
  EXPECT_FALSE(fs::exists(out / "dataset.json"));
  EXPECT_EQ(ReadFileBytes(out / "left"), "not a folder");
}

}  // namespace
}  // namespace traverse
