// Trajectory metrics against answers known in closed form (scale error, arc
// drift from a heading-rate bias, a yaw offset, one bad step, KITTI segments
// counted by hand) and against a direct re-implementation of the KITTI
// devkit's calcSequenceErrors. Fixed seeds throughout.
#include "traverse/odometry/metrics.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <functional>
#include <optional>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "traverse/geometry/se3.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
using Alignment = EvalOptions::Alignment;
constexpr Alignment kAllAlignments[] = {Alignment::kStart, Alignment::kSe3, Alignment::kSim3, Alignment::kNone};

Rigid3d Pose(double x, double y, double z, double yaw = 0.0) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(x, y, z));
}

Rigid3d Yaw(double yaw) { return Pose(0, 0, 0, yaw); }

// Poses at t = t0, t0 + dt, ...
Trajectory MakeTrajectory(const std::vector<Rigid3d>& poses, double dt = 0.1, double t0 = 0.0) {
  Trajectory t;
  for (size_t i = 0; i < poses.size(); ++i) t.Add(t0 + dt * static_cast<double>(i), poses[i]);
  return t;
}

// A rover-like 3D path: ~`step` m forward per pose, gently turning, pitching
// and rolling, starting away from the origin.
std::vector<Rigid3d> CurvyPath(int n, double step, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<Rigid3d> poses = {Pose(20.0, -5.0, 3.0, 0.4)};
  for (int i = 1; i < n; ++i) {
    Vector6d xi;
    xi << step * (1.0 + 0.2 * noise(rng)), 0.01 * noise(rng), 0.005 * noise(rng),  // rho
        0.01 * noise(rng), 0.01 * noise(rng), 0.03 * noise(rng);                   // phi
    poses.push_back(poses.back() * ExpSE3(xi));
  }
  return poses;
}

// Straight line along x: n poses `step` m apart, from the origin.
std::vector<Rigid3d> Line(int n, double step) {
  std::vector<Rigid3d> poses;
  for (int i = 0; i < n; ++i) poses.push_back(Pose(step * i, 0, 0));
  return poses;
}

EvalOptions Options(Alignment alignment, std::vector<double> lengths = {10, 20}, int step = 10) {
  EvalOptions o;
  o.alignment = alignment;
  o.segment_lengths = std::move(lengths);
  o.segment_step_frames = step;
  return o;
}

bool Contains(const std::vector<std::string>& notes, const std::string& part) {
  return std::any_of(notes.begin(), notes.end(),
                     [&](const std::string& n) { return n.find(part) != std::string::npos; });
}

// ----------------------------------------------------- KITTI devkit reference
//
// calcSequenceErrors() and saveStats() of the KITTI odometry devkit
// (evaluate_odometry.cpp), transcribed onto 4×4 matrices, in double instead
// of the devkit's float: linear search for the last frame, acos of the trace.

struct DevkitErrors {
  int segments = 0;
  double t_err = 0.0;  // mean of t_err/len (fraction)
  double r_err = 0.0;  // mean of r_err/len (rad/m)
  std::vector<int> count;
  std::vector<double> t_per_length, r_per_length;
};

DevkitErrors DevkitReference(const std::vector<Rigid3d>& gt_poses, const std::vector<Rigid3d>& result_poses,
                             const std::vector<double>& lengths, int step_size) {
  std::vector<Eigen::Matrix4d> poses_gt, poses_result;
  for (const Rigid3d& p : gt_poses) poses_gt.push_back(p.ToMatrix());
  for (const Rigid3d& p : result_poses) poses_result.push_back(p.ToMatrix());
  // trajectoryDistances
  std::vector<double> dist = {0.0};
  for (size_t i = 1; i < poses_gt.size(); ++i) {
    const Eigen::Matrix4d& p1 = poses_gt[i - 1];
    const Eigen::Matrix4d& p2 = poses_gt[i];
    const double dx = p1(0, 3) - p2(0, 3), dy = p1(1, 3) - p2(1, 3), dz = p1(2, 3) - p2(2, 3);
    dist.push_back(dist[i - 1] + std::sqrt(dx * dx + dy * dy + dz * dz));
  }
  const auto last_frame_from_segment_length = [&](int first_frame, double len) {
    for (int i = first_frame; i < static_cast<int>(dist.size()); ++i) {
      if (dist[i] > dist[first_frame] + len) return i;
    }
    return -1;
  };
  DevkitErrors out;
  out.count.assign(lengths.size(), 0);
  out.t_per_length.assign(lengths.size(), 0.0);
  out.r_per_length.assign(lengths.size(), 0.0);
  for (int first_frame = 0; first_frame < static_cast<int>(poses_gt.size()); first_frame += step_size) {
    for (size_t i = 0; i < lengths.size(); ++i) {
      const double len = lengths[i];
      const int last_frame = last_frame_from_segment_length(first_frame, len);
      if (last_frame == -1) continue;
      const Eigen::Matrix4d pose_delta_gt = poses_gt[first_frame].inverse() * poses_gt[last_frame];
      const Eigen::Matrix4d pose_delta_result = poses_result[first_frame].inverse() * poses_result[last_frame];
      const Eigen::Matrix4d pose_error = pose_delta_result.inverse() * pose_delta_gt;
      const double a = pose_error(0, 0), b = pose_error(1, 1), c = pose_error(2, 2);
      const double d = 0.5 * (a + b + c - 1.0);
      const double r_err = std::acos(std::max(std::min(d, 1.0), -1.0));
      const double t_err = pose_error.block<3, 1>(0, 3).norm();
      out.t_err += t_err / len;
      out.r_err += r_err / len;
      out.t_per_length[i] += t_err / len;
      out.r_per_length[i] += r_err / len;
      ++out.count[i];
      ++out.segments;
    }
  }
  if (out.segments > 0) {
    out.t_err /= out.segments;
    out.r_err /= out.segments;
  }
  for (size_t i = 0; i < lengths.size(); ++i) {
    if (out.count[i] > 0) {
      out.t_per_length[i] /= out.count[i];
      out.r_per_length[i] /= out.count[i];
    }
  }
  return out;
}

void ExpectMatchesDevkit(const EvalResult& r, const DevkitErrors& ref) {
  ASSERT_EQ(r.kitti_segments, static_cast<size_t>(ref.segments));
  ASSERT_GT(ref.segments, 0);
  EXPECT_NEAR(r.kitti_t_err_pct, 100.0 * ref.t_err, 1e-10 * std::max(1.0, 100.0 * ref.t_err));
  // acos(trace) and the quaternion angle agree to ~1e-12 rad at these angles.
  EXPECT_NEAR(r.kitti_r_err_deg_per_m, ref.r_err / kDeg, 1e-9);
  ASSERT_EQ(r.kitti_per_length.size(), ref.count.size());
  for (size_t i = 0; i < ref.count.size(); ++i) {
    EXPECT_EQ(r.kitti_per_length[i].count, ref.count[i]);
    EXPECT_NEAR(r.kitti_per_length[i].t_err_pct, 100.0 * ref.t_per_length[i], 1e-10);
    EXPECT_NEAR(r.kitti_per_length[i].r_err_deg_per_m, ref.r_per_length[i] / kDeg, 1e-9);
  }
}

// ------------------------------------------------------------------- zeros

TEST(Evaluate, IdenticalTrajectoriesGiveZeroForEveryAlignment) {
  const Trajectory gt = MakeTrajectory(CurvyPath(600, 0.1, 1));
  for (Alignment alignment : kAllAlignments) {
    SCOPED_TRACE(std::string(AlignmentName(alignment)));
    const EvalResult r = Evaluate(gt, gt, Options(alignment, {5, 10, 20}));
    EXPECT_EQ(r.matched_poses, 600u);
    ASSERT_GT(r.kitti_segments, 0u);
    for (double v : {r.ate_rmse_m, r.ate_mean_m, r.ate_median_m, r.ate_max_m, r.rpe_trans_rmse_m, r.rpe_trans_mean_m,
                     r.rpe_rot_rmse_deg, r.rpe_rot_mean_deg, r.final_error_m, r.final_error_pct, r.kitti_t_err_pct,
                     r.kitti_r_err_deg_per_m}) {
      EXPECT_LE(v, 1e-12);  // also fails for NaN
      EXPECT_GE(v, 0.0);
    }
    for (const KittiLengthError& e : r.kitti_per_length) {
      EXPECT_LE(e.t_err_pct, 1e-12);
      EXPECT_LE(e.r_err_deg_per_m, 1e-12);
    }
    EXPECT_NEAR(r.scale, 1.0, 1e-12);
    EXPECT_TRUE(r.notes.empty()) << r.notes.front();
    if (alignment == Alignment::kStart || alignment == Alignment::kNone) {
      // Bit-identical positions: exactly zero. (Relative poses go through
      // quaternion renormalisation, which leaves ~1e-16.)
      EXPECT_EQ(r.ate_max_m, 0.0);
      EXPECT_EQ(r.final_error_m, 0.0);
    }
  }
}

// ------------------------------------------------------------- scale error

// GT: 100 m along x, 1001 poses (x_i = 0.1 i). Estimate: every distance 1 %
// too long (x_i · 1.01). Σ i² = 1000·1001·2001/6, so mean(x²) = 3335 m² and
// mean(x) = 50 m.
TEST(Evaluate, ConstantScaleErrorOfOnePercent) {
  const std::vector<Rigid3d> gt_poses = Line(1001, 0.1);
  std::vector<Rigid3d> est_poses;
  for (const Rigid3d& p : gt_poses) est_poses.push_back(Rigid3d(p.rotation, 1.01 * p.translation));
  const Trajectory gt = MakeTrajectory(gt_poses), est = MakeTrajectory(est_poses);
  const double mean_x2 = 0.01 * (1000.0 * 1001.0 * 2001.0 / 6.0) / 1001.0;
  ASSERT_NEAR(mean_x2, 3335.0, 1e-9);

  for (Alignment alignment : {Alignment::kStart, Alignment::kNone}) {
    const EvalResult r = Evaluate(gt, est, Options(alignment));
    EXPECT_NEAR(r.distance_m, 100.0, 1e-9);
    EXPECT_NEAR(r.gt_duration_s, 100.0, 1e-9);
    EXPECT_NEAR(r.final_error_m, 1.0, 1e-12);
    EXPECT_NEAR(r.final_error_pct, 1.0, 1e-12);
    EXPECT_NEAR(r.ate_rmse_m, 0.01 * std::sqrt(mean_x2), 1e-12);
    EXPECT_NEAR(r.ate_mean_m, 0.01 * 50.0, 1e-12);
    EXPECT_NEAR(r.ate_median_m, 0.01 * 50.0, 1e-12);
    EXPECT_NEAR(r.ate_max_m, 1.0, 1e-12);
    // Every 0.1 m step is 0.001 m too long and not rotated.
    EXPECT_EQ(r.rpe_pairs, 1000u);
    EXPECT_NEAR(r.rpe_trans_rmse_m, 0.001, 1e-12);
    EXPECT_NEAR(r.rpe_trans_mean_m, 0.001, 1e-12);
    EXPECT_EQ(r.rpe_rot_rmse_deg, 0.0);
    // A segment covers L or L + 0.1 m, depending on how the 0.1 m steps
    // round; its error is 1 % of what it covers.
    EXPECT_GE(r.kitti_t_err_pct, 1.0 - 1e-9);
    EXPECT_LE(r.kitti_t_err_pct, 1.0 * 10.1 / 10.0 + 1e-9);
    EXPECT_EQ(r.kitti_r_err_deg_per_m, 0.0);
    ExpectMatchesDevkit(r, DevkitReference(gt_poses, est_poses, {10, 20}, 10));
  }

  // se3: the best rigid fit centres the estimate, leaving 0.01·|x - mean(x)|,
  // so the ATE is 0.01 · std(x) = 0.01 · sqrt(3335 - 50²).
  const EvalResult se3 = Evaluate(gt, est, Options(Alignment::kSe3));
  EXPECT_NEAR(se3.ate_rmse_m, 0.01 * std::sqrt(mean_x2 - 2500.0), 1e-9);
  EXPECT_NEAR(se3.ate_max_m, 0.01 * 50.0, 1e-9);
  EXPECT_EQ(se3.scale, 1.0);

  // sim3 undoes the scale: scale 1/1.01 and nothing left.
  const EvalResult sim3 = Evaluate(gt, est, Options(Alignment::kSim3));
  EXPECT_NEAR(sim3.scale, 1.0 / 1.01, 1e-12);
  EXPECT_LT(sim3.ate_rmse_m, 1e-9);
  EXPECT_LT(sim3.final_error_m, 1e-9);
  EXPECT_LT(sim3.rpe_trans_rmse_m, 1e-12);
  EXPECT_LT(sim3.kitti_t_err_pct, 1e-9);
  EXPECT_EQ(sim3.ToJson()["scale"], sim3.scale);
}

// ---------------------------------------------------- heading-rate drift

// GT: 100 m along x in 0.125 m steps (exact in binary, so every cumulative
// distance is exact). The estimate's heading drifts by k rad per metre driven
// and it otherwise measures distance perfectly, so it drives an arc of radius
// R = 1/k: after s metres it is at the chord c(s) = 2R·sin(ks/2) from the
// start, at angle ks/2 off the x axis, heading ks. By the law of cosines its
// position error after s metres is
//   e(s) = sqrt(s² + c(s)² - 2·s·c(s)·cos(ks/2)).
// Every relative motion over s metres has the same shape, so the RPE step
// error is e(0.125) with rotation k·0.125, and a KITTI segment of length L —
// which covers L + 0.125 m, the devkit taking the first pose strictly beyond L —
// has t_err = e(L + 0.125) and r_err = k·(L + 0.125).
TEST(Evaluate, HeadingRateDriftGivesArcClosedForm) {
  const double step = 0.125, k = 0.1 * kDeg;  // 0.1 deg/m: 10 deg over the traverse
  const double radius = 1.0 / k;
  const int n = 801;
  const auto chord = [&](double s) { return 2.0 * radius * std::sin(k * s / 2.0); };
  const auto e = [&](double s) {
    const double c = chord(s);
    return std::sqrt(std::max(0.0, s * s + c * c - 2.0 * s * c * std::cos(k * s / 2.0)));
  };
  const std::vector<Rigid3d> gt_poses = Line(n, step);
  std::vector<Rigid3d> est_poses;
  for (int i = 0; i < n; ++i) {
    const double s = step * i;
    est_poses.push_back(Pose(radius * std::sin(k * s), radius * (1.0 - std::cos(k * s)), 0.0, k * s));
  }
  const Trajectory gt = MakeTrajectory(gt_poses), est = MakeTrajectory(est_poses);
  const EvalResult r = Evaluate(gt, est, Options(Alignment::kStart));

  const double length = step * (n - 1);
  ASSERT_EQ(length, 100.0);
  EXPECT_NEAR(r.distance_m, 100.0, 1e-12);
  // Cross-check the closed form: R·sqrt(θ² - 2θ·sinθ + 4·sin²(θ/2)), θ = kL.
  const double theta = k * length;
  const double half_sin = std::sin(theta / 2);
  EXPECT_NEAR(e(length), radius * std::sqrt(theta * theta - 2 * theta * std::sin(theta) + 4 * half_sin * half_sin),
              1e-9);
  EXPECT_NEAR(r.final_error_m, e(length), 1e-9);
  EXPECT_NEAR(r.final_error_pct, 100.0 * e(length) / length, 1e-9);
  EXPECT_GT(r.final_error_m, 5.0);  // not a vacuous check: ~8.7 m

  double sum_sq = 0.0;
  for (int i = 0; i < n; ++i) sum_sq += e(step * i) * e(step * i);
  EXPECT_NEAR(r.ate_rmse_m, std::sqrt(sum_sq / n), 1e-9);
  EXPECT_NEAR(r.ate_max_m, e(length), 1e-9);

  EXPECT_NEAR(r.rpe_trans_rmse_m, e(step), 1e-12);
  EXPECT_NEAR(r.rpe_trans_mean_m, e(step), 1e-12);
  EXPECT_NEAR(r.rpe_rot_rmse_deg, 0.1 * step, 1e-9);
  EXPECT_NEAR(r.rpe_rot_mean_deg, 0.1 * step, 1e-9);

  // Segments start every 10 poses (1.25 m); one of length L from pose f needs
  // pose f + L/0.125 + 1 <= 800: 72 of 10 m (f <= 719), 64 of 20 m (f <= 639).
  ASSERT_EQ(r.kitti_per_length.size(), 2u);
  EXPECT_EQ(r.kitti_per_length[0].count, 72);
  EXPECT_EQ(r.kitti_per_length[1].count, 64);
  EXPECT_EQ(r.kitti_segments, 136u);
  double t_total = 0.0, r_total = 0.0;
  for (int i = 0; i < 2; ++i) {
    const double len = i == 0 ? 10.0 : 20.0;
    const double covered = len + step;
    const KittiLengthError& row = r.kitti_per_length[i];
    EXPECT_EQ(row.length_m, len);
    EXPECT_NEAR(row.t_err_pct, 100.0 * e(covered) / len, 1e-9);
    EXPECT_NEAR(row.r_err_deg_per_m, 0.1 * covered / len, 1e-9);
    t_total += row.count * e(covered) / len;
    r_total += row.count * 0.1 * covered / len;
  }
  EXPECT_NEAR(r.kitti_t_err_pct, 100.0 * t_total / 136.0, 1e-9);
  EXPECT_NEAR(r.kitti_r_err_deg_per_m, r_total / 136.0, 1e-9);
  ExpectMatchesDevkit(r, DevkitReference(gt_poses, est_poses, {10, 20}, 10));
}

// -------------------------------------------------------------- yaw offset

// The whole estimate rotated by α about the world z axis: start alignment
// removes it; without alignment each position is off by the chord
// 2·sin(α/2)·|p_xy| (rotation about z moves the xy part along a circle).
TEST(Evaluate, ConstantYawOffsetRemovedByStartAlignmentOnly) {
  const double alpha = 30.0 * kDeg;
  const std::vector<Rigid3d> gt_poses = CurvyPath(400, 0.1, 2);
  std::vector<Rigid3d> est_poses;
  for (const Rigid3d& p : gt_poses) est_poses.push_back(Yaw(alpha) * p);
  const Trajectory gt = MakeTrajectory(gt_poses), est = MakeTrajectory(est_poses);

  const EvalResult start = Evaluate(gt, est, Options(Alignment::kStart, {5, 10}));
  const EvalResult se3 = Evaluate(gt, est, Options(Alignment::kSe3, {5, 10}));
  for (const EvalResult* r : {&start, &se3}) {
    EXPECT_LT(r->ate_max_m, 1e-12);
    EXPECT_LT(r->final_error_m, 1e-12);
  }

  const EvalResult none = Evaluate(gt, est, Options(Alignment::kNone, {5, 10}));
  const double chord = 2.0 * std::sin(alpha / 2.0);
  double sum_sq = 0.0;
  for (const Rigid3d& p : gt_poses) sum_sq += p.translation.head<2>().squaredNorm();
  EXPECT_NEAR(none.ate_rmse_m, chord * std::sqrt(sum_sq / gt_poses.size()), 1e-10);
  EXPECT_NEAR(none.final_error_m, chord * gt_poses.back().translation.head<2>().norm(), 1e-10);
  EXPECT_GT(none.ate_rmse_m, 10.0);

  // Relative motions are untouched by any rigid offset.
  for (const EvalResult* r : {&start, &se3, &none}) {
    EXPECT_LT(r->rpe_trans_rmse_m, 1e-12);
    EXPECT_LT(r->rpe_rot_rmse_deg, 1e-10);
    ASSERT_GT(r->kitti_segments, 0u);
    EXPECT_LT(r->kitti_t_err_pct, 1e-10);
    EXPECT_LT(r->kitti_r_err_deg_per_m, 1e-10);
  }
  // The reported alignment is the inverse of the offset.
  EXPECT_NEAR(RotationAngle(start.gt_world_from_est_world.rotation * Yaw(alpha).rotation), 0.0, 1e-12);
}

// -------------------------------------------------------------------- KITTI

// Four poses 1 m apart along x, lengths 1 and 2 m, a segment at every pose.
// dist = 0, 1, 2, 3 and the last pose must lie strictly beyond first + L, so
// the segments are (first, last) = (0, 2) and (1, 3) for 1 m, (0, 3) for 2 m.
TEST(Kitti, HandCountedScaleCase) {
  const std::vector<Rigid3d> gt_poses = Line(4, 1.0);
  const std::vector<Rigid3d> est_poses = {Pose(0, 0, 0), Pose(1.1, 0, 0), Pose(2.2, 0, 0), Pose(3.3, 0, 0)};
  const EvalResult r =
      Evaluate(MakeTrajectory(gt_poses), MakeTrajectory(est_poses), Options(Alignment::kNone, {1, 2}, 1));
  // (0, 2): 2.2 vs 2 -> 0.2 / 1;  (1, 3): 2.2 vs 2 -> 0.2 / 1;  (0, 3): 3.3 vs 3 -> 0.3 / 2.
  EXPECT_EQ(r.kitti_segments, 3u);
  EXPECT_NEAR(r.kitti_t_err_pct, 100.0 * (0.2 + 0.2 + 0.15) / 3.0, 1e-12);
  EXPECT_EQ(r.kitti_r_err_deg_per_m, 0.0);
  ASSERT_EQ(r.kitti_per_length.size(), 2u);
  EXPECT_EQ(r.kitti_per_length[0].count, 2);
  EXPECT_NEAR(r.kitti_per_length[0].t_err_pct, 20.0, 1e-12);
  EXPECT_EQ(r.kitti_per_length[1].count, 1);
  EXPECT_NEAR(r.kitti_per_length[1].t_err_pct, 15.0, 1e-12);
  EXPECT_TRUE(r.notes.empty());
}

// Same segments; the estimate has the right positions but its heading turns
// β at every pose. Over (f, l) the rotation error is β·(l - f), and the
// translation error is |d - Rz(-β·f)·d| = 2·|d|·sin(β·f/2) with d the gt
// displacement (the estimate reads d in a frame turned by β·f).
TEST(Kitti, HandCountedHeadingCase) {
  const double beta = 0.5 * kDeg;
  const std::vector<Rigid3d> gt_poses = Line(4, 1.0);
  std::vector<Rigid3d> est_poses;
  for (int i = 0; i < 4; ++i) est_poses.push_back(Pose(i, 0, 0, beta * i));
  const EvalResult r =
      Evaluate(MakeTrajectory(gt_poses), MakeTrajectory(est_poses), Options(Alignment::kNone, {1, 2}, 1));
  // (0, 2): r 2β/1, t 0.  (1, 3): r 2β/1, t 2·2·sin(β/2)/1.  (0, 3): r 3β/2, t 0.
  const double t13 = 4.0 * std::sin(beta / 2.0);
  EXPECT_EQ(r.kitti_segments, 3u);
  EXPECT_NEAR(r.kitti_r_err_deg_per_m, (2.0 + 2.0 + 1.5) * 0.5 / 3.0, 1e-12);
  EXPECT_NEAR(r.kitti_t_err_pct, 100.0 * t13 / 3.0, 1e-12);
  EXPECT_NEAR(r.kitti_per_length[0].r_err_deg_per_m, 2.0 * 0.5, 1e-12);
  EXPECT_NEAR(r.kitti_per_length[0].t_err_pct, 100.0 * t13 / 2.0, 1e-12);
  EXPECT_NEAR(r.kitti_per_length[1].r_err_deg_per_m, 1.5 * 0.5, 1e-12);
  EXPECT_NEAR(r.kitti_per_length[1].t_err_pct, 0.0, 1e-12);
}

// Straight line, 0.5 m steps, 60 m; the estimate's steps are wrong by a
// different factor in every 10 m block (20 steps), so a segment's error is the
// sum of its steps' errors: a segment of L m from pose f spans the steps
// f .. f + L/0.5 (the last pose is the first strictly beyond L).
TEST(Kitti, BlockwiseScaleErrorsMatchStepSumsAndDevkit) {
  const double step = 0.5;
  const std::vector<double> block_error = {0.01, -0.02, 0.03, 0.0, 0.05, -0.01};
  const int n = 121;
  const std::vector<Rigid3d> gt_poses = Line(n, step);
  std::vector<Rigid3d> est_poses = {Pose(0, 0, 0)};
  const auto step_error = [&](int j) { return step * block_error[j / 20]; };
  for (int j = 0; j + 1 < n; ++j) {
    est_poses.push_back(Pose(est_poses.back().translation.x() + step + step_error(j), 0, 0));
  }
  const Trajectory gt = MakeTrajectory(gt_poses), est = MakeTrajectory(est_poses);

  const EvalResult r = Evaluate(gt, est, Options(Alignment::kStart, {10, 20}, 10));
  double total = 0.0;
  int segments = 0;
  for (int k = 0; k < 2; ++k) {
    const double len = k == 0 ? 10.0 : 20.0;
    const int span = static_cast<int>(len / step) + 1;
    double sum = 0.0;
    int count = 0;
    for (int f = 0; f + span < n; f += 10) {
      double err = 0.0;
      for (int j = f; j < f + span; ++j) err += step_error(j);
      sum += std::abs(err) / len;
      ++count;
    }
    EXPECT_EQ(r.kitti_per_length[k].count, count);
    EXPECT_NEAR(r.kitti_per_length[k].t_err_pct, 100.0 * sum / count, 1e-10);
    total += sum;
    segments += count;
  }
  EXPECT_EQ(r.kitti_segments, static_cast<size_t>(segments));
  EXPECT_NEAR(r.kitti_t_err_pct, 100.0 * total / segments, 1e-10);
  ExpectMatchesDevkit(r, DevkitReference(gt_poses, est_poses, {10, 20}, 10));
}

// A 3D path with noisy relative motions, against the devkit transcription, for
// each alignment; sim3 against the devkit run on the scaled estimate.
TEST(Kitti, NoisyPathMatchesDevkitForEveryAlignment) {
  const std::vector<Rigid3d> gt_poses = CurvyPath(700, 0.1, 3);
  std::mt19937_64 rng(4);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<Rigid3d> est_poses = {Pose(1, 2, 3, 0.3) * gt_poses.front()};
  for (size_t i = 1; i < gt_poses.size(); ++i) {
    Vector6d xi;
    xi << 0.003 * noise(rng), 0.003 * noise(rng), 0.003 * noise(rng), 0.002 * noise(rng), 0.002 * noise(rng),
        0.002 * noise(rng);
    // Also 3 % too long, so sim3 has a scale to find.
    Rigid3d rel = gt_poses[i - 1].Inverse() * gt_poses[i];
    rel.translation *= 1.03;
    est_poses.push_back(est_poses.back() * rel * ExpSE3(xi));
  }
  const Trajectory gt = MakeTrajectory(gt_poses), est = MakeTrajectory(est_poses);
  for (Alignment alignment : kAllAlignments) {
    SCOPED_TRACE(std::string(AlignmentName(alignment)));
    const EvalResult r = Evaluate(gt, est, Options(alignment, {10, 20}, 10));
    std::vector<Rigid3d> compared = est_poses;
    for (Rigid3d& p : compared) p.translation *= r.scale;
    ExpectMatchesDevkit(r, DevkitReference(gt_poses, compared, {10, 20}, 10));
    EXPECT_GT(r.kitti_t_err_pct, 0.1);
  }
  EXPECT_NEAR(Evaluate(gt, est, Options(Alignment::kSim3)).scale, 1.0 / 1.03, 0.01);
}

TEST(Kitti, TooShortForAnySegmentIsNaNWithANote) {
  const Trajectory gt = MakeTrajectory(Line(501, 0.1));  // 50 m
  const EvalResult r = Evaluate(gt, gt, EvalOptions());  // 100 .. 800 m
  EXPECT_EQ(r.kitti_segments, 0u);
  EXPECT_TRUE(std::isnan(r.kitti_t_err_pct));
  EXPECT_TRUE(std::isnan(r.kitti_r_err_deg_per_m));
  EXPECT_TRUE(Contains(r.notes, "no segment fits")) << ::testing::PrintToString(r.notes);
  EXPECT_TRUE(Contains(r.notes, "100 m"));
  const nlohmann::json j = r.ToJson();
  EXPECT_TRUE(j["kitti_t_err_pct"].is_null());
  EXPECT_TRUE(j["kitti_r_err_deg_per_m"].is_null());
  EXPECT_EQ(j["kitti_segments"], 0);
  ASSERT_EQ(j["kitti_per_length"].size(), 8u);
  EXPECT_EQ(j["kitti_per_length"][0]["count"], 0);
  EXPECT_TRUE(j["kitti_per_length"][0]["t_err_pct"].is_null());
  // Everything else is still defined.
  EXPECT_EQ(j["ate_rmse_m"], 0.0);
  EXPECT_EQ(j["final_error_pct"], 0.0);
  const std::string table = FormatTable(r);
  EXPECT_NE(table.find("n/a"), std::string::npos) << table;
}

TEST(Kitti, LengthsThatDoNotFitAreNamedInANote) {
  const Trajectory gt = MakeTrajectory(Line(301, 0.1));  // 30 m
  const EvalResult r = Evaluate(gt, gt, Options(Alignment::kStart, {10, 20, 40}));
  EXPECT_GT(r.kitti_per_length[0].count, 0);
  EXPECT_GT(r.kitti_per_length[1].count, 0);
  EXPECT_EQ(r.kitti_per_length[2].count, 0);
  EXPECT_TRUE(std::isnan(r.kitti_per_length[2].t_err_pct));
  EXPECT_EQ(r.kitti_t_err_pct, 0.0);
  EXPECT_TRUE(Contains(r.notes, "no KITTI segment of 40 m fits")) << ::testing::PrintToString(r.notes);
}

// ---------------------------------------------------------------------- RPE

// The estimate repeats every gt relative motion except step j, where it adds
// P. With Δ = 1 only pair j sees an error, E_j = P exactly.
TEST(Rpe, OneBadStep) {
  const std::vector<Rigid3d> gt_poses = CurvyPath(101, 0.5, 5);
  const int bad = 40;
  const auto build = [&](const Rigid3d& perturbation) {
    std::vector<Rigid3d> est = {gt_poses.front()};
    for (size_t i = 0; i + 1 < gt_poses.size(); ++i) {
      Rigid3d next = est.back() * (gt_poses[i].Inverse() * gt_poses[i + 1]);
      if (static_cast<int>(i) == bad) next = next * perturbation;
      est.push_back(next);
    }
    return MakeTrajectory(est);
  };
  const Trajectory gt = MakeTrajectory(gt_poses);

  const Rigid3d p = Pose(0.0, 0.3, 0.0, 2.0 * kDeg);
  const EvalResult r = Evaluate(gt, build(p), Options(Alignment::kStart, {5}));
  EXPECT_EQ(r.rpe_pairs, 100u);
  EXPECT_NEAR(r.rpe_trans_rmse_m, 0.3 / std::sqrt(100.0), 1e-10);
  EXPECT_NEAR(r.rpe_trans_mean_m, 0.3 / 100.0, 1e-10);
  EXPECT_NEAR(r.rpe_rot_rmse_deg, 2.0 / std::sqrt(100.0), 1e-9);
  EXPECT_NEAR(r.rpe_rot_mean_deg, 2.0 / 100.0, 1e-9);
  EXPECT_EQ(r.ToJson()["rpe_trans_m"], r.rpe_trans_rmse_m);
  EXPECT_EQ(r.ToJson()["rpe_rot_deg"], r.rpe_rot_rmse_deg);

  // Δ = 2 with a pure translation P: the pairs (j-1, j+1) and (j, j+2) both
  // contain the step; the second sees P conjugated by the next motion, whose
  // translation has the same length. 2 bad of 99 pairs.
  EvalOptions options = Options(Alignment::kStart, {5});
  options.rpe_delta_frames = 2;
  const EvalResult r2 = Evaluate(gt, build(Pose(0.0, 0.3, 0.0)), options);
  EXPECT_EQ(r2.rpe_pairs, 99u);
  EXPECT_NEAR(r2.rpe_trans_rmse_m, 0.3 * std::sqrt(2.0 / 99.0), 1e-10);
  EXPECT_NEAR(r2.rpe_trans_mean_m, 0.3 * 2.0 / 99.0, 1e-10);
  EXPECT_LT(r2.rpe_rot_rmse_deg, 1e-9);
}

TEST(Rpe, DeltaBeyondTheTrajectoryIsNaNWithANote) {
  const Trajectory gt = MakeTrajectory(Line(5, 1.0));
  EvalOptions options = Options(Alignment::kStart, {1});
  options.rpe_delta_frames = 5;
  const EvalResult r = Evaluate(gt, gt, options);
  EXPECT_EQ(r.rpe_pairs, 0u);
  EXPECT_TRUE(std::isnan(r.rpe_trans_rmse_m));
  EXPECT_TRUE(r.ToJson()["rpe_trans_m"].is_null());
  EXPECT_TRUE(Contains(r.notes, "RPE undefined"));
}

// ---------------------------------------------------------- noise, optimality

// Independent position noise σ per axis: without drift the ATE RMSE is
// σ·sqrt(3) (within 3 % for 10 000 samples), and each alignment can only
// lower it, as each minimises over a larger set of transforms.
TEST(Evaluate, PositionNoiseAndAlignmentOptimality) {
  const double sigma = 0.05;
  const std::vector<Rigid3d> gt_poses = CurvyPath(10000, 0.1, 6);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<Rigid3d> est_poses;
  for (const Rigid3d& p : gt_poses) {
    est_poses.push_back(Rigid3d(p.rotation, p.translation + Eigen::Vector3d(noise(rng), noise(rng), noise(rng))));
  }
  const Trajectory gt = MakeTrajectory(gt_poses), est = MakeTrajectory(est_poses);
  const EvalResult none = Evaluate(gt, est, Options(Alignment::kNone));
  const EvalResult se3 = Evaluate(gt, est, Options(Alignment::kSe3));
  const EvalResult sim3 = Evaluate(gt, est, Options(Alignment::kSim3));
  EXPECT_NEAR(none.ate_rmse_m, sigma * std::sqrt(3.0), 0.03 * sigma * std::sqrt(3.0));
  EXPECT_LE(se3.ate_rmse_m, none.ate_rmse_m);
  EXPECT_LE(sim3.ate_rmse_m, se3.ate_rmse_m);
  EXPECT_NEAR(sim3.scale, 1.0, 1e-3);
  // RPE of independent noise: the difference of two noisy positions, σ·sqrt(6).
  EXPECT_NEAR(none.rpe_trans_rmse_m, sigma * std::sqrt(6.0), 0.03 * sigma * std::sqrt(6.0));
}

// ------------------------------------------------------------- association

std::vector<Rigid3d> Still(int n) { return std::vector<Rigid3d>(n, Rigid3d::Identity()); }

TEST(Associate, OffsetWithinToleranceMatchesAll) {
  const Trajectory gt = MakeTrajectory(Line(200, 0.1), 0.1);
  const Trajectory est = MakeTrajectory(Line(200, 0.1), 0.1, 0.003);
  const std::vector<IndexPair> pairs = AssociateByTime(gt, est, 0.01);
  ASSERT_EQ(pairs.size(), 200u);
  for (size_t i = 0; i < pairs.size(); ++i) EXPECT_EQ(pairs[i], (IndexPair{i, i}));
  const EvalResult r = Evaluate(gt, est, Options(Alignment::kStart));
  EXPECT_EQ(r.matched_poses, 200u);
  EXPECT_EQ(r.ate_max_m, 0.0);
}

TEST(Associate, OffsetBeyondToleranceIsAnErrorThatShowsTheSpans) {
  const Trajectory gt = MakeTrajectory(Line(200, 0.1), 0.1);
  const Trajectory est = MakeTrajectory(Line(200, 0.1), 0.1, 0.020);
  EXPECT_TRUE(AssociateByTime(gt, est, 0.01).empty());
  try {
    Evaluate(gt, est, EvalOptions(), "gt.tum", "est.tum");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_EQ(e.file(), "est.tum");
    EXPECT_EQ(e.field(), "timestamps");
    for (const char* part : {"matched 0", "0.01 s", "gt.tum: 200 poses, t in [0, 19.9] s",
                             "est.tum: 200 poses, t in [0.02, 19.92] s"}) {
      EXPECT_NE(what.find(part), std::string::npos) << part << " in: " << what;
    }
  }
}

TEST(Associate, NanosecondStampsGetAHint) {
  const Trajectory gt = MakeTrajectory(Still(10), 0.1);
  const Trajectory est = MakeTrajectory(Still(10), 1e8, 1.7e18);
  try {
    Evaluate(gt, est, EvalOptions());
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nanoseconds"), std::string::npos) << e.what();
  }
}

TEST(Associate, HalfRateEstimateMatchesEveryOtherGroundTruthPose) {
  const Trajectory gt = MakeTrajectory(Line(101, 0.1), 0.1);
  const Trajectory est = MakeTrajectory(Line(51, 0.2), 0.2);
  const std::vector<IndexPair> pairs = AssociateByTime(gt, est, 0.01);
  ASSERT_EQ(pairs.size(), 51u);
  for (size_t k = 0; k < pairs.size(); ++k) EXPECT_EQ(pairs[k], (IndexPair{2 * k, k}));
  const EvalResult r = Evaluate(gt, est, Options(Alignment::kStart, {5}));
  EXPECT_LT(r.ate_max_m, 1e-12);
  EXPECT_NEAR(r.distance_m, 10.0, 1e-9);
}

// Double-rate estimate: poses between two gt poses are 50 ms from both, and
// even with a 60 ms tolerance never reuse a gt pose already taken (exactly)
// by its neighbours; a nearest-neighbour rule per estimate would use each gt
// pose twice.
TEST(Associate, GroundTruthPosesAreNeverReused) {
  const Trajectory gt = MakeTrajectory(Still(11), 0.1);
  const Trajectory est = MakeTrajectory(Still(21), 0.05);
  const std::vector<IndexPair> pairs = AssociateByTime(gt, est, 0.06);
  ASSERT_EQ(pairs.size(), 11u);
  for (size_t k = 0; k < pairs.size(); ++k) EXPECT_EQ(pairs[k], (IndexPair{k, 2 * k}));
}

// Two estimates nearest to the same gt pose: the closer wins, the other takes
// the nearest gt pose still free on its side, if within tolerance.
TEST(Associate, ContestedPoseGoesToTheCloserEstimate) {
  Trajectory gt, est;
  for (double t : {0.0, 1.0, 2.0}) gt.Add(t, Rigid3d());
  for (double t : {0.9, 1.05}) est.Add(t, Rigid3d());
  EXPECT_EQ(AssociateByTime(gt, est, 0.5), (std::vector<IndexPair>{{1, 1}}));
  EXPECT_EQ(AssociateByTime(gt, est, 1.0), (std::vector<IndexPair>{{0, 0}, {1, 1}}));
}

// With a tolerance wider than the sampling, associate.py can pair across:
// gt {0, 0.5}, est {0.5, 1.0}: (gt 0.5, est 0.5) first, then (gt 0, est 1.0).
// Pairs here never cross, so the second is refused.
TEST(Associate, PairsNeverCross) {
  Trajectory gt, est;
  for (double t : {0.0, 0.5}) gt.Add(t, Rigid3d());
  for (double t : {0.5, 1.0}) est.Add(t, Rigid3d());
  EXPECT_EQ(AssociateByTime(gt, est, 1.5), (std::vector<IndexPair>{{1, 0}}));
}

// The eager form of the documented rule: every candidate pair sorted by
// (|Δt|, est, gt), accepted if both poses are free and it crosses no accepted
// pair.
std::vector<IndexPair> EagerAssociate(const Trajectory& gt, const Trajectory& est, double max_diff) {
  std::vector<std::tuple<double, size_t, size_t>> candidates;
  for (size_t e = 0; e < est.size(); ++e) {
    for (size_t g = 0; g < gt.size(); ++g) {
      const double dt = std::abs(gt[g].t - est[e].t);
      if (dt <= max_diff) candidates.emplace_back(dt, e, g);
    }
  }
  std::sort(candidates.begin(), candidates.end());
  std::vector<IndexPair> accepted;
  for (const auto& [dt, e, g] : candidates) {
    bool ok = true;
    for (const IndexPair& p : accepted) {
      if (p.est == e || p.gt == g || ((p.est < e) != (p.gt < g))) ok = false;
    }
    if (ok) accepted.push_back({g, e});
  }
  std::sort(accepted.begin(), accepted.end(), [](const IndexPair& a, const IndexPair& b) { return a.est < b.est; });
  return accepted;
}

TEST(Associate, RandomTimesMatchTheEagerRule) {
  std::mt19937_64 rng(8);
  std::exponential_distribution<double> gap(10.0);
  std::uniform_real_distribution<double> tolerance(0.0, 0.3);
  size_t total = 0;
  for (int trial = 0; trial < 200; ++trial) {
    Trajectory gt, est;
    double t = 0.0;
    for (int i = 0; i < 40; ++i) gt.Add(t += gap(rng), Rigid3d());
    t = 0.0;
    for (int i = 0; i < 30; ++i) est.Add(t += 1.3 * gap(rng), Rigid3d());
    const double tol = tolerance(rng);
    const std::vector<IndexPair> pairs = AssociateByTime(gt, est, tol);
    ASSERT_EQ(pairs, EagerAssociate(gt, est, tol)) << "trial " << trial;
    for (size_t k = 0; k < pairs.size(); ++k) {
      EXPECT_LE(std::abs(gt[pairs[k].gt].t - est[pairs[k].est].t), tol);
      if (k > 0) {
        EXPECT_LT(pairs[k - 1].gt, pairs[k].gt);
        EXPECT_LT(pairs[k - 1].est, pairs[k].est);
      }
    }
    total += pairs.size();
  }
  EXPECT_GT(total, 2000u);  // the trials do match plenty
}

// ------------------------------------------------------------------ bad input

TEST(Evaluate, FewerThanTwoMatchesIsAnError) {
  const Trajectory one = MakeTrajectory(Line(1, 1.0));
  EXPECT_THROW(Evaluate(one, one, EvalOptions()), Error);
  EXPECT_THROW(Evaluate(Trajectory(), MakeTrajectory(Line(5, 1.0)), EvalOptions()), Error);
}

TEST(Evaluate, NonFinitePoseIsAnErrorNamingThePose) {
  std::vector<Rigid3d> poses = Line(10, 1.0);
  poses[7].translation.y() = std::numeric_limits<double>::quiet_NaN();
  const Trajectory gt = MakeTrajectory(Line(10, 1.0)), est = MakeTrajectory(poses);
  try {
    Evaluate(gt, est, EvalOptions(), "gt.tum", "est.tum");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), "est.tum");
    EXPECT_EQ(e.field(), "pose 7 (t = 0.7000000000000001)");
  }
}

TEST(Evaluate, StillGroundTruthLeavesPercentagesUndefined) {
  const Trajectory gt = MakeTrajectory(Still(20));
  const Trajectory est = MakeTrajectory(Line(20, 0.01));
  const EvalResult r = Evaluate(gt, est, Options(Alignment::kStart, {1}));
  EXPECT_EQ(r.distance_m, 0.0);
  EXPECT_NEAR(r.final_error_m, 0.19, 1e-12);
  EXPECT_TRUE(std::isnan(r.final_error_pct));
  EXPECT_TRUE(std::isnan(r.kitti_t_err_pct));
  EXPECT_TRUE(Contains(r.notes, "does not move"));
  EXPECT_TRUE(r.ToJson()["final_error_pct"].is_null());
  // sim3 has no scale to find.
  EXPECT_THROW(Evaluate(gt, est, Options(Alignment::kSim3)), Error);
  EXPECT_THROW(Evaluate(est, gt, Options(Alignment::kSim3)), Error);
}

// ----------------------------------------------------------------- options

TEST(EvalOptions, DefaultsAreTheKittiBenchmarkOnes) {
  const EvalOptions o;
  EXPECT_EQ(o.alignment, Alignment::kStart);
  EXPECT_EQ(o.max_time_diff, 0.01);
  EXPECT_EQ(o.segment_lengths, (std::vector<double>{100, 200, 300, 400, 500, 600, 700, 800}));
  EXPECT_EQ(o.segment_step_frames, 10);
  EXPECT_EQ(o.rpe_delta_frames, 1);
  EXPECT_NO_THROW(o.Check());
}

TEST(EvalOptions, CheckNamesTheFieldAndTheFlagAtTheCommandLine) {
  // The message without a binder (library use) and with one (the CLI).
  const auto message = [](const std::function<void(EvalOptions&)>& change, bool bound) {
    EvalOptions o;
    CLI::App app;
    std::optional<OptionsBinder> binder;
    if (bound) {
      binder.emplace(&app);
      o.Bind(*binder);
    }
    change(o);
    try {
      o.Check();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  struct Case {
    std::function<void(EvalOptions&)> change;
    std::string field, flag, expectation;
  };
  const std::vector<Case> cases = {
      {[](EvalOptions& o) { o.max_time_diff = -1; }, "max_time_diff", "--max-time-diff",
       "a finite number of seconds >= 0, got -1"},
      {[](EvalOptions& o) { o.max_time_diff = std::nan(""); }, "max_time_diff", "--max-time-diff",
       "a finite number of seconds >= 0, got nan"},
      {[](EvalOptions& o) { o.segment_lengths = {}; }, "segment_lengths", "--segments",
       "at least one segment length in metres"},
      {[](EvalOptions& o) {
         o.segment_lengths = {10, 0};
       },
       "segment_lengths", "--segments", "positive segment lengths in metres, got 0"},
      {[](EvalOptions& o) {
         o.segment_lengths = {10, 20, 10};
       },
       "segment_lengths", "--segments", "distinct segment lengths, got 10 twice"},
      {[](EvalOptions& o) { o.segment_step_frames = 0; }, "segment_step_frames", "--segment-step",
       "a number of poses >= 1, got 0"},
      {[](EvalOptions& o) { o.rpe_delta_frames = -2; }, "rpe_delta_frames", "--rpe-delta",
       "a number of poses >= 1, got -2"},
      {[](EvalOptions& o) { o.alignment = static_cast<Alignment>(7); }, "alignment", "--align",
       "one of start, se3, sim3, none, got value 7"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(message(c.change, false), "EvalOptions: " + c.field + ": expected " + c.expectation);
    EXPECT_EQ(message(c.change, true), c.flag + ": expected " + c.expectation);
  }
  // Evaluate checks too.
  EvalOptions bad;
  bad.rpe_delta_frames = 0;
  const Trajectory gt = MakeTrajectory(Line(5, 1.0));
  EXPECT_THROW(Evaluate(gt, gt, bad), Error);
}

TEST(EvalOptions, BindParsesTheCommandLine) {
  EvalOptions o;
  CLI::App app;
  OptionsBinder binder(&app);
  o.Bind(binder);
  const std::string help = app.help();
  for (const char* part : {"--align", "start|se3|sim3|none", "--max-time-diff", "--segments", "--segment-step",
                           "--rpe-delta"}) {
    EXPECT_NE(help.find(part), std::string::npos) << part << " in:\n" << help;
  }
  EXPECT_EQ(help.find("->"), std::string::npos) << help;  // no integer mapping shown
  EXPECT_EQ(binder.Settings()["align"], "start");

  const char* argv[] = {"eval", "--align", "SIM3", "--segments", "5,10,20,40", "--max-time-diff", "0.02",
                        "--segment-step", "5", "--rpe-delta", "3"};
  app.parse(static_cast<int>(std::size(argv)), argv);
  EXPECT_EQ(o.alignment, Alignment::kSim3);
  EXPECT_EQ(o.segment_lengths, (std::vector<double>{5, 10, 20, 40}));
  EXPECT_EQ(o.max_time_diff, 0.02);
  EXPECT_EQ(o.segment_step_frames, 5);
  EXPECT_EQ(o.rpe_delta_frames, 3);
  const nlohmann::json settings = binder.Settings();
  EXPECT_EQ(settings["align"], "sim3");
  EXPECT_EQ(settings["segments"], nlohmann::json({5.0, 10.0, 20.0, 40.0}));
  EXPECT_NO_THROW(o.Check());

  for (const char* bad : {"bogus", "2", ""}) {
    EvalOptions o2;
    CLI::App app2;
    OptionsBinder binder2(&app2);
    o2.Bind(binder2);
    const char* argv2[] = {"eval", "--align", bad};
    EXPECT_THROW(app2.parse(3, argv2), CLI::ParseError) << bad;
  }
}

TEST(EvalOptions, AlignmentNamesRoundTrip) {
  for (Alignment a : kAllAlignments) EXPECT_EQ(ParseAlignment(AlignmentName(a)), a);
  EXPECT_EQ(ParseAlignment("Se3"), Alignment::kSe3);
  EXPECT_EQ(ParseAlignment("sim"), std::nullopt);
}

// ------------------------------------------------------------------ output

TEST(EvalResult, JsonHasTheDocumentedKeys) {
  const Trajectory gt = MakeTrajectory(CurvyPath(300, 0.1, 9));
  const Trajectory est = MakeTrajectory(CurvyPath(300, 0.1, 10));
  const EvalResult r = Evaluate(gt, est, Options(Alignment::kSim3, {5, 10}));
  const nlohmann::json j = r.ToJson();
  for (const char* key :
       {"alignment", "scale", "gt_world_from_est_world", "gt_poses", "est_poses", "matched_poses", "gt_duration_s",
        "distance_m", "ate_rmse_m", "ate_mean_m", "ate_median_m", "ate_max_m", "rpe_delta_frames", "rpe_pairs",
        "rpe_trans_m", "rpe_trans_rmse_m", "rpe_trans_mean_m", "rpe_rot_deg", "rpe_rot_rmse_deg", "rpe_rot_mean_deg",
        "final_error_m", "final_error_pct", "kitti_segment_step_frames", "kitti_segments", "kitti_t_err_pct",
        "kitti_r_err_deg_per_m", "kitti_per_length", "notes"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j.size(), 28u) << j.dump(2);
  EXPECT_EQ(j["alignment"], "sim3");
  EXPECT_EQ(j["matched_poses"], 300);
  EXPECT_EQ(j["ate_rmse_m"], r.ate_rmse_m);
  EXPECT_EQ(j["kitti_t_err_pct"], r.kitti_t_err_pct);
  EXPECT_EQ(j["kitti_per_length"][1]["length_m"], 10.0);
  EXPECT_EQ(j["kitti_per_length"][1]["count"], r.kitti_per_length[1].count);
  EXPECT_EQ(j["gt_world_from_est_world"]["rotation_xyzw"].size(), 4u);
  EXPECT_TRUE(j["notes"].is_array());
}

TEST(EvalResult, TableHasAlignedRowsWithUnits) {
  const Trajectory gt = MakeTrajectory(Line(301, 0.1));
  std::vector<Rigid3d> est_poses = Line(301, 0.1);
  for (Rigid3d& p : est_poses) p.translation *= 1.01;
  const EvalResult r = Evaluate(gt, MakeTrajectory(est_poses), Options(Alignment::kStart, {10, 20, 40}));
  const std::string table = FormatTable(r);
  for (const char* part : {"alignment start", "ATE RMSE", "RPE (delta 1, 300 pairs) translation RMSE",
                           "final position error", "% of distance", "KITTI translation error", "deg/m",
                           "length [m]", "t_err [%]", "notes:", "no KITTI segment of 40 m"}) {
    EXPECT_NE(table.find(part), std::string::npos) << part << " in:\n" << table;
  }
  // Metric rows: the value column ends at the same place on every row.
  std::vector<std::string> lines;
  for (size_t start = 0, end; (end = table.find('\n', start)) != std::string::npos; start = end + 1) {
    lines.push_back(table.substr(start, end - start));
  }
  const size_t header_end = lines[1].find("value") + 5;
  int metric_rows = 0;
  for (size_t i = 2; i < lines.size() && lines[i].rfind("KITTI segments,", 0) != 0; ++i) {
    const size_t unit_start = lines[i].find_first_not_of(' ', header_end);
    EXPECT_EQ(lines[i][header_end - 1] != ' ', true) << lines[i];
    EXPECT_EQ(unit_start, header_end + 2) << lines[i];
    ++metric_rows;
  }
  EXPECT_EQ(metric_rows, 14);
  // 1 % of 30 m, right-aligned before its unit.
  EXPECT_NE(table.find(" 0.3  m\n"), std::string::npos) << table;
  EXPECT_NE(table.find(" 1  % of distance\n"), std::string::npos) << table;
}

}  // namespace
}  // namespace traverse
