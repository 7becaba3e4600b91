// `traverse track` on the start of a simulated targeted approach (the first
// 6 stops at 480x360, 10 m to 9.2 m from the rock, the mast aimed from the
// rover's own dead-reckoned estimate): the designated point from dataset.json followed
// against ground truth, the products, and bad designations refused with one
// line and exit status 2.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_support.h"
#include "test_support.h"
#include "traverse/io/csv.h"
#include "traverse/util/atomic_file.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

using testing::RunCli;
namespace fs = std::filesystem;

fs::path Approach() {
  return testing::SharedFixture("cli-sim-approach", TRAVERSE_CLI, [](const fs::path& d) {
           const auto r = RunCli({"simulate", "--scenario", "target-approach", "--frames", "6", "--resolution", "480x360", "--out",
                                  (d / "sim").string(), "--threads", "2", "--log-level", "warn"});
           if (r.exit_code != 0) throw std::runtime_error("traverse simulate failed: " + r.err);
         }) /
         "sim";
}

nlohmann::json ReadJson(const fs::path& p) { return nlohmann::json::parse(ReadFileBytes(p)); }

TEST(CliTrack, FollowsTheDatasetsTargetAgainstGroundTruth) {
  testing::TempDir dir;
  const fs::path ws = dir.path() / "ws";
  const auto r = RunCli({"track", Approach().string(), "--out", ws.string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = ReadJson(ws / "track.json");
  const nlohmann::json& s = j.at("summary");
  EXPECT_EQ(j.at("tracker"), "traverse");
  EXPECT_EQ(j.at("motion"), "deadreckoning");
  EXPECT_EQ(s.at("frames"), 6);
  EXPECT_EQ(s.at("lost_frames"), 0);
  EXPECT_EQ(s.at("tracked"), 6);
  // 9.2 m from the rock, 1.6 cm per pixel: within a pixel, and the stereo
  // point within 3 % of the range.
  EXPECT_LT(s.at("final_px_error").get<double>(), 1.0);
  EXPECT_LT(s.at("max_px_error").get<double>(), 1.5);
  EXPECT_LT(s.at("final_3d_error_m").get<double>(), 0.03 * s.at("final_range_m").get<double>());
  const CsvTable csv = ReadCsv(ws / "track.csv", {"frame", "u", "v", "X", "Y", "Z", "status", "fallback", "ncc",
                                                 "pan_rad", "tilt_rad", "true_u", "true_v", "px_error"});
  ASSERT_EQ(csv.num_rows(), 6u);
  for (size_t k = 0; k < csv.num_rows(); ++k) EXPECT_EQ(csv.String(k, "status"), "tracked") << k;
  // Overlays of the designation and the last three frames.
  for (const char* f : {"000000.png", "000003.png", "000004.png", "000005.png"}) {
    EXPECT_TRUE(fs::is_regular_file(ws / "overlay" / f)) << f;
  }
  EXPECT_FALSE(fs::exists(ws / "overlay" / "000002.png"));
  // A second run replaces the first (the stage's files, its manifest last).
  const auto again = RunCli({"track", Approach().string(), "--out", ws.string(), "--quiet", "--overlays", "0"});
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_FALSE(fs::exists(ws / "overlay" / "000005.png"));
}

TEST(CliTrack, ComparisonTrackersRunOnTheSameDesignation) {
  testing::TempDir dir;
  const auto r = RunCli({"track", Approach().string(), "--out", (dir.path() / "ws").string(), "--tracker", "csrt",
                         "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = ReadJson(dir.path() / "ws" / "track.json");
  EXPECT_EQ(j.at("tracker"), "csrt");
  EXPECT_EQ(j.at("summary").at("frames"), 6);
  EXPECT_TRUE(j.at("summary").contains("final_px_error"));
}

TEST(CliTrack, BadDesignationsAreOneLineAndExitTwo) {
  testing::TempDir dir;
  const std::string sim = Approach().string();
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--target", "700,100"}, "traverse track: error: --target: expected a pixel inside the 480x360 image, got (700, 100)"},
      {{"--target", "5,200"}, "traverse track: error: --target: expected a pixel at least 21 px inside the image border"},
      {{"--target", "north"}, "traverse track: error: --target: expected a pixel U,V (two finite numbers"},
      {{"--target", "240,40"}, "traverse track: error: --target: expected a point with a stereo match"},
      {{"--frame", "99"}, "traverse track: error: --frame: expected a frame in [0, 5], got 99"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"track", sim, "--out", (dir.path() / "ws").string()};
    args.insert(args.end(), c.args.begin(), c.args.end());
    const auto r = RunCli(args);
    EXPECT_EQ(r.exit_code, 2) << c.message << ": " << r.err;
    EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind(c.message, 0), 0u) << r.err;
    EXPECT_FALSE(fs::exists(dir.path() / "ws" / "track.json")) << c.message;
  }
}

// A designation from dataset.json that cannot be tracked names the manifest's
// field, not an option the user never gave.
TEST(CliTrack, ADatasetDesignationOnTheSkyNamesTheManifest) {
  testing::TempDir dir;
  const fs::path sim = dir.path() / "sim";
  fs::copy(Approach(), sim, fs::copy_options::recursive);
  nlohmann::json manifest = ReadJson(sim / "dataset.json");
  manifest["target"]["pixel"] = {240.0, 40.0};
  WriteFileAtomic(sim / "dataset.json", manifest.dump(2));
  const auto r = RunCli({"track", sim.string(), "--out", (dir.path() / "ws").string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
  const std::string expected = "traverse track: error: " + (sim / "dataset.json").string() +
                               ": target.pixel: expected a point with a stereo match";
  EXPECT_EQ(r.err.rfind(expected, 0), 0u) << r.err;
  EXPECT_FALSE(fs::exists(dir.path() / "ws" / "track.json"));
}

}  // namespace
}  // namespace traverse
