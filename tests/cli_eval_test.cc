// `traverse eval` end to end: zero error on identical input, the closed-form
// answer for a known injected drift, and bad input -> one line, exit 2.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_support.h"
#include "test_support.h"
#include "traverse/geometry/se3.h"
#include "traverse/io/trajectory_io.h"
#include "synthetic_drift.h"

namespace traverse {
namespace {

using testing::RunCli;

// A 2-D rover path: straight, a left arc, straight; 0.25 m steps, 2 Hz.
Trajectory CurvedPath() {
  Trajectory t;
  Rigid3d pose;
  for (int i = 0; i <= 400; ++i) {
    t.Add(0.5 * i, pose);
    const double yaw = (i >= 100 && i < 250) ? 0.01 : 0.0;
    pose = pose * ExpSE3((Vector6d() << 0.25, 0, 0.002, 0, 0, yaw).finished());
  }
  return t;
}

TEST(CliEval, IdenticalTrajectoriesGiveZeros) {
  testing::TempDir dir;
  WriteTumTrajectory(dir / "gt.tum", CurvedPath());
  for (const char* align : {"start", "se3", "sim3", "none"}) {
    const auto r = RunCli({"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "gt.tum").string(), "--align",
                           align, "--segments", "10,20,40", "--json"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["matched_poses"], 401);
    EXPECT_NEAR(j["distance_m"].get<double>(), 100.0, 0.01);
    for (const char* key : {"ate_rmse_m", "rpe_trans_m", "rpe_rot_deg", "final_error_m", "final_error_pct",
                            "kitti_t_err_pct", "kitti_r_err_deg_per_m"}) {
      ASSERT_TRUE(j[key].is_number()) << key << " in " << j.dump();
      EXPECT_NEAR(j[key].get<double>(), 0.0, 1e-7) << key << " align " << align;
    }
  }
}

// A pure scale error s gives p_est - p0 = (1 + s)(p_gt - p0) for any path
// (synthetic_drift.h), so with the default start alignment:
//   final_error = s |p_N - p_0|,  ATE RMSE = s sqrt(mean |p_i - p_0|²).
TEST(CliEval, InjectedScaleDriftGivesTheClosedFormAnswer) {
  testing::TempDir dir;
  const Trajectory gt = CurvedPath();
  DriftModel drift;
  drift.scale_error = 0.02;
  WriteTumTrajectory(dir / "gt.tum", gt);
  WriteTumTrajectory(dir / "est.tum", ApplyDrift(gt, drift));
  const auto r = RunCli({"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "est.tum").string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  const Eigen::Vector3d p0 = gt.front().pose.translation;
  double sum_sq = 0.0;
  for (const StampedPose& p : gt) sum_sq += (p.pose.translation - p0).squaredNorm();
  const double expected_final = 0.02 * (gt.back().pose.translation - p0).norm();
  const double expected_ate = 0.02 * std::sqrt(sum_sq / static_cast<double>(gt.size()));
  EXPECT_NEAR(j["final_error_m"].get<double>(), expected_final, 1e-6);
  EXPECT_NEAR(j["final_error_pct"].get<double>(), 100.0 * expected_final / gt.PathLength(), 1e-6);
  EXPECT_NEAR(j["ate_rmse_m"].get<double>(), expected_ate, 1e-6);
  EXPECT_NEAR(j["rpe_rot_deg"].get<double>(), 0.0, 1e-6);  // rotations untouched
  EXPECT_NEAR(j["rpe_trans_m"].get<double>(), 0.02 * 0.25, 1e-5);
  // sim3 alignment recovers the scale and removes the error.
  const auto s = RunCli({"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "est.tum").string(), "--align",
                         "sim3", "--json"});
  ASSERT_EQ(s.exit_code, 0) << s.err;
  const nlohmann::json js = nlohmann::json::parse(s.out);
  EXPECT_NEAR(js["scale"].get<double>(), 1.0 / 1.02, 1e-9);
  EXPECT_NEAR(js["ate_rmse_m"].get<double>(), 0.0, 1e-6);
}

TEST(CliEval, PrintsATableByDefault) {
  testing::TempDir dir;
  WriteTumTrajectory(dir / "gt.tum", CurvedPath());
  const auto r = RunCli({"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "gt.tum").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("ATE"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("%"), std::string::npos) << r.out;
}

TEST(CliEval, BadInputIsOneLineAndExitTwo) {
  testing::TempDir dir;
  WriteTumTrajectory(dir / "gt.tum", CurvedPath());
  testing::WriteText(dir / "bad.tum", "0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 1\n");
  struct Case {
    std::vector<std::string> args;
    std::string fragment;
  };
  const std::vector<Case> cases = {
      {{"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "bad.tum").string()}, "bad.tum:2: pose: expected 8 fields"},
      {{"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "missing.tum").string()}, "missing.tum"},
      {{"eval", "--gt", (dir / "gt.tum").string()}, "--est"},
      {{"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "gt.tum").string(), "--align", "affine"}, "--align"},
      {{"eval", "--gt", (dir / "gt.tum").string(), "--est", (dir / "gt.tum").string(), "--segments", "-5"}, "--segments"},
      {{"nonsense"}, "unknown command"},
  };
  for (const Case& c : cases) {
    const auto r = RunCli(c.args);
    EXPECT_EQ(r.exit_code, 2) << c.fragment << ": " << r.err;
    EXPECT_EQ(testing::CountLines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(c.fragment), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
}

TEST(CliEval, HelpExitsZero) {
  const auto r = RunCli({"eval", "--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--align"), std::string::npos);
}

// The demo reads the real KITTI sequence and evaluates a drifting estimate.
TEST(CliDemo, SimulatesEstimatesAndEvaluates) {
  testing::TempDir dir;
  // A quick version of `make demo`: 6 stereo pairs at 320x240.
  const auto r = RunCli({"demo", "--out", (dir / "ws").string(), "--frames", "6", "--resolution", "320x240",
                         "--threads", "2", "--log-level", "warn"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* f : {"dataset/dataset.json", "dataset/groundtruth.tum", "trajectory.tum", "deadreckoning.tum",
                        "odometry.json", "demo.json", "run.log"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / "ws" / f)) << f;
  }
  EXPECT_NE(r.out.find("Stereo visual odometry"), std::string::npos) << r.out;
  const nlohmann::json j = nlohmann::json::parse(std::ifstream(dir / "ws" / "demo.json"));
  EXPECT_EQ(j["stereo_vo"]["matched_poses"], 6);
  EXPECT_EQ(j["stereo_vo_failed_steps"], 0);
  // Against the simulator's ground truth: the printed figure is the one
  // `traverse eval` computes from the written files.
  const auto e = RunCli({"eval", "--gt", (dir / "ws" / "dataset" / "groundtruth.tum").string(), "--est",
                         (dir / "ws" / "trajectory.tum").string(), "--json"});
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_NEAR(nlohmann::json::parse(e.out)["final_error_m"].get<double>(), j["stereo_vo"]["final_error_m"].get<double>(),
              1e-6);
  EXPECT_LT(j["stereo_vo"]["final_error_pct"].get<double>(), 2.0);
  EXPECT_GT(j["deadreckoning"]["final_error_m"].get<double>(), 0.0);
  if (std::filesystem::exists(testing::DataDir() / "devon_island")) EXPECT_EQ(j["devon"]["frames"], 101);
}

}  // namespace
}  // namespace traverse
