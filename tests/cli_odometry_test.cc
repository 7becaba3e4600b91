// `traverse odometry` end to end: stereo VO on a simulated traverse against
// its ground truth, flagged fallbacks for corrupt frames, the real Devon
// Island matches, and bad input -> one line, exit 2.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numbers>
#include <stdexcept>
#include <nlohmann/json.hpp>

#include <opencv2/imgcodecs.hpp>

#include "cli_support.h"
#include "test_support.h"
#include "traverse/io/dataset.h"
#include "traverse/io/json_file.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/odometry/devon_odometry.h"
#include "traverse/odometry/vo_runner.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

using testing::RunCli;
using testing::WriteText;
namespace fs = std::filesystem;

nlohmann::json ReadJson(const fs::path& p) { return nlohmann::json::parse(ReadFileBytes(p)); }

// A report without what differs between two runs of the same input: the
// timings, and the command line's option record.
nlohmann::json WithoutTimings(nlohmann::json j) {
  if (j.is_object()) {
    j.erase("ms");
    j.erase("mean_ms_per_frame");
    for (auto& [key, value] : j.items()) value = WithoutTimings(value);
  } else if (j.is_array()) {
    for (auto& value : j) value = WithoutTimings(value);
  }
  return j;
}
nlohmann::json Comparable(nlohmann::json j) {
  j["settings"].erase("options");
  return WithoutTimings(std::move(j));
}

// One simulated `tiny` traverse (3 m, 13 stereo pairs at 320x240, wheels,
// IMU, ground truth) shared by the tests of this file.
using CliOdometry = testing::TinySimulationSuite;

TEST_F(CliOdometry, StereoVoFollowsTheGroundTruth) {
  const fs::path ws = Scratch() / "ws-stereo";
  const auto r = RunCli({"odometry", Sim().string(), "--method", "stereo", "--out", ws.string(), "--quiet",
                         "--kitti-poses"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = ReadJson(ws / "odometry.json");
  const nlohmann::json& s = j["summary"];
  EXPECT_EQ(s["frames"], 13);
  EXPECT_EQ(s["failed_steps"], 0);
  EXPECT_GT(s["mean_ms_per_frame"].get<double>(), 0.0);
  // 3 m at 320x240: under 1 % of distance (observed 0.35 %).
  EXPECT_NEAR(s["distance_m"].get<double>(), 3.0, 0.05);
  EXPECT_LT(s["final_error_pct"].get<double>(), 1.0);
  ASSERT_EQ(j["frames"].size(), 13u);
  for (size_t k = 1; k < j["frames"].size(); ++k) {
    const nlohmann::json& f = j["frames"][k];
    EXPECT_TRUE(f["vo"]["ok"].get<bool>()) << k;
    EXPECT_GE(f["vo"]["inliers"].get<int>(), 10) << k;
    EXPECT_FALSE(f.contains("fallback")) << k;
  }
  // The products open in the trajectory readers, and `traverse eval`
  // agrees with the summary.
  EXPECT_EQ(ReadTumTrajectory(ws / "trajectory.tum").size(), 13u);
  EXPECT_EQ(ReadKittiPoses(ws / "trajectory.kitti").size(), 13u);
  const auto e = RunCli({"eval", "--gt", (Sim() / "groundtruth.tum").string(), "--est", (ws / "trajectory.tum").string(),
                         "--json"});
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_NEAR(nlohmann::json::parse(e.out)["final_error_pct"].get<double>(), s["final_error_pct"].get<double>(), 1e-6);  // TUM files keep 9 digits
}

// odometry.json is the typed report's ToJson: the command writes what
// RunOdometry returns, with every key docs/odometry.md lists, and the
// records agree with the trajectory and the summary.
TEST_F(CliOdometry, OdometryJsonIsTheTypedReport) {
  const fs::path ws = Scratch() / "ws-report";
  const auto r = RunCli({"odometry", Sim().string(), "--out", ws.string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json file = ReadJson(ws / "odometry.json");
  const OdometryReport report = RunOdometry(ReadDataset(Sim()), OdometryRunOptions{});
  EXPECT_EQ(Comparable(file), Comparable(report.ToJson()));
  EXPECT_TRUE(file["settings"]["options"].contains("prior-radius"));

  for (const char* key : {"method", "dataset", "frames", "stereo"}) EXPECT_TRUE(file["settings"].contains(key)) << key;
  for (const char* key : {"features", "stereo_matching", "rectified_input", "focal_px", "baseline_m", "prior"}) {
    EXPECT_TRUE(file["settings"]["stereo"].contains(key)) << key;
  }
  for (const char* key : {"method", "status", "frames", "failed_steps", "distance_m", "mean_ms_per_frame",
                          "fallbacks", "final_error_pct", "ate_rmse_m"}) {
    EXPECT_TRUE(file["summary"].contains(key)) << key;
  }
  EXPECT_TRUE(file.contains("eval"));
  ASSERT_EQ(report.frames.size(), 13u);
  ASSERT_EQ(report.trajectory.size(), 13u);
  for (size_t k = 0; k < report.frames.size(); ++k) {
    const FrameRecord& f = report.frames[k];
    const nlohmann::json& jf = file["frames"][k];
    for (const char* key : {"index", "t", "pose", "vo"}) EXPECT_TRUE(jf.contains(key)) << k << " " << key;
    for (const char* key : {"ok", "features", "stereo_points", "temporal_matches", "tracked", "inliers", "ms"}) {
      EXPECT_TRUE(jf["vo"].contains(key)) << k << " " << key;
    }
    EXPECT_EQ(f.world_from_rover.translation, report.trajectory[k].pose.translation);
    EXPECT_EQ(f.status, k == 0 ? FrameStatus::kOrigin : FrameStatus::kEstimated) << k;
    ASSERT_TRUE(f.stereo.has_value());
    if (k > 0) {
      // The step covariance, taken to the rover frame, is a covariance.
      ASSERT_TRUE(f.step_covariance.has_value()) << k;
      EXPECT_GT(f.step_covariance->ldlt().vectorD().minCoeff(), 0.0) << k;
      EXPECT_EQ(f.reference_index, static_cast<int64_t>(k - 1));
    }
  }
  EXPECT_EQ(report.summary.status, OdometryStatus::kAllStepsEstimated);
  EXPECT_EQ(file["summary"]["status"], "all_steps_estimated");
  ASSERT_TRUE(report.summary.eval.has_value());
  EXPECT_EQ(report.summary.eval->final_error_pct, file["summary"]["final_error_pct"].get<double>());
  // The KITTI export is the left camera's poses: the first is the identity.
  const std::vector<Rigid3d> cams = CameraPoses(report);
  ASSERT_EQ(cams.size(), 13u);
  EXPECT_LT(cams.front().translation.norm(), 1e-12);
}

TEST_F(CliOdometry, DeadReckoningFromWheelsAndGyro) {
  const fs::path ws = Scratch() / "ws-dr";
  const auto r = RunCli({"odometry", Sim().string(), "--method", "deadreckoning", "--out", ws.string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json s = ReadJson(ws / "odometry.json")["summary"];
  EXPECT_EQ(s["frames"], 13);
  // Wheel slip makes the odometer over-count; the error is real but bounded.
  EXPECT_GT(s["final_error_pct"].get<double>(), 0.0);
  EXPECT_LT(s["final_error_pct"].get<double>(), 60.0);
}

TEST_F(CliOdometry, CorruptBlackAndDuplicatedFramesAreFlaggedFallbacks) {
  const fs::path ds_dir = Copy("damaged");
  const Dataset ds = ReadDataset(ds_dir);
  // Frame 4: bytes that decode as no image; frame 7: a black frame; frame 10:
  // a copy of frame 9.
  WriteText(ds.ImagePath(ds.frames[4].left), "not a png");
  const cv::Mat like = cv::imread(ds.ImagePath(ds.frames[7].left).string(), cv::IMREAD_UNCHANGED);
  ASSERT_TRUE(cv::imwrite(ds.ImagePath(ds.frames[7].left).string(), cv::Mat::zeros(like.size(), like.type())));
  fs::copy_file(ds.ImagePath(ds.frames[9].left), ds.ImagePath(ds.frames[10].left), fs::copy_options::overwrite_existing);
  fs::copy_file(ds.ImagePath(ds.frames[9].right), ds.ImagePath(ds.frames[10].right), fs::copy_options::overwrite_existing);
  const fs::path ws = Scratch() / "ws-damaged";
  const auto r = RunCli({"odometry", ds_dir.string(), "--out", ws.string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = ReadJson(ws / "odometry.json");
  EXPECT_EQ(j["summary"]["failed_steps"], 3);
  EXPECT_EQ(j["summary"]["status"], "some_steps_fell_back");
  EXPECT_EQ(j["frames"][4]["fallback"], "deadreckoning");
  EXPECT_NE(j["frames"][4]["reason"].get<std::string>().find("unreadable"), std::string::npos);
  EXPECT_EQ(j["frames"][7]["fallback"], "deadreckoning");
  EXPECT_NE(j["frames"][7]["reason"].get<std::string>().find("black"), std::string::npos);
  EXPECT_EQ(j["frames"][10]["fallback"], "deadreckoning");
  EXPECT_NE(j["frames"][10]["reason"].get<std::string>().find("duplicated"), std::string::npos);
  // The next frames are measured against the last good one: VO resumes.
  EXPECT_TRUE(j["frames"][5]["vo"]["ok"].get<bool>());
  EXPECT_EQ(j["frames"][5]["vo"]["reference"], 3);
  EXPECT_TRUE(j["frames"][8]["vo"]["ok"].get<bool>());
  EXPECT_EQ(j["frames"][8]["vo"]["reference"], 6);
  EXPECT_TRUE(j["frames"][11]["vo"]["ok"].get<bool>());
  EXPECT_LT(j["summary"]["final_error_pct"].get<double>(), 2.0);
}

TEST_F(CliOdometry, BadInputIsOneLineAndExitTwo) {
  {  // A missing right image.
    const fs::path d = Copy("no-right");
    const Dataset ds = ReadDataset(d);
    fs::remove(ds.ImagePath(ds.frames[3].right));
    const auto r = RunCli({"odometry", d.string(), "--out", (Scratch() / "ws-bad1").string(), "--quiet"});
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(ds.frames[3].right), std::string::npos) << r.err;
  }
  {  // A calibration with zero baseline: the right camera where the left is.
    const fs::path d = Copy("zero-baseline");
    nlohmann::json m = ReadJson(d / "dataset.json");
    nlohmann::json* left = nullptr;
    nlohmann::json* right = nullptr;
    for (nlohmann::json& c : m["cameras"]) (c["name"] == "left" ? left : right) = &c;
    ASSERT_TRUE(left && right);
    (*right)["rover_from_camera"] = (*left)["rover_from_camera"];
    WriteText(d / "dataset.json", m.dump(2));
    const auto r = RunCli({"odometry", d.string(), "--out", (Scratch() / "ws-bad2").string(), "--quiet"});
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("baseline"), std::string::npos) << r.err;
  }
  {  // Unknown method and detector.
    const auto r = RunCli({"odometry", Sim().string(), "--method", "lidar", "--out", (Scratch() / "ws-bad3").string()});
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("--method: expected one of stereo, mono, deadreckoning, got 'lidar'"), std::string::npos)
        << r.err;
    const auto f = RunCli({"odometry", Sim().string(), "--features", "akaze", "--out", (Scratch() / "ws-bad4").string()});
    EXPECT_EQ(f.exit_code, 2);
    EXPECT_EQ(testing::CountLines(f.err), 1) << f.err;
    EXPECT_NE(f.err.find("--features: expected one of usurf, surf, sift, orb, got 'akaze'"), std::string::npos)
        << f.err;
  }
}

// A value out of range is one line naming the flag as the user typed it,
// whichever options struct checks it (the field-named checks of features,
// stereo VO, RANSAC, refinement, motion and the run itself); nothing is written.
TEST_F(CliOdometry, OutOfRangeOptionsNameTheirFlag) {
  struct Case {
    std::vector<std::string> flags;
    std::string expected;  // the start of the message after "traverse odometry: error: "
  };
  const std::vector<Case> cases = {
      {{"--max-frames", "-2"}, "--max-frames: expected a count >= 0, got -2"},
      {{"--stereo-matching", "sgm"}, "--stereo-matching: expected one of correlation, descriptor"},
      {{"--surf-octaves", "9"}, "--surf-octaves: expected 1 to 6 octaves, got 9"},
      {{"--features", "sift", "--sift-edge-threshold", "0.5"}, "--sift-edge-threshold: expected a ratio above 1"},
      {{"--features", "orb", "--orb-scale-factor", "1"}, "--orb-scale-factor: expected a ratio above 1"},
      {{"--match-ratio", "1.5"}, "--match-ratio: expected a ratio in (0, 1]"},
      {{"--stereo-ratio", "0"}, "--stereo-ratio: expected a ratio in (0, 1]"},
      {{"--bucket-features", "0"}, "--bucket-features: expected at least 1"},
      {{"--prior-radius", "0"}, "--prior-radius: expected a positive radius [px]"},
      {{"--ransac-confidence", "1"}, "--ransac-confidence: expected a probability in (0, 1)"},
      {{"--ransac-max-iterations", "10"}, "--ransac-min-iterations: expected between 0 and max_iterations (10)"},
      {{"--ransac-inlier-probability", "0"}, "--ransac-inlier-probability: expected a probability in (0, 1)"},
      {{"--ml-max-iterations", "0"}, "--ml-max-iterations: expected at least 1"},
      {{"--min-inliers", "2"}, "--min-inliers: expected at least 3"},
  };
  int k = 0;
  for (const Case& c : cases) {
    const fs::path ws = Scratch() / ("ws-range" + std::to_string(k++));
    std::vector<std::string> args = {"odometry", Sim().string(), "--out", ws.string(), "--quiet"};
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    const auto r = RunCli(args);
    EXPECT_EQ(r.exit_code, 2) << c.expected << ": " << r.err;
    EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("traverse odometry: error: " + c.expected, 0), 0u) << r.err;
    EXPECT_FALSE(fs::exists(ws / "trajectory.tum")) << c.expected;
  }
}

TEST(CliOdometryDevon, RealMatchesGiveAPlausibleForwardTraverse) {
  TRV_REQUIRE_DATA("devon_island");
  testing::TempDir dir;
  const auto r = RunCli({"odometry", (testing::DataDir() / "devon_island").string(), "--out", (dir / "ws").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = ReadJson(dir / "ws" / "odometry.json");
  const nlohmann::json& s = j["summary"];
  EXPECT_EQ(s["frames"], 101);
  EXPECT_EQ(s["failed_steps"], 0);
  // A pushcart moving forward every frame by 2 to 50 cm (the per-step
  // bounds motion_estimation_test.cc checks), mostly straight ahead.
  const double d = s["distance_m"].get<double>();
  EXPECT_GT(d, 100 * 0.02);
  EXPECT_LT(d, 100 * 0.5);
  EXPECT_GT(s["final_position_m"][0].get<double>(), 0.9 * d);
  EXPECT_LT(std::abs(s["heading_change_deg"].get<double>()), 30.0);
  for (size_t k = 1; k < j["frames"].size(); ++k) EXPECT_GE(j["frames"][k]["inlier_ratio"].get<double>(), 2.0 / 3.0) << k;
  // The file is the typed report's ToJson, and the KITTI export its camera poses.
  const OdometryReport report = RunDevonOdometry(ReadDevonSequence(testing::DataDir() / "devon_island"), {});
  EXPECT_EQ(Comparable(j), Comparable(report.ToJson()));
  for (const char* key : {"input", "focal_px", "baseline_m", "camera_pitch_deg"}) {
    EXPECT_TRUE(j["settings"].contains(key)) << key;
  }
  ASSERT_EQ(report.frames.size(), 101u);
  for (size_t k = 1; k < report.frames.size(); ++k) {
    EXPECT_EQ(report.frames[k].status, FrameStatus::kEstimated) << k;
    ASSERT_TRUE(report.frames[k].matches.has_value()) << k;
    ASSERT_TRUE(report.frames[k].step_covariance.has_value()) << k;
  }
  // Camera k's pose from the rover's: the levelled mounting undone.
  const std::vector<Rigid3d> cams = CameraPoses(report);
  const Rigid3d rover_from_cam = DevonRoverFromCamera(report.settings.devon->camera_pitch_deg * std::numbers::pi / 180.0);
  const Rigid3d expected = rover_from_cam.Inverse() * report.trajectory.back().pose * rover_from_cam;
  EXPECT_LT((cams.back().translation - expected.translation).norm(), 1e-9);
}

TEST(CliOdometryDevon, AnEmptyMatchFileIsOneLineAndExitTwo) {
  TRV_REQUIRE_DATA("devon_island");
  testing::TempDir dir;
  fs::copy(testing::DataDir() / "devon_island", dir / "devon", fs::copy_options::recursive);
  const fs::path first = *fs::directory_iterator(dir / "devon" / "matches");
  WriteText(first, "");
  const auto r = RunCli({"odometry", (dir / "devon").string(), "--out", (dir / "ws").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find(first.filename().string()), std::string::npos) << r.err;
}

}  // namespace
}  // namespace traverse
