#include "traverse/odometry/devon_odometry.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include <Eigen/Geometry>
#include <spdlog/spdlog.h>

#include "traverse/geometry/se3.h"
#include "traverse/util/stopwatch.h"

namespace traverse {
namespace {

double Degrees(double rad) { return rad * 180.0 / std::numbers::pi; }

}  // namespace

void SplitMatchQuads(const std::vector<MatchQuad>& matches, std::vector<StereoObservation>* frame1,
                     std::vector<StereoObservation>* frame2) {
  frame1->resize(matches.size());
  frame2->resize(matches.size());
  for (size_t i = 0; i < matches.size(); ++i) {
    const MatchQuad& m = matches[i];
    (*frame1)[i] = {m.u_left1, m.v_left1, m.u_right1, m.v_right1};
    (*frame2)[i] = {m.u_left2, m.v_left2, m.u_right2, m.v_right2};
  }
}

Rigid3d DevonRoverFromCamera(double pitch_rad) {
  const Eigen::Matrix3d level = Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return Rigid3d(Eigen::Matrix3d(level * RoverFromForwardCameraRotation()), Eigen::Vector3d::Zero());
}

OdometryReport RunDevonOdometry(const DevonSequence& seq, const StereoStepOptions& options) {
  options.Check();
  const DevonCalibration& c = seq.calibration;
  const RectifiedGeometry geometry{c.focal_px, c.focal_px, c.cu_px, c.cv_px, c.baseline_m};
  OdometryReport report;
  report.settings.method = OdometryMethod::kStereo;
  report.settings.dataset = seq.root.string();
  report.settings.frames = static_cast<int>(seq.steps.size()) + 1;
  DevonRunSettings devon{.focal_px = c.focal_px, .baseline_m = c.baseline_m};

  std::vector<Rigid3d> cam0_from_cam{Rigid3d()};
  FrameRecord origin;
  origin.index = seq.frames.front().id;
  report.frames.push_back(origin);
  double total_ms = 0.0;
  std::vector<double> pitch;  // of each step's direction of travel below the optical axis
  std::vector<StereoObservation> frame1, frame2;
  for (size_t k = 0; k < seq.steps.size(); ++k) {
    const StepMatches& s = seq.steps[k];
    const Stopwatch::TimePoint t0 = Stopwatch::Now();
    SplitMatchQuads(s.matches, &frame1, &frame2);
    StereoStepResult r = EstimateStereoStep(geometry, frame1, frame2, options);
    FrameRecord f;
    f.ms = MsSince(t0);
    total_ms += f.ms;
    f.index = s.to_id;
    f.t = static_cast<double>(k + 1);
    f.reference_index = static_cast<int64_t>(k);
    Rigid3d motion;
    if (r.motion.success) {
      motion = r.motion.cam1_from_cam2;
      const Eigen::Vector3d& t = motion.translation;
      if (t.norm() > 0.02) pitch.push_back(std::atan2(-t.y(), t.z()));
      f.status = FrameStatus::kEstimated;
    } else {
      motion = cam0_from_cam.size() >= 2 ? cam0_from_cam[cam0_from_cam.size() - 2].Inverse() * cam0_from_cam.back()
                                         : Rigid3d();
      f.status = FrameStatus::kFallback;
      f.fallback = Fallback::kConstantVelocity;
      f.reason = r.motion.failure_reason;
      spdlog::warn("{}: VO step failed ({}); constant-velocity fallback", s.file.string(), r.motion.failure_reason);
    }
    cam0_from_cam.push_back(cam0_from_cam.back() * motion);
    f.matches = std::move(r);
    report.frames.push_back(std::move(f));
  }
  double tilt = 0.0;
  if (!pitch.empty()) {
    std::nth_element(pitch.begin(), pitch.begin() + static_cast<long>(pitch.size() / 2), pitch.end());
    tilt = pitch[pitch.size() / 2];
  }
  const Rigid3d rover_from_cam = DevonRoverFromCamera(tilt);
  const Matrix6d ad = Adjoint(rover_from_cam);
  for (size_t k = 0; k < cam0_from_cam.size(); ++k) {
    FrameRecord& f = report.frames[k];
    f.world_from_rover = rover_from_cam * cam0_from_cam[k] * rover_from_cam.Inverse();
    f.rover_from_camera = rover_from_cam;
    if (f.status == FrameStatus::kEstimated) f.step_covariance = ad * f.matches->motion.covariance * ad.transpose();
    report.trajectory.Add(static_cast<double>(k), f.world_from_rover);
  }
  devon.camera_pitch_deg = Degrees(tilt);
  report.settings.devon = devon;
  Summarise(total_ms, &report);
  const Rigid3d& end = report.trajectory.back().pose;
  report.summary.final_position_m = end.translation;
  const Eigen::Vector3d forward = end.rotation * Eigen::Vector3d::UnitX();
  report.summary.heading_change_deg = Degrees(std::atan2(forward.y(), forward.x()));
  return report;
}

}  // namespace traverse
