// `traverse odometry --method mono` end to end: the side-looking camera over
// the simulated flat ground on a short arc (45°, 2.5 m radius), with and
// without ±30 % illumination changes between frames, against the ground
// truth; a textureless frame as a flagged fallback; the real KITTI sequence
// with a forward camera; bad calibration -> one line, exit 2.
#include <gtest/gtest.h>

#include <numbers>
#include <stdexcept>

#include <fmt/format.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli_support.h"
#include "test_support.h"
#include "traverse/io/dataset.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/sim/scenario.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

using testing::RunCli;
using testing::WriteText;
namespace fs = std::filesystem;

nlohmann::json ReadJson(const fs::path& p) { return nlohmann::json::parse(ReadFileBytes(p)); }

// Two simulated 45° arcs at 8 cm per frame (33 frames, 1.96 m), steady and
// with ±30 % illumination change, shared by this file's test processes.
class CliMonoOdometry : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir();
    sims_ = new fs::path(testing::SharedFixture("cli-sim-flat-arc", TRAVERSE_CLI, [](const fs::path& d) {
      for (const auto& [name, change] : {std::pair{"steady", "0"}, std::pair{"clouds", "0.3"}}) {
        const auto r = RunCli({"simulate", "--scenario", "flat-arc", "--arc-deg", "45", "--speed", "0.08",
                               "--fps", "1", "--illumination-change", change, "--out", (d / name).string(),
                               "--threads", "2", "--log-level", "warn"});
        if (r.exit_code != 0) throw std::runtime_error("traverse simulate failed: " + r.err);
      }
    }));
  }
  static void TearDownTestSuite() {
    delete sims_;
    delete dir_;
  }
  static fs::path Sim(const std::string& name) { return *sims_ / name; }
  static fs::path Copy(const std::string& from, const std::string& name) {
    const fs::path to = dir_->path() / name;
    fs::remove_all(to);
    fs::copy(Sim(from), to, fs::copy_options::recursive);
    return to;
  }
  static testing::TempDir* dir_;
  static fs::path* sims_;
};
testing::TempDir* CliMonoOdometry::dir_ = nullptr;
fs::path* CliMonoOdometry::sims_ = nullptr;

TEST_F(CliMonoOdometry, ShortArcWithinTheGoalAlsoUnderIlluminationChangeAndFallbacks) {
  for (const std::string name : {"steady", "clouds"}) {
    SCOPED_TRACE(name);
    const fs::path ws = dir_->path() / ("ws-" + name);
    const auto r = RunCli({"odometry", Sim(name).string(), "--method", "mono", "--out", ws.string(), "--quiet"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const nlohmann::json j = ReadJson(ws / "odometry.json");
    const nlohmann::json& s = j["summary"];
    EXPECT_EQ(s["method"], "mono");
    EXPECT_EQ(s["frames"], 33);
    EXPECT_EQ(s["failed_steps"], 0);
    // The flat-ground goal is 0.5 % of distance; the test bound 0.9 %.
    EXPECT_NEAR(s["distance_m"].get<double>(), 1.96, 0.03);
    EXPECT_LT(s["final_error_pct"].get<double>(), 0.9);
    // The model leaves the view every ~4 frames at 8 cm per frame.
    EXPECT_GE(s["reseeds"].get<int>(), 5);
    EXPECT_GT(s["mean_points"].get<double>(), 10000.0);
    for (size_t k = 1; k < j["frames"].size(); ++k) {
      const nlohmann::json& v = j["frames"][k]["vo"];
      EXPECT_TRUE(v["ok"].get<bool>()) << k;
      EXPECT_GT(v["iterations"].get<int>(), 0) << k;
      EXPECT_GT(v["points"].get<int>(), 1000) << k;
      EXPECT_LT(v["residual_rms_dn"].get<double>(), 20.0) << k;
      EXPECT_GE(v["ms"].get<double>(), 0.0) << k;
    }
    // The illumination change is real in the clouds run, and absorbed.
    if (name == "clouds") {
      double lo = 10, hi = 0;
      for (size_t k = 1; k < j["frames"].size(); ++k) {
        const double g = j["frames"][k]["vo"]["gain"].get<double>();
        lo = std::min(lo, g);
        hi = std::max(hi, g);
      }
      EXPECT_GT(hi - lo, 0.1);
    }
    const Trajectory est = ReadTumTrajectory(ws / "trajectory.tum");
    EXPECT_EQ(est.size(), 33u);
  }
  // A textureless frame mid-sequence is a flagged fallback. (In the same
  // test: only one test process waits for the simulation, so the other
  // ctest job runs on meanwhile.)
  {
    const fs::path d = Copy("steady", "textureless");
    const Dataset ds = ReadDataset(d);
    const cv::Mat like = cv::imread(ds.ImagePath(ds.frames[15].left).string(), cv::IMREAD_UNCHANGED);
    // A smooth ramp: grey levels spread, but no gradient above the threshold.
    cv::Mat ramp(like.size(), CV_8UC1);
    for (int v = 0; v < ramp.rows; ++v) {
      for (int u = 0; u < ramp.cols; ++u) ramp.at<uint8_t>(v, u) = static_cast<uint8_t>(60 + u / 8 + v / 8);
    }
    ASSERT_TRUE(cv::imwrite(ds.ImagePath(ds.frames[15].left).string(), ramp));
    const fs::path ws = dir_->path() / "ws-textureless";
    const auto r = RunCli({"odometry", d.string(), "--method", "mono", "--out", ws.string(), "--quiet"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const nlohmann::json j = ReadJson(ws / "odometry.json");
    EXPECT_EQ(j["summary"]["failed_steps"], 1);
    EXPECT_EQ(j["frames"][15]["fallback"], "deadreckoning");
    EXPECT_FALSE(j["frames"][15]["reason"].get<std::string>().empty());
    EXPECT_TRUE(j["frames"][16]["vo"]["ok"].get<bool>());
    EXPECT_LT(j["summary"]["final_error_pct"].get<double>(), 2.0);
  }
}

// The real KITTI sequence (51 frames, 51.9 m at ~1 m per frame, turning
// ~90° on a ramp): the forward camera 1.65 m above the road with the model on
// the lane ahead, 4 × 2 m with its near edge 8 m out (so it stays in view
// over a 1 m step), asphalt's weak gradients (> 6 DN/px) and the plane's
// tilt estimated in every step.
//
// The bound comes from the data: with the plane fixed to the nominal
// mounting the steps come out 12 % long (58.0 m for 51.9 m; final error
// 8.6 %), because the road's grade to the camera is 1-2.5° (what the tilt
// estimates show). A final error under 5 % fails as soon as the estimated
// tilt no longer corrects that scale or a step of the turn is lost.
// Measured: 3.1 %, ATE 0.85 m.
TEST(CliMonoOdometryKitti, ForwardCameraOnTheRoadWithThePlaneTiltEstimated) {
  TRV_REQUIRE_DATA("kitti_seq2");
  testing::TempDir dir;
  const fs::path seq = testing::DataDir() / "kitti_seq2";
  const fs::path ws = dir.path() / "ws";
  const auto r = RunCli({"odometry", seq.string(), "--method", "mono", "--patch-width", "4", "--patch-depth", "2",
                         "--patch-distance", "9", "--min-gradient", "6", "--mono-plane-tilt", "1", "--out",
                         ws.string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = ReadJson(ws / "odometry.json");
  const nlohmann::json& s = j["summary"];
  EXPECT_EQ(s["frames"], 51);
  EXPECT_EQ(s["failed_steps"], 0);
  EXPECT_LT(s["final_error_pct"].get<double>(), 5.0);
  EXPECT_LT(s["ate_rmse_m"].get<double>(), 1.5);
  // Every step measured its plane. The model is re-seeded at every frame,
  // before its image would grow by over 1.2x (re-seeding only when a vertex
  // leaves the view would do it every other frame, ~25 times).
  for (size_t k = 1; k < j["frames"].size(); ++k) {
    const nlohmann::json& v = j["frames"][k]["vo"];
    EXPECT_TRUE(v["ok"].get<bool>()) << k;
    EXPECT_EQ(v["plane_tilt_deg"].size(), 2u) << k;
  }
  EXPECT_GE(s["reseeds"].get<int>(), 40);
  // The turn (98°): the final heading against the ground truth's, to 5 % of
  // the turn as the position is to 5 % of the distance (measured: 3°).
  const Dataset ds = ReadDataset(seq);
  ASSERT_TRUE(ds.groundtruth.has_value());
  const Trajectory est = ReadTumTrajectory(ws / "trajectory.tum");
  ASSERT_EQ(est.size(), 51u);
  auto yaw = [](const Rigid3d& p) {
    const Eigen::Matrix3d m = p.RotationMatrix();
    return std::atan2(m(1, 0), m(0, 0));
  };
  const Rigid3d gt_first = *ds.groundtruth->Interpolate(ds.frames.front().t, 1e-3);
  const Rigid3d gt_last = *ds.groundtruth->Interpolate(ds.frames.back().t, 1e-3);
  const double gt_turn = yaw(gt_first.Inverse() * gt_last);
  const double est_turn = yaw(*est.Interpolate(ds.frames.back().t, 1e-3));
  EXPECT_GT(std::abs(gt_turn), 60.0 * std::numbers::pi / 180.0);
  EXPECT_NEAR(est_turn, gt_turn, 0.05 * std::abs(gt_turn));
}

// Bad calibration needs no simulation: a two-frame dataset written here.
TEST(CliMonoOdometryBadInput, APlaneBehindTheCameraIsOneLineAndExitTwo) {
  testing::TempDir dir;
  const sim::CameraSpec side = sim::SideLookingCamera();
  Dataset ds;
  ds.name = "one-frame";
  DatasetCamera cam;
  cam.name = "side";
  cam.intrinsics = side.intrinsics;
  cam.rover_from_camera = side.rover_from_camera;
  cam.rectified = true;
  ds.cameras = {cam};
  for (int k = 0; k < 2; ++k) ds.frames.push_back(Frame{k, 0.5 * k, fmt::format("side/{:06d}.png", k), ""});
  const fs::path good = dir.path() / "good";
  WriteDataset(ds, good);
  fs::create_directories(good / "side");
  cv::Mat img(480, 640, CV_8UC1);
  cv::randu(img, 0, 255);
  for (const Frame& f : ds.frames) ASSERT_TRUE(cv::imwrite((good / f.left).string(), img));
  // The camera 0.5 m below the ground.
  const fs::path below = dir.path() / "below";
  fs::copy(good, below, fs::copy_options::recursive);
  nlohmann::json m = ReadJson(below / "dataset.json");
  m["cameras"][0]["rover_from_camera"]["translation"][2] = -0.5;
  WriteText(below / "dataset.json", m.dump(2));
  const auto r = RunCli({"odometry", below.string(), "--method", "mono", "--out", (dir.path() / "ws1").string(), "--quiet"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("rover_from_camera"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("not in front of the camera"), std::string::npos) << r.err;
  // A model that does not fit the view.
  const auto big = RunCli({"odometry", good.string(), "--method", "mono", "--patch-width", "4", "--out",
                           (dir.path() / "ws2").string(), "--quiet"});
  EXPECT_EQ(big.exit_code, 2);
  EXPECT_EQ(testing::CountLines(big.err), 1) << big.err;
  EXPECT_NE(big.err.find("--patch-width"), std::string::npos) << big.err;
  // A ground-target image that does not exist, and one without a chessboard.
  const fs::path missing = dir.path() / "no-such-board.png";
  const auto nofile = RunCli({"odometry", good.string(), "--method", "mono", "--ground-target", missing.string(),
                              "--out", (dir.path() / "ws4").string(), "--quiet"});
  EXPECT_EQ(nofile.exit_code, 2);
  EXPECT_EQ(testing::CountLines(nofile.err), 1) << nofile.err;
  EXPECT_NE(nofile.err.find("no-such-board.png"), std::string::npos) << nofile.err;
  const auto noboard = RunCli({"odometry", good.string(), "--method", "mono", "--ground-target",
                               (good / ds.frames[0].left).string(), "--out", (dir.path() / "ws5").string(), "--quiet"});
  EXPECT_EQ(noboard.exit_code, 2);
  EXPECT_EQ(testing::CountLines(noboard.err), 1) << noboard.err;
  EXPECT_NE(noboard.err.find("chessboard"), std::string::npos) << noboard.err;
  EXPECT_FALSE(fs::exists(dir.path() / "ws5" / "trajectory.tum"));
  // Out-of-range estimator options name themselves.
  for (const auto& [option, value] : {std::pair{"--mono-plane-tilt", "-1"}, std::pair{"--mono-search-yaw", "90"}}) {
    const auto bad = RunCli({"odometry", good.string(), "--method", "mono", option, value, "--out",
                             (dir.path() / "ws6").string(), "--quiet"});
    EXPECT_EQ(bad.exit_code, 2) << option;
    EXPECT_EQ(testing::CountLines(bad.err), 1) << bad.err;
    EXPECT_NE(bad.err.find(option), std::string::npos) << bad.err;
  }
  // The same dataset runs when the calibration is sound.
  const auto ok = RunCli({"odometry", good.string(), "--method", "mono", "--out", (dir.path() / "ws3").string(), "--quiet"});
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
}

}  // namespace
}  // namespace traverse
