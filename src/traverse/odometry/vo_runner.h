// Odometry over a whole dataset: what `traverse odometry` runs. The runner
// is the controller: it decodes and rectifies the images (image_source.h),
// gives each estimator its motion prior, composes the steps into the
// trajectory, carries failed steps by a flagged fallback, evaluates against
// the dataset's ground truth, and returns the typed OdometryReport
// (odometry_report.h). The estimators (stereo_vo.h, mono_vo.h,
// dead_reckoning.h) know nothing of datasets or files.
//
//   OdometryRunOptions options;  options.method = OdometryMethod::kStereo;
//   OdometryReport report = RunOdometry(ReadDataset(dir), options);
//   WriteTumTrajectory(ws / "trajectory.tum", report.trajectory);  // world_from_rover, F0
//   WriteJsonFile(ws / "odometry.json", report.ToJson());
//
// Methods
// - stereo: StereoVisualOdometry (stereo_vo.h) on the dataset's stereo pair,
//   rectified with OpenCV when the rig is not already rectified. Each step's
//   motion (rectified left camera) is taken to the rover frame through the
//   camera's rover_from_camera at both frames (mast cameras included) and
//   composed onto the reference frame's pose. The motion prior for the
//   temporal search is the wheel + gyro dead reckoning when the dataset has
//   wheels, else the previous step (constant velocity).
// - mono: MonoVisualOdometry (mono_vo.h) on the dataset's left (or only)
//   camera, undistorted first when it has distortion; the surface model
//   lies on the flat ground below the camera (rover_from_camera at the
//   first frame, ground_height_m) or on a chessboard's plane
//   (ground_target). Motions compose through rover_from_camera as for stereo.
// - deadreckoning: wheel odometry + gyro heading (dead_reckoning.h).
//
// Fallback. A VO step that fails (too few inliers, black, duplicated or
// unreadable frame, ...) is replaced by the dead-reckoning motion over that
// frame interval, or, without wheels, by the previous motion (constant
// velocity); the frame's record has status kFallback, the fallback used and
// the reason, and summary.failed_steps counts them. A missing image file or
// an unusable calibration is bad input (traverse::Error), not a fallback.
//
// Devon Island match files (io/devon.h) have no images: RunDevonOdometry
// (devon_odometry.h) estimates each step from the precomputed matches.
#pragma once

#include <functional>
#include <string>

#include "traverse/io/dataset.h"
#include "traverse/odometry/mono_vo.h"
#include "traverse/odometry/odometry_report.h"
#include "traverse/odometry/stereo_vo.h"

namespace traverse {

class OptionsBinder;

struct OdometryRunOptions {
  OdometryMethod method = OdometryMethod::kStereo;  // stereo | mono | deadreckoning
  StereoVoOptions stereo;
  MonoVoOptions mono;
  // mono: the ground plane z = ground_height_m in the rover frame, or, when
  // ground_target names an image, the plane of a chessboard lying on the
  // ground in the camera's view at the first frame.
  double ground_height_m = 0.0;
  std::string ground_target;
  int target_cols = 9, target_rows = 6;
  double target_square_m = 0.03;
  // Use wheels + gyro as the temporal matching prior and fallback when present.
  bool dead_reckoning_prior = true;
  // Process at most this many frames (0: all).
  int max_frames = 0;

  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("OdometryRunOptions", field, ...)
};

// Called after each frame with (frames done, frames total).
using OdometryProgress = std::function<void(int, int)>;

// Throws Error for bad input (no stereo pair, zero baseline, missing images,
// no wheels for deadreckoning).
OdometryReport RunOdometry(const Dataset& dataset, const OdometryRunOptions& options,
                           const OdometryProgress& progress = {});

// Every check RunOdometry makes before its first frame, without doing any
// work: the options, the method's needs (a stereo rig, wheels), and the
// image files of the frames to process (CheckImageFiles). Throws Error.
// Commands call it before they create any output.
void CheckOdometryInput(const Dataset& dataset, const OdometryRunOptions& options);

// The frames RunOdometry processes: all, or the first options.max_frames.
int FramesToProcess(const Dataset& dataset, const OdometryRunOptions& options);

}  // namespace traverse
