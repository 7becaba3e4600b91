#include "traverse/odometry/odometry_report.h"

#include <algorithm>

#include <fmt/format.h>

#include "traverse/io/json_file.h"
#include "traverse/util/check.h"

namespace traverse {
namespace {

nlohmann::json VectorJson(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::json FrameJson(const FrameRecord& f) {
  nlohmann::json j = {{"index", f.index}, {"t", f.t}};
  if (f.stereo) j["vo"] = f.stereo->ToJson();
  if (f.mono) j["vo"] = f.mono->ToJson();
  if (f.matches) {
    const StereoStepResult& r = *f.matches;
    j["matches"] = r.num_matches;
    j["triangulated"] = r.num_triangulated;
    j["step"] = StereoStepSummary(r);
    if (r.motion.success) {
      j["inlier_ratio"] = r.num_triangulated > 0 ? static_cast<double>(r.motion.inliers) / r.num_triangulated : 0.0;
    }
  }
  if (f.status == FrameStatus::kFallback) {
    j["fallback"] = FallbackName(f.fallback);
    j["reason"] = f.reason;
  } else if (!f.reason.empty()) {
    // The first frame, not usable as the reference: flagged, its pose the
    // origin by definition (no fallback needed).
    j["fallback"] = FallbackName(Fallback::kNone);
    j["reason"] = f.reason;
  }
  j["pose"] = PoseToJson(f.world_from_rover);
  return j;
}

nlohmann::json SettingsJson(const OdometrySettings& s) {
  nlohmann::json j = {{"method", MethodName(s.method)}, {"dataset", s.dataset}, {"frames", s.frames}};
  if (s.stereo) {
    j["stereo"] = {{"features", s.stereo->features},
                   {"stereo_matching", s.stereo->stereo_matching},
                   {"rectified_input", s.stereo->rectified_input},
                   {"focal_px", s.stereo->focal_px},
                   {"baseline_m", s.stereo->baseline_m},
                   {"prior", s.stereo->prior}};
  }
  if (s.mono) {
    nlohmann::json vertices = nlohmann::json::array();
    for (const Eigen::Vector3d& v : s.mono->model_vertices_m) vertices.push_back(VectorJson(v));
    j["mono"] = {{"camera", s.mono->camera},
                 {"plane", s.mono->plane},
                 {"plane_normal", VectorJson(s.mono->plane_normal)},
                 {"plane_distance_m", s.mono->plane_distance_m},
                 {"model_vertices_m", vertices},
                 {"prior", s.mono->prior}};
  }
  if (s.gyro) j["gyro"] = *s.gyro;
  if (s.devon) {
    j["input"] = "precomputed matches";
    j["focal_px"] = s.devon->focal_px;
    j["baseline_m"] = s.devon->baseline_m;
    j["camera_pitch_deg"] = s.devon->camera_pitch_deg;
  }
  if (!s.options.is_null()) j["options"] = s.options;
  return j;
}

nlohmann::json SummaryJson(const OdometrySettings& settings, const OdometrySummary& s) {
  nlohmann::json j = {{"method", MethodName(settings.method)},
                      {"status", OdometryStatusName(s.status)},
                      {"message", s.message},
                      {"frames", s.frames},
                      {"failed_steps", s.failed_steps},
                      {"distance_m", s.distance_m},
                      {"mean_ms_per_frame", s.mean_ms_per_frame}};
  if (s.eval) {
    j["final_error_pct"] = s.eval->final_error_pct;
    j["ate_rmse_m"] = s.eval->ate_rmse_m;
  }
  if (s.fallbacks) {
    j["fallbacks"] = {{"deadreckoning", s.fallbacks->dead_reckoning},
                      {"constant_velocity", s.fallbacks->constant_velocity}};
  }
  if (s.mono) {
    j["reseeds"] = s.mono->reseeds;
    j["mean_points"] = s.mono->mean_points;
    j["mean_iterations"] = s.mono->mean_iterations;
  }
  if (s.final_position_m) j["final_position_m"] = VectorJson(*s.final_position_m);
  if (s.heading_change_deg) j["heading_change_deg"] = *s.heading_change_deg;
  return j;
}

}  // namespace

std::string_view MethodName(OdometryMethod method) {
  switch (method) {
    case OdometryMethod::kStereo:
      return "stereo";
    case OdometryMethod::kMono:
      return "mono";
    case OdometryMethod::kDeadReckoning:
      return "deadreckoning";
  }
  TRV_CHECK(false) << "unknown odometry method";
  return {};
}

std::string_view FrameStatusName(FrameStatus status) {
  switch (status) {
    case FrameStatus::kOrigin:
      return "origin";
    case FrameStatus::kEstimated:
      return "estimated";
    case FrameStatus::kFallback:
      return "fallback";
    case FrameStatus::kIntegrated:
      return "integrated";
  }
  TRV_CHECK(false) << "unknown frame status";
  return {};
}

std::string_view FallbackName(Fallback fallback) {
  switch (fallback) {
    case Fallback::kNone:
      return "none";
    case Fallback::kDeadReckoning:
      return "deadreckoning";
    case Fallback::kConstantVelocity:
      return "constant-velocity";
  }
  TRV_CHECK(false) << "unknown fallback";
  return {};
}

std::string_view OdometryStatusName(OdometryStatus status) {
  switch (status) {
    case OdometryStatus::kAllStepsEstimated:
      return "all_steps_estimated";
    case OdometryStatus::kSomeStepsFellBack:
      return "some_steps_fell_back";
    case OdometryStatus::kNoStepEstimated:
      return "no_step_estimated";
  }
  TRV_CHECK(false) << "unknown odometry status";
  return {};
}

void Summarise(double total_ms, OdometryReport* report) {
  OdometrySummary& s = report->summary;
  s.frames = static_cast<int>(report->frames.size());
  s.failed_steps = 0;
  for (const FrameRecord& f : report->frames) s.failed_steps += f.status == FrameStatus::kFallback ? 1 : 0;
  s.distance_m = report->trajectory.PathLength();
  s.mean_ms_per_frame = s.frames > 0 ? total_ms / s.frames : 0.0;
  const int steps = std::max(s.frames - 1, 0);
  if (s.failed_steps == 0) {
    s.status = OdometryStatus::kAllStepsEstimated;
    s.message = fmt::format("{} frames, every one of {} steps {}", s.frames, steps,
                            report->settings.method == OdometryMethod::kDeadReckoning ? "integrated" : "estimated");
  } else if (s.failed_steps == steps) {
    s.status = OdometryStatus::kNoStepEstimated;
    s.message = fmt::format("{} frames, every one of {} steps failed: the trajectory is the fallback's alone", s.frames,
                            steps);
  } else {
    s.status = OdometryStatus::kSomeStepsFellBack;
    s.message = fmt::format("{} frames, {} of {} steps failed and fell back (flagged in frames[])", s.frames,
                            s.failed_steps, steps);
  }
}

nlohmann::json OdometryReport::ToJson() const {
  nlohmann::json frames_json = nlohmann::json::array();
  for (const FrameRecord& f : frames) frames_json.push_back(FrameJson(f));
  nlohmann::json j = {{"settings", SettingsJson(settings)},
                      {"frames", std::move(frames_json)},
                      {"summary", SummaryJson(settings, summary)}};
  if (summary.eval) j["eval"] = summary.eval->ToJson();
  return j;
}

std::vector<Rigid3d> CameraPoses(const OdometryReport& report) {
  std::vector<Rigid3d> cams;
  if (report.frames.empty()) return cams;
  const FrameRecord& first = report.frames.front();
  const Rigid3d cam0_from_world = (first.world_from_rover * first.rover_from_camera).Inverse();
  cams.reserve(report.frames.size());
  for (const FrameRecord& f : report.frames) cams.push_back(cam0_from_world * f.world_from_rover * f.rover_from_camera);
  return cams;
}

}  // namespace traverse
