// The frame loop of `traverse track`: a target designated in the left image
// of a stereo dataset, followed through every later frame with the rover's
// motion estimate and the mast angles as the prediction, and compared with
// the ground truth where the dataset has it (docs/tracking.md).
//
//   TrackRunOptions options;                       // --motion, --tracker, tracker options
//   TrackReport r = RunTracking(dataset, Designation{0, {412.0, 233.0}}, options);
//   WriteTrackCsv(ws / "track.csv", r);  WriteJsonFile(ws / "track.json", r.ToJson());
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>

#include "traverse/io/dataset.h"
#include "traverse/tracking/target_tracker.h"
#include "traverse/util/options.h"

namespace traverse {

enum class TrackMotion {
  kDeadReckoning,  // wheels + gyro (odometry/dead_reckoning.h): what the rover knows onboard
  kGroundTruth,    // the dataset's ground truth (a check of the image part alone)
  kNone,           // no motion estimate: the last position is the prediction
};
inline const EnumNames<TrackMotion> kTrackMotionNames = {
    {"deadreckoning", TrackMotion::kDeadReckoning}, {"groundtruth", TrackMotion::kGroundTruth}, {"none", TrackMotion::kNone}};

enum class TrackerKind {
  kTraverse,  // ours (target_tracker.h)
  kCsrt,      // OpenCV's CSRT (opencv_tracking), for comparison
  kKcf,       // OpenCV's KCF, for comparison
};
inline const EnumNames<TrackerKind> kTrackerKindNames = {
    {"traverse", TrackerKind::kTraverse}, {"csrt", TrackerKind::kCsrt}, {"kcf", TrackerKind::kKcf}};

struct TrackRunOptions {
  TrackMotion motion = TrackMotion::kDeadReckoning;
  TrackerKind tracker = TrackerKind::kTraverse;
  TargetTrackerOptions target;
  void Bind(OptionsBinder& b);
  void Check() const;
};

// A pixel of the stereo left camera's (raw) image at a frame.
struct Designation {
  int64_t frame = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  // Where the pixel came from, as a refused designation names it: the
  // option (file "--target", no field) or the manifest's "target.pixel".
  std::string file = "--target";
  std::string field;
};

struct TrackFrame {
  int64_t frame = 0;
  double t = 0.0;
  TargetStatus status = TargetStatus::kTracked;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // raw left image
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // raw left camera frame [m]
  bool stereo_ok = false;
  std::string fallbacks;  // ';'-separated, empty when none
  double ncc = 0.0;
  double update_ms = 0.0;
  // Mast angles that would re-centre the tracked point (mast cameras), rad.
  std::optional<std::pair<double, double>> pointing;
  std::vector<Eigen::Vector2d> outline;  // raw left image
  // Against the ground truth, when the dataset has it.
  std::optional<Eigen::Vector2d> true_pixel;
  std::optional<Eigen::Vector3d> true_point;
  double px_error = 0.0, error_3d_m = 0.0;
};

struct TrackReport {
  std::string dataset;
  Designation designation;
  TrackRunOptions options;
  std::string motion_used;  // the motion source actually used
  std::vector<TrackFrame> frames;
  bool has_truth = false;
  nlohmann::json settings;  // the options as bound on the command line
  nlohmann::json ToJson() const;
};

// The designated target of a dataset (dataset.json "target"), or nothing.
std::optional<Designation> DatasetDesignation(const Dataset& dataset);

// Runs the tracker from the designation frame to the last frame. Throws
// Error for a dataset without a stereo pair, a frame out of range, an
// unusable designation (tracking/target_tracker.h) or a motion source the
// dataset lacks (no wheels for dead reckoning, no ground truth).
TrackReport RunTracking(const Dataset& dataset, const Designation& designation, const TrackRunOptions& options,
                        const std::function<void()>& on_frame = {});

// track.csv: one row per frame (docs/tracking.md).
std::string TrackCsv(const TrackReport& report);
// The left image of a frame with the tracked point (crosshair), the
// template outline and, with ground truth, the true point (small circle).
cv::Mat TrackOverlay(const Dataset& dataset, const TrackFrame& frame);

}  // namespace traverse
