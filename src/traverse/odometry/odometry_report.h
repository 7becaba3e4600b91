// What an odometry run returns: a typed report, one record per frame plus
// the settings and the summary, written as `odometry.json` at the edge by
// ToJson() (docs/odometry.md lists its keys; they are a documented
// interface). As in Ceres' Solver::Summary, the run ends with a status and a
// message, and every expected failure is a record, never an exception.
//
//   OdometryReport report = RunOdometry(dataset, options);      // vo_runner.h
//   if (report.summary.status != OdometryStatus::kAllStepsEstimated) log(report.summary.message);
//   for (const FrameRecord& f : report.frames)
//     if (f.status == FrameStatus::kFallback) log(f.index, f.reason, FallbackName(f.fallback));
//   WriteTumTrajectory(ws / "trajectory.tum", report.trajectory);
//   WriteJsonFile(ws / "odometry.json", report.ToJson());
//
// Frames: world_from_rover is the rover body (x forward, y left, z up) in F0,
// the rover at the first frame. The step covariance is that of the left
// perturbation (ρ, φ) of rover_ref_from_rover (geometry/covariance.h), in the
// reference frame's rover body.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "traverse/geometry/rigid3.h"
#include "traverse/geometry/trajectory.h"
#include "traverse/odometry/metrics.h"
#include "traverse/odometry/mono_vo.h"
#include "traverse/odometry/motion_estimation.h"
#include "traverse/odometry/stereo_vo.h"
#include "traverse/util/options.h"

namespace traverse {

enum class OdometryMethod { kStereo, kMono, kDeadReckoning };
// "stereo", "mono", "deadreckoning": the --method names.
std::string_view MethodName(OdometryMethod method);
// The same names, for binding --method (OptionsBinder::AddEnum).
inline const EnumNames<OdometryMethod> kOdometryMethodNames = {{"stereo", OdometryMethod::kStereo},
                                                               {"mono", OdometryMethod::kMono},
                                                               {"deadreckoning", OdometryMethod::kDeadReckoning}};

// How one frame's pose was obtained.
enum class FrameStatus {
  kOrigin,      // the first frame: the identity, F0
  kEstimated,   // the method measured the motion from its reference frame
  kFallback,    // the method's step failed; the pose was carried over the last interval (see fallback)
  kIntegrated,  // dead reckoning: integrated from wheels + gyro
};
std::string_view FrameStatusName(FrameStatus status);

// What carried a failed step.
enum class Fallback { kNone, kDeadReckoning, kConstantVelocity };
// "none", "deadreckoning", "constant-velocity" (the names odometry.json uses).
std::string_view FallbackName(Fallback fallback);

// How the whole run went.
enum class OdometryStatus {
  kAllStepsEstimated,  // every step measured by the method (or integrated, for dead reckoning)
  kSomeStepsFellBack,  // usable, with failed_steps flagged frames
  kNoStepEstimated,    // every step failed: the trajectory is the fallback's alone
};
std::string_view OdometryStatusName(OdometryStatus status);

// One frame of the run.
struct FrameRecord {
  int64_t index = 0;  // the dataset's frame index (Devon: the frame id)
  double t = 0.0;     // [s] since the dataset epoch (Devon: the frame's position in the sequence)
  Rigid3d world_from_rover;
  // The left (or only) camera's mounting at this frame, for camera-pose
  // exports (KITTI): camera_k in F0 = world_from_rover · rover_from_camera.
  Rigid3d rover_from_camera;
  FrameStatus status = FrameStatus::kOrigin;
  Fallback fallback = Fallback::kNone;
  std::string reason;  // why the step failed (kFallback), or why the first frame is not usable (kOrigin)
  // The measured step rover_ref_from_rover with its 6×6 covariance, when
  // status == kEstimated and the method gives one (stereo VO, Devon).
  int64_t reference_index = -1;  // position in `frames` of the reference frame (-1: none)
  std::optional<Matrix6d> step_covariance;
  double ms = 0.0;  // estimation time of the step (rectification included; image decoding excluded)

  // The method's own record of the step: exactly one for a camera method or
  // the Devon matches, none for dead reckoning and the Devon origin.
  std::optional<StereoVoStep> stereo;
  std::optional<MonoVoStep> mono;
  std::optional<StereoStepResult> matches;  // Devon: the step from the precomputed match file
};

struct StereoRunSettings {
  std::string features;         // detector name
  std::string stereo_matching;  // correlation | descriptor
  bool rectified_input = false;
  double focal_px = 0.0, baseline_m = 0.0;
  std::string prior;  // deadreckoning | constant-velocity
};

struct MonoRunSettings {
  std::string camera;
  std::string plane;  // "flat ground" | "chessboard"
  Eigen::Vector3d plane_normal = Eigen::Vector3d::Zero();
  double plane_distance_m = 0.0;
  std::vector<Eigen::Vector3d> model_vertices_m;
  std::string prior;
};

struct DevonRunSettings {
  double focal_px = 0.0, baseline_m = 0.0;
  // The levelling of the left camera that defines the rover frame (the match
  // files carry no mounting): see DevonRoverFromCamera (devon_odometry.h).
  double camera_pitch_deg = 0.0;
};

struct OdometrySettings {
  OdometryMethod method = OdometryMethod::kStereo;
  std::string dataset;  // the dataset folder
  int frames = 0;       // frames processed
  std::optional<StereoRunSettings> stereo;
  std::optional<MonoRunSettings> mono;
  std::optional<bool> gyro;  // dead reckoning: whether the heading came from the gyro
  std::optional<DevonRunSettings> devon;
  // Every command-line option's value (OptionsBinder::Settings()), set by the command.
  nlohmann::json options;
};

struct FallbackCounts {
  int dead_reckoning = 0;
  int constant_velocity = 0;
};

struct MonoRunSummary {
  int reseeds = 0;               // re-seedings after the first frame
  double mean_points = 0.0;      // observation points per estimated step
  double mean_iterations = 0.0;  // Gauss–Newton iterations per estimated step
};

struct OdometrySummary {
  OdometryStatus status = OdometryStatus::kAllStepsEstimated;
  std::string message;  // one line for a person
  int frames = 0;
  int failed_steps = 0;
  double distance_m = 0.0;  // path length of the estimate
  double mean_ms_per_frame = 0.0;
  std::optional<FallbackCounts> fallbacks;  // camera methods
  std::optional<MonoRunSummary> mono;
  // Errors against the dataset's ground truth, when it has one (≥ 2 frames).
  std::optional<EvalResult> eval;
  // Devon: where the rover ended and how far it turned.
  std::optional<Eigen::Vector3d> final_position_m;
  std::optional<double> heading_change_deg;
};

struct OdometryReport {
  OdometrySettings settings;
  std::vector<FrameRecord> frames;
  OdometrySummary summary;
  Trajectory trajectory;  // world_from_rover of every frame, as in `frames`

  // The content of odometry.json.
  nlohmann::json ToJson() const;
};

// Fills summary.frames, failed_steps, distance_m, mean_ms_per_frame, status
// and message from the records; `total_ms` is the estimation time of the run.
void Summarise(double total_ms, OdometryReport* report);

// The left camera's poses relative to its first pose (camera_0_from_camera_k,
// KITTI's convention: x right, y down, z forward), one per frame.
std::vector<Rigid3d> CameraPoses(const OdometryReport& report);

}  // namespace traverse
