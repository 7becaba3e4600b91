// Trajectory evaluation against ground truth: absolute trajectory error (ATE),
// relative pose error (RPE), final error as a percentage of the distance
// driven, and the KITTI odometry benchmark's segment errors — the numbers
// `traverse eval` prints and every stage's summary JSON records.
//
//   Trajectory gt = ReadTumTrajectory("groundtruth.tum");
//   Trajectory est = ReadTumTrajectory("ws/trajectory.tum");
//   EvalOptions options;                       // --align start, KITTI lengths
//   options.alignment = EvalOptions::Alignment::kSim3;
//   EvalResult r = Evaluate(gt, est, options, "groundtruth.tum", "trajectory.tum");
//   std::cout << FormatTable(r);               // human-readable
//   summary["eval"] = r.ToJson();              // machine-readable
//
// Both trajectories are world_from_body, times in seconds (DESIGN.md). Poses
// are paired by timestamp (AssociateByTime), the estimate is aligned to the
// ground truth over the pairs (EvalOptions::Alignment), and every metric is
// computed over the matched, aligned poses only: "frames" below always count
// matched poses, not lines of either file. docs/eval.md gives every
// definition with its formula and how each number relates to evo and to the
// KITTI devkit.
//
// A metric that is undefined for the input (no KITTI segment fits in a short
// traverse, the ground truth does not move, too few poses for the RPE step)
// is NaN in EvalResult, null in ToJson(), "n/a" in FormatTable(), and
// EvalResult::notes says why. It is never silently 0.
#pragma once

#include <cstddef>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "traverse/geometry/rigid3.h"
#include "traverse/geometry/trajectory.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {

struct EvalOptions {
  // How the estimate is brought onto the ground truth before errors are
  // measured. Only the absolute numbers (ATE, final error) depend on the
  // rigid part; RPE and KITTI errors compare relative motions, which a rigid
  // alignment leaves unchanged, but they do use the sim3 scale.
  enum class Alignment {
    // Both trajectories re-expressed relative to their first matched pose
    // (gt_0⁻¹·gt_i and est_0⁻¹·est_i), as a rover knows its motion only
    // relative to where it started. The error at the first pose is 0 and the
    // error grows with drift, as an operator sees it. evo: --align_origin.
    kStart,
    // Rotation + translation minimising the squared position differences over
    // all matched poses (Umeyama 1991, without scale). evo: --align.
    kSe3,
    // As kSe3 with a scale factor (Umeyama 1991), for monocular estimates
    // whose scale is unobservable; EvalResult::scale reports it and every
    // metric uses the scaled estimate. evo: --align --correct_scale.
    kSim3,
    // The estimate as given, in the ground-truth world frame. evo: no flag.
    kNone,
  };

  // Alignment before measuring (CLI --align start|se3|sim3|none).
  Alignment alignment = Alignment::kStart;
  // Timestamp association tolerance, in seconds (finite, >= 0; 0 pairs only
  // identical stamps): an estimated pose is paired with a ground-truth pose at
  // most this far away in time (AssociateByTime). TUM's associate.py: 0.02.
  double max_time_diff = 0.01;
  // KITTI segment lengths, in metres (at least one; each finite, > 0 and
  // distinct), measured along the ground-truth path. The KITTI benchmark uses
  // 100, 200, ..., 800 m; short traverses need shorter ones, e.g. 5,10,20,40.
  std::vector<double> segment_lengths = {100, 200, 300, 400, 500, 600, 700, 800};
  // A KITTI segment starts at every this many matched poses (>= 1). The
  // devkit's step_size is 10: once per second at KITTI's 10 Hz.
  int segment_step_frames = 10;
  // RPE compares the motion from matched pose i to matched pose i + this
  // (>= 1), for every i (evo_rpe --delta N --delta_unit f --all_pairs).
  int rpe_delta_frames = 1;

  // Binds --align, --max-time-diff, --segments (comma-separated),
  // --segment-step and --rpe-delta. A bad --align value is a CLI11 parse
  // error; call Check() after parsing for the numeric ranges.
  void Bind(OptionsBinder& b);
  // Throws OptionError("EvalOptions", field, expectation) for a value out of range.
  void Check() const;
};

// The alignments' names ("start", "se3", "sim3", "none"), for the CLI, JSON and logs.
inline const EnumNames<EvalOptions::Alignment> kAlignmentNames = {{"start", EvalOptions::Alignment::kStart},
                                                                  {"se3", EvalOptions::Alignment::kSe3},
                                                                  {"sim3", EvalOptions::Alignment::kSim3},
                                                                  {"none", EvalOptions::Alignment::kNone}};
// "start", "se3", "sim3", "none".
std::string AlignmentName(EvalOptions::Alignment alignment);
// Inverse of AlignmentName (case-insensitive); std::nullopt for anything else.
std::optional<EvalOptions::Alignment> ParseAlignment(std::string_view name);

// A ground-truth pose and the estimated pose paired with it.
struct IndexPair {
  size_t gt = 0;   // index into the ground-truth trajectory
  size_t est = 0;  // index into the estimated trajectory
  friend bool operator==(const IndexPair&, const IndexPair&) = default;
};

// Pairs poses by timestamp: each estimated pose with the nearest ground-truth
// pose within `max_diff` seconds (|t_gt - t_est| <= max_diff), one-to-one and
// monotone in time (pairs never cross: est_a < est_b implies gt_a < gt_b).
//
// Greedy nearest first, like TUM's associate.py: candidate pairs are taken in
// order of increasing |Δt| (ties: earlier estimate, then earlier ground truth)
// and accepted unless a pose is already paired or the pair would cross an
// accepted one. So an estimated pose gets its nearest ground-truth pose unless
// a closer estimated pose took it, in which case it gets the nearest one left
// in between its neighbours' partners, if within tolerance. When max_diff is
// below both trajectories' sampling intervals no pair can cross and the result
// equals associate.py's (which requires |Δt| < max_diff, strictly); unlike
// evo's nearest-neighbour matching, no pose is ever used twice. There is no
// interpolation: a ground-truth pose is used at its own time, so max_diff
// bounds the timing error the comparison tolerates. Sorted by estimate index.
// Time O(k log n) for n estimated poses and k candidate pairs examined (a few
// per pose unless max_diff spans many samples); memory O(n).
std::vector<IndexPair> AssociateByTime(const Trajectory& gt, const Trajectory& est, double max_diff);

// KITTI errors of the segments of one length.
struct KittiLengthError {
  double length_m = 0.0;
  int count = 0;  // segments of this length that fit in the ground-truth path
  // 100 · mean over these segments of t_err / length; NaN when count == 0.
  double t_err_pct = std::numeric_limits<double>::quiet_NaN();
  // Mean over these segments of r_err / length, in degrees per metre.
  double r_err_deg_per_m = std::numeric_limits<double>::quiet_NaN();
};

// Every number of one evaluation. Units are in the names; undefined numbers
// are NaN (see the file comment). With gt_i, est_i the i-th matched pair of
// aligned poses (i = 0 .. n-1) and p(·) a position:
struct EvalResult {
  static constexpr double kUndefined = std::numeric_limits<double>::quiet_NaN();

  EvalOptions::Alignment alignment = EvalOptions::Alignment::kStart;
  // sim3 scale applied to the estimate (s in gt ≈ s·R·est + t); 1 otherwise.
  double scale = 1.0;
  // The alignment as a rigid transform, est world into gt world (for kStart
  // gt_0·est_0⁻¹; identity for kNone); with `scale`, p_gt ≈ R·(scale·p_est) + t.
  Rigid3d gt_world_from_est_world;

  size_t gt_poses = 0;                // poses in the ground-truth trajectory
  size_t est_poses = 0;               // poses in the estimated trajectory
  size_t matched_poses = 0;           // n, pairs found by AssociateByTime
  double gt_duration_s = kUndefined;  // t of the last minus the first matched gt pose
  // Ground-truth path length over the matched poses: Σ |p(gt_i+1) - p(gt_i)|.
  double distance_m = kUndefined;

  // ATE: statistics of e_i = |p(gt_i) - p(est_i)| over all n pairs (the first
  // included: 0 for kStart). RMSE = sqrt(Σ e_i² / n); median of an even count
  // is the mean of the middle two (numpy, evo).
  double ate_rmse_m = kUndefined;
  double ate_mean_m = kUndefined;
  double ate_median_m = kUndefined;
  double ate_max_m = kUndefined;

  // RPE over every pair (i, j = i + Δ), Δ = rpe_delta_frames:
  //   E_i = (gt_i⁻¹·gt_j)⁻¹ · (est_i⁻¹·est_j),
  // translation error |t(E_i)| [m], rotation error angle(E_i) [deg]. Both the
  // RMSE (what evo's statistics table reports as "rmse" and what ToJson()
  // writes as rpe_trans_m / rpe_rot_deg) and the mean are kept.
  int rpe_delta_frames = 1;
  size_t rpe_pairs = 0;  // n - Δ; 0 leaves the RPE numbers NaN
  double rpe_trans_rmse_m = kUndefined;
  double rpe_trans_mean_m = kUndefined;
  double rpe_rot_rmse_deg = kUndefined;
  double rpe_rot_mean_deg = kUndefined;

  // |p(gt_n-1) - p(est_n-1)|, and that as a percentage of distance_m (NaN when
  // the ground truth does not move).
  double final_error_m = kUndefined;
  double final_error_pct = kUndefined;

  // KITTI odometry devkit segment errors (evaluate_odometry.cpp,
  // calcSequenceErrors): for first = 0, step, 2·step, ... and each length L,
  // last = the first matched pose with dist(last) > dist(first) + L (no
  // segment if none), where dist is the cumulative ground-truth path length;
  //   pose_error = (est_first⁻¹·est_last)⁻¹ · (gt_first⁻¹·gt_last),
  //   t_err = |t(pose_error)|, r_err = angle(pose_error) [rad].
  // kitti_t_err_pct = 100 · mean of t_err/L over all segments of all lengths,
  // kitti_r_err_deg_per_m = mean of r_err/L in degrees per metre — the
  // devkit's summary numbers (its stats.txt holds t_err/L and r_err/L as a
  // fraction and in rad/m). The angle is computed as 2·atan2(|q.vec|, |q.w|),
  // which equals the devkit's acos((trace(R) - 1)/2) but keeps its precision
  // near 0, where acos loses half the digits.
  int kitti_segment_step_frames = 10;
  size_t kitti_segments = 0;  // 0 leaves the two numbers below NaN
  double kitti_t_err_pct = kUndefined;
  double kitti_r_err_deg_per_m = kUndefined;
  std::vector<KittiLengthError> kitti_per_length;  // one per segment length, in option order

  // Why a number is NaN, or what to read into it; for people, not parsing.
  std::vector<std::string> notes;

  // The pairs used (AssociateByTime) and e_i, the position error of each, for
  // plots. Not part of ToJson().
  std::vector<IndexPair> matches;
  std::vector<double> ate_errors_m;

  // Every number above except matches / ate_errors_m, under its field name
  // (and rpe_trans_m = rpe_trans_rmse_m, rpe_rot_deg = rpe_rot_rmse_deg);
  // NaN as null. docs/eval.md lists the keys.
  nlohmann::json ToJson() const;
};

// Associates, aligns and measures. `gt_name` / `est_name` (usually the file
// paths) name the inputs in error messages. Calls options.Check().
//
// Throws Error for bad input: a non-finite time, position or orientation;
// fewer than 2 matched poses (the message gives both trajectories' pose
// counts and time spans and the tolerance, so a file in nanoseconds or on
// another epoch is obvious); for kSim3, a trajectory whose matched positions
// all coincide (the scale is undefined). A ground truth that does not move is
// not an error: the percentages are NaN with a note.
EvalResult Evaluate(const Trajectory& gt, const Trajectory& est, const EvalOptions& options,
                    const std::string& gt_name = "ground truth", const std::string& est_name = "estimate");

// The table `traverse eval` prints: one row per metric with its unit, then one
// row per KITTI segment length, then the notes. Columns are aligned; numbers
// have 6 significant digits; NaN reads "n/a". Ends with a newline.
std::string FormatTable(const EvalResult& result);

}  // namespace traverse
