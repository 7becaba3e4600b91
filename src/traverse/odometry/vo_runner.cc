#include "traverse/odometry/vo_runner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "traverse/camera/stereo_rig.h"
#include "traverse/geometry/se3.h"
#include "traverse/io/json_file.h"
#include "traverse/odometry/dead_reckoning.h"
#include "traverse/odometry/metrics.h"
#include "traverse/odometry/mono_vo.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// The stereo pair as VO sees it: rectified geometry, and how to get there.
struct RectifiedPair {
  RectifiedGeometry geometry;
  std::optional<RectifiedStereo> rectification;  // nullopt: the images are already rectified
  Eigen::Matrix3d rect_from_left = Eigen::Matrix3d::Identity();
};

bool AlreadyRectified(const PinholeCamera& l, const PinholeCamera& r, const Rigid3d& right_from_left) {
  const Eigen::Vector3d t = right_from_left.translation;
  return !l.HasDistortion() && !r.HasDistortion() && l.width() == r.width() && l.height() == r.height() &&
         std::abs(l.fx() - r.fx()) < 1e-9 && std::abs(l.fy() - r.fy()) < 1e-9 && std::abs(l.cx() - r.cx()) < 1e-9 &&
         std::abs(l.cy() - r.cy()) < 1e-9 && RotationAngle(right_from_left.rotation) < 1e-9 &&
         std::abs(t.y()) < 1e-9 * t.norm() && std::abs(t.z()) < 1e-9 * t.norm() && t.x() < 0.0;
}

RectifiedPair MakeRectifiedPair(const Dataset& ds) {
  const std::string manifest = (ds.root / "dataset.json").string();
  if (!ds.stereo) throw Error(manifest, "stereo", "a stereo pair (left and right camera) for --method stereo");
  const DatasetCamera& left = ds.Camera(ds.stereo->left);
  const DatasetCamera& right = ds.Camera(ds.stereo->right);
  if (left.on_mast != right.on_mast) {
    throw Error(manifest, "cameras", "both stereo cameras on the mast or both on the body");
  }
  const Rigid3d right_from_left = ds.RightFromLeft();
  const double baseline = right_from_left.translation.norm();
  if (!(baseline > 1e-6) || !std::isfinite(baseline)) {
    throw Error(manifest, "cameras." + right.name + ".rover_from_camera",
                fmt::format("a stereo baseline > 0 between '{}' and '{}', got {} m", left.name, right.name, baseline));
  }
  RectifiedPair pair;
  if (AlreadyRectified(left.intrinsics, right.intrinsics, right_from_left)) {
    const PinholeCamera& c = left.intrinsics;
    pair.geometry = {c.fx(), c.fy(), c.cx(), c.cy(), baseline};
    return pair;
  }
  const StereoRig rig{left.intrinsics, right.intrinsics, right_from_left};
  pair.rectification = rig.Rectify(manifest);
  pair.geometry = RectifiedGeometry::FromRectifiedStereo(*pair.rectification);
  pair.rect_from_left = pair.rectification->rect_from_left;
  return pair;
}

cv::Mat ReadGrey(const std::filesystem::path& path) {
  cv::Mat img = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (img.empty()) return img;
  if (img.channels() == 3) cv::cvtColor(img, img, cv::COLOR_BGR2GRAY);
  if (img.channels() == 4) cv::cvtColor(img, img, cv::COLOR_BGRA2GRAY);
  if (img.depth() == CV_16U) img.convertTo(img, CV_8U, 1.0 / 257.0);
  if (img.type() != CV_8UC1) return {};
  return img;
}

// Every image a frame names must exist: a missing file is bad input, while
// an undecodable one mid-sequence is a flagged fallback.
void CheckImagesExist(const Dataset& ds, int frames, bool stereo) {
  for (int k = 0; k < frames; ++k) {
    const Frame& f = ds.frames[static_cast<size_t>(k)];
    for (const std::string* name : {&f.left, &f.right}) {
      if (name == &f.right && !stereo) continue;
      if (name->empty()) {
        throw Error((ds.root / "frames.csv").string(), fmt::format("frame {} {}", f.index, name == &f.left ? "left" : "right"),
                    "an image path");
      }
      if (!std::filesystem::exists(ds.ImagePath(*name))) {
        throw Error(ds.ImagePath(*name).string(), fmt::format("frame {}", f.index), "an existing image file");
      }
    }
  }
}

void Summarise(OdometryRun* run, const Dataset* ds, const std::string& method, double total_ms) {
  run->frames = static_cast<int>(run->trajectory.size());
  run->distance_m = run->trajectory.PathLength();
  run->mean_ms_per_frame = run->frames > 0 ? total_ms / run->frames : 0.0;
  nlohmann::json& s = run->report["summary"];
  s = {{"method", method},
       {"frames", run->frames},
       {"failed_steps", run->failed_steps},
       {"distance_m", run->distance_m},
       {"mean_ms_per_frame", run->mean_ms_per_frame}};
  if (ds != nullptr && ds->groundtruth && run->frames >= 2) {
    EvalOptions eval;
    const EvalResult r = Evaluate(*ds->groundtruth, run->trajectory, eval, "groundtruth", "trajectory.tum");
    run->report["eval"] = r.ToJson();
    s["final_error_pct"] = r.final_error_pct;
    s["ate_rmse_m"] = r.ate_rmse_m;
  }
}

// One camera method's result at one frame, in its camera's frame.
struct CameraStep {
  bool ok = false;
  int64_t reference_id = -1;
  Rigid3d motion;      // ref_from_cur of the method's camera
  std::string reason;  // when !ok
  nlohmann::json json;
  double ms = 0.0;     // estimation time (image decoding excluded)
};

// What the frame loop needs of a camera method (stereo or mono VO).
struct CameraMethod {
  std::function<Rigid3d(const Frame&)> rover_from_camera;
  std::function<int64_t()> reference_id;  // before the next step; -1: none
  std::function<CameraStep(int, const Frame&, const std::optional<Rigid3d>&)> step;  // prior: ref_from_cur
  // Without dead reckoning, pass the last step's motion as the prior; off
  // for a method that extrapolates (and, once lost, searches) on its own.
  bool constant_velocity_prior = true;
};

// The frame loop shared by the camera methods: motion priors from dead
// reckoning (or constant velocity), composition of each step through
// rover_from_camera onto its reference frame's pose, flagged fallbacks.
void RunCameraOdometry(const Dataset& ds, int n, const std::optional<DeadReckoning>& dr, bool use_dr,
                       const CameraMethod& method, const OdometryProgress& progress, OdometryRun* run) {
  nlohmann::json frames = nlohmann::json::array();
  std::vector<Rigid3d> world_from_rover(static_cast<size_t>(n));
  std::optional<Rigid3d> last_rover_motion;  // rover_{k-1}_from_rover_k of the last step
  double total_ms = 0.0;
  int fallbacks_dr = 0, fallbacks_cv = 0;
  for (int k = 0; k < n; ++k) {
    const Frame& f = ds.frames[static_cast<size_t>(k)];
    // The prior, ref_from_cur of the camera: dead reckoning over the
    // interval, else the last step's motion once per frame of the gap.
    const int64_t ref = method.reference_id();
    std::optional<Rigid3d> rover_ref_from_cur;
    if (ref >= 0) {
      const Frame& fr = ds.frames[static_cast<size_t>(ref)];
      if (use_dr) rover_ref_from_cur = dr->RelativeMotion(fr.t, f.t);
      if (!rover_ref_from_cur && last_rover_motion && method.constant_velocity_prior) {
        Rigid3d m;
        for (int64_t i = ref; i < k; ++i) m = m * *last_rover_motion;
        rover_ref_from_cur = m;
      }
    }
    std::optional<Rigid3d> prior;
    if (rover_ref_from_cur) {
      prior = method.rover_from_camera(ds.frames[static_cast<size_t>(ref)]).Inverse() * *rover_ref_from_cur *
              method.rover_from_camera(f);
    }
    const CameraStep step = method.step(k, f, prior);
    total_ms += step.ms;

    nlohmann::json jf = {{"index", f.index}, {"t", f.t}, {"vo", step.json}};
    if (k == 0) {
      world_from_rover[0] = Rigid3d();
    } else if (step.ok) {
      world_from_rover[static_cast<size_t>(k)] = world_from_rover[static_cast<size_t>(step.reference_id)] *
                                                 method.rover_from_camera(ds.frames[static_cast<size_t>(step.reference_id)]) *
                                                 step.motion * method.rover_from_camera(f).Inverse();
    } else {
      // Fallback over the last frame interval.
      const Frame& prev = ds.frames[static_cast<size_t>(k - 1)];
      std::optional<Rigid3d> m;
      std::string how;
      if (dr) m = dr->RelativeMotion(prev.t, f.t);
      if (m) {
        how = "deadreckoning";
        ++fallbacks_dr;
      } else {
        m = last_rover_motion.value_or(Rigid3d());
        how = "constant-velocity";
        ++fallbacks_cv;
      }
      world_from_rover[static_cast<size_t>(k)] = world_from_rover[static_cast<size_t>(k - 1)] * *m;
      jf["fallback"] = how;
      const std::string reason = step.reason.empty() ? "no usable reference frame yet" : step.reason;
      jf["reason"] = reason;
      ++run->failed_steps;
      spdlog::warn("frame {} (t = {:.3f} s): VO step failed ({}); {} fallback", f.index, f.t, reason, how);
    }
    if (k > 0) {
      last_rover_motion = world_from_rover[static_cast<size_t>(k - 1)].Inverse() * world_from_rover[static_cast<size_t>(k)];
    }
    jf["pose"] = PoseToJson(world_from_rover[static_cast<size_t>(k)]);
    frames.push_back(std::move(jf));
    run->trajectory.Add(f.t, world_from_rover[static_cast<size_t>(k)]);
    if (progress) progress(k + 1, n);
  }
  run->report["frames"] = std::move(frames);
  Summarise(run, &ds, run->report["settings"]["method"].get<std::string>(), total_ms);
  run->report["summary"]["fallbacks"] = {{"deadreckoning", fallbacks_dr}, {"constant_velocity", fallbacks_cv}};
}

OdometryRun RunMono(const Dataset& ds, int n, const OdometryRunOptions& options, const std::optional<DeadReckoning>& dr,
                    const OdometryProgress& progress, OdometryRun run) {
  const std::string manifest = (ds.root / "dataset.json").string();
  const DatasetCamera& camera = ds.LeftCamera();
  CheckImagesExist(ds, n, false);
  // Undistort once per frame when the camera has distortion; the estimator
  // sees an ideal pinhole with the same K.
  const PinholeCamera& raw = camera.intrinsics;
  const PinholeCamera ideal(raw.fx(), raw.fy(), raw.cx(), raw.cy(), raw.width(), raw.height());
  cv::Mat map1, map2;
  if (raw.HasDistortion()) {
    cv::initUndistortRectifyMap(raw.CvCameraMatrix(), raw.CvDistCoeffs(), cv::Mat(), ideal.CvCameraMatrix(),
                                cv::Size(raw.width(), raw.height()), CV_16SC2, map1, map2);
  }
  auto read = [&](const std::string& path) {
    cv::Mat img = ReadGrey(path);
    if (!img.empty() && !map1.empty()) {
      cv::Mat u;
      cv::remap(img, u, map1, map2, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      img = u;
    }
    return img;
  };
  const Rigid3d rover_from_cam0 = ds.RoverFromCamera(camera, ds.frames[0]);
  CameraPlane plane;
  std::string plane_source;
  if (!options.ground_target.empty()) {
    // Checked here: OpenCV would also print a warning of its own for a missing file.
    if (!std::filesystem::is_regular_file(options.ground_target)) {
      throw Error(options.ground_target, "--ground-target", "an existing image file of the chessboard on the ground");
    }
    const cv::Mat target = read(options.ground_target);
    plane = PlaneFromChessboard(target, ideal, options.target_cols, options.target_rows, options.target_square_m,
                                options.ground_target);
    plane_source = "chessboard";
  } else {
    plane = PlaneFromRover(rover_from_cam0, options.ground_height_m, manifest + ": cameras." + camera.name);
    plane_source = "flat ground";
  }
  const GroundPatch patch = MakeGroundPatch(plane, ideal, options.mono.patch);
  MonoVoOptions mono = options.mono;
  mono.min_image_stddev = options.stereo.min_image_stddev;  // the one --min-image-stddev
  MonoVisualOdometry vo(ideal, patch, mono);
  vo.set_rover_from_camera(rover_from_cam0);
  const bool use_dr = dr.has_value() && options.dead_reckoning_prior;
  spdlog::info("mono odometry on '{}': {} frames, camera '{}', plane {:.3f} m from the camera ({}), model {:.2f} x {:.2f} m",
               ds.name, n, camera.name, plane.distance, plane_source, options.mono.patch.width_m,
               options.mono.patch.depth_m);
  nlohmann::json vertices = nlohmann::json::array();
  for (const Eigen::Vector3d& v : patch.vertices) vertices.push_back({v.x(), v.y(), v.z()});
  run.report["settings"]["mono"] = {{"camera", camera.name},
                                    {"plane", plane_source},
                                    {"plane_normal", {plane.normal.x(), plane.normal.y(), plane.normal.z()}},
                                    {"plane_distance_m", plane.distance},
                                    {"model_vertices_m", vertices},
                                    {"prior", use_dr ? "deadreckoning" : "constant-velocity"}};
  CameraMethod method;
  method.rover_from_camera = [&](const Frame& f) { return ds.RoverFromCamera(camera, f); };
  method.reference_id = [&] { return vo.reference_id(); };
  method.constant_velocity_prior = false;
  int reseeds = 0;
  std::vector<double> points, iterations;
  method.step = [&](int k, const Frame& f, const std::optional<Rigid3d>& prior) {
    const cv::Mat img = read(ds.ImagePath(f.left).string());
    const auto t0 = Clock::now();
    const MonoVoStep s = vo.Process(k, img, prior);
    if (s.reseeded && !s.first) ++reseeds;
    if (s.ok) {
      points.push_back(s.points);
      iterations.push_back(s.iterations);
    }
    return CameraStep{s.ok, s.reference_id, s.motion, s.reason, s.ToJson(), MsSince(t0)};
  };
  RunCameraOdometry(ds, n, dr, use_dr, method, progress, &run);
  auto mean = [](const std::vector<double>& v) {
    double m = 0;
    for (double x : v) m += x;
    return v.empty() ? 0.0 : m / static_cast<double>(v.size());
  };
  run.report["summary"]["reseeds"] = reseeds;
  run.report["summary"]["mean_points"] = mean(points);
  run.report["summary"]["mean_iterations"] = mean(iterations);
  return run;
}

}  // namespace

void OdometryRunOptions::Bind(OptionsBinder& b) {
  b.Add("method", &method, "odometry method: stereo, mono, deadreckoning");
  stereo.Bind(b);
  mono.Bind(b);
  b.Add("ground-height", &ground_height_m, "mono: height of the flat ground in the rover frame [m]");
  b.Add("ground-target", &ground_target,
        "mono: image of a chessboard lying on the ground, seen by the camera at the first frame: the plane's pose");
  b.Add("target-cols", &target_cols, "mono: inner corners of the ground chessboard per row");
  b.Add("target-rows", &target_rows, "mono: inner corners of the ground chessboard per column");
  b.Add("target-square", &target_square_m, "mono: ground chessboard square size [m]");
  b.Add("dead-reckoning-prior", &dead_reckoning_prior,
        "stereo: use wheels + gyro as the matching prior and the fallback when the dataset has them");
  b.Add("max-frames", &max_frames, "process at most this many frames (0: all)");
}

void OdometryRunOptions::Check() const {
  if (method != "stereo" && method != "mono" && method != "deadreckoning") {
    throw Error("--method", "", fmt::format("stereo, mono or deadreckoning, got '{}'", method));
  }
  if (method == "mono") mono.Check();
  if (!std::isfinite(ground_height_m)) throw Error("--ground-height", "", "a finite height [m]");
  if (max_frames < 0) throw Error("--max-frames", "", fmt::format("a count >= 0, got {}", max_frames));
  if (method == "stereo") stereo.Check();
}

OdometryRun RunOdometry(const Dataset& ds, const OdometryRunOptions& options, const OdometryProgress& progress) {
  options.Check();
  const std::string manifest = (ds.root / "dataset.json").string();
  const int n = options.max_frames > 0 ? std::min<int>(options.max_frames, static_cast<int>(ds.frames.size()))
                                       : static_cast<int>(ds.frames.size());
  if (n < 1) throw Error(manifest, "frames", "at least one frame");
  OdometryRun run;
  run.report["settings"] = {{"method", options.method}, {"dataset", ds.root.string()}, {"frames", n}};
  std::optional<DeadReckoning> dr;
  if (ds.wheels && ds.wheel_samples.size() >= 2) dr.emplace(ds);

  if (options.method == "deadreckoning") {
    if (!dr) throw Error(manifest, "wheels", "wheel odometry (wheels.csv) for --method deadreckoning");
    const auto t0 = Clock::now();
    std::vector<double> times;
    for (int k = 0; k < n; ++k) times.push_back(ds.frames[static_cast<size_t>(k)].t);
    run.trajectory = dr->Integrate(times);
    run.report["settings"]["gyro"] = dr->uses_gyro();
    nlohmann::json frames = nlohmann::json::array();
    for (int k = 0; k < n; ++k) {
      const Frame& f = ds.frames[static_cast<size_t>(k)];
      frames.push_back({{"index", f.index}, {"t", f.t}, {"pose", PoseToJson(run.trajectory[static_cast<size_t>(k)].pose)}});
    }
    run.report["frames"] = std::move(frames);
    Summarise(&run, &ds, options.method, MsSince(t0));
    return run;
  }

  if (options.method == "mono") return RunMono(ds, n, options, dr, progress, std::move(run));

  const RectifiedPair pair = MakeRectifiedPair(ds);
  CheckImagesExist(ds, n, true);
  spdlog::info("stereo odometry on '{}': {} frames, {} features, f = {:.1f} px, b = {:.3f} m", ds.name, n,
               options.stereo.detector, pair.geometry.fx_px, pair.geometry.baseline_m);
  const DatasetCamera& left_camera = ds.Camera(ds.stereo->left);
  const bool use_dr = dr.has_value() && options.dead_reckoning_prior;
  StereoVisualOdometry vo(pair.geometry, options.stereo);
  const Rigid3d left_from_rect(Eigen::Matrix3d(pair.rect_from_left.transpose()), Eigen::Vector3d::Zero());

  run.report["settings"]["stereo"] = {
      {"features", options.stereo.detector},
      {"stereo_matching", options.stereo.stereo_matching},
      {"rectified_input", !pair.rectification.has_value()},
      {"focal_px", pair.geometry.fx_px},
      {"baseline_m", pair.geometry.baseline_m},
      {"prior", use_dr ? "deadreckoning" : "constant-velocity"}};
  CameraMethod method;
  method.rover_from_camera = [&](const Frame& f) { return ds.RoverFromCamera(left_camera, f) * left_from_rect; };
  method.reference_id = [&] { return vo.reference_id(); };
  method.step = [&](int k, const Frame& f, const std::optional<Rigid3d>& prior) {
    cv::Mat left = ReadGrey(ds.ImagePath(f.left));
    cv::Mat right = ReadGrey(ds.ImagePath(f.right));
    const auto t0 = Clock::now();
    if (pair.rectification && !left.empty() && !right.empty()) {
      cv::Mat l, r;
      pair.rectification->RectifyImages(left, right, &l, &r);
      left = l;
      right = r;
    }
    const StereoVoStep s = vo.Process(k, left, right, prior);
    CameraStep out{s.ok, s.reference_id, s.motion, s.reason, s.ToJson(), MsSince(t0)};
    return out;
  };
  RunCameraOdometry(ds, n, dr, use_dr, method, progress, &run);
  return run;
}

// Match quads (uL1, vL1, uR1, vR1, uL2, vL2, uR2, vR2) as the two frames' stereo observations.
static StereoStepResult EstimateDevonStep(const RectifiedGeometry& geometry, const std::vector<MatchQuad>& matches,
                                          const StereoStepOptions& options) {
  std::vector<StereoObservation> frame1, frame2;
  for (const MatchQuad& m : matches) {
    frame1.push_back({m.u_left1, m.v_left1, m.u_right1, m.v_right1});
    frame2.push_back({m.u_left2, m.v_left2, m.u_right2, m.v_right2});
  }
  return EstimateStereoStep(geometry, frame1, frame2, options);
}

OdometryRun RunDevonOdometry(const DevonSequence& seq, const StereoStepOptions& options) {
  options.Check();
  const DevonCalibration& c = seq.calibration;
  const RectifiedGeometry geometry{c.focal_px, c.focal_px, c.cu_px, c.cv_px, c.baseline_m};
  OdometryRun run;
  run.report["settings"] = {{"method", "stereo"},
                            {"dataset", seq.root.string()},
                            {"input", "precomputed matches"},
                            {"focal_px", c.focal_px},
                            {"baseline_m", c.baseline_m}};
  std::vector<Rigid3d> cam0_from_cam{Rigid3d()};
  std::vector<nlohmann::json> frames;
  frames.push_back({{"index", seq.frames.front().id}, {"t", 0.0}});
  double total_ms = 0.0;
  std::vector<double> pitch;  // of each step's direction of travel below the optical axis
  for (size_t k = 0; k < seq.steps.size(); ++k) {
    const StepMatches& s = seq.steps[k];
    const auto t0 = Clock::now();
    const StereoStepResult r = EstimateDevonStep(geometry, s.matches, options);
    total_ms += MsSince(t0);
    nlohmann::json jf = {{"index", s.to_id}, {"t", static_cast<double>(k + 1)}, {"matches", r.num_matches},
                         {"triangulated", r.num_triangulated}, {"step", StereoStepSummary(r)}};
    Rigid3d motion;
    if (r.motion.success) {
      motion = r.motion.cam1_from_cam2;
      const Eigen::Vector3d& t = motion.translation;
      if (t.norm() > 0.02) pitch.push_back(std::atan2(-t.y(), t.z()));
      jf["inlier_ratio"] = r.num_triangulated > 0 ? static_cast<double>(r.motion.inliers) / r.num_triangulated : 0.0;
    } else {
      // No wheels in these files: constant velocity.
      motion = cam0_from_cam.size() >= 2 ? cam0_from_cam[cam0_from_cam.size() - 2].Inverse() * cam0_from_cam.back()
                                         : Rigid3d();
      jf["fallback"] = "constant-velocity";
      jf["reason"] = r.motion.failure_reason;
      ++run.failed_steps;
      spdlog::warn("{}: VO step failed ({}); constant-velocity fallback", s.file.string(), r.motion.failure_reason);
    }
    cam0_from_cam.push_back(cam0_from_cam.back() * motion);
    frames.push_back(std::move(jf));
  }
  // The files carry no camera mounting. Level the camera by the median
  // direction of travel (a pushcart's motion is along the ground on
  // average): rover x forward along the optical axis pitched by that angle,
  // z up.
  double tilt = 0.0;
  if (!pitch.empty()) {
    std::nth_element(pitch.begin(), pitch.begin() + static_cast<long>(pitch.size() / 2), pitch.end());
    tilt = pitch[pitch.size() / 2];
  }
  const Eigen::Matrix3d level = Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Rigid3d rover_from_cam(Eigen::Matrix3d(level * RoverFromForwardCameraRotation()), Eigen::Vector3d::Zero());
  for (size_t k = 0; k < cam0_from_cam.size(); ++k) {
    const Rigid3d pose = rover_from_cam * cam0_from_cam[k] * rover_from_cam.Inverse();
    frames[k]["pose"] = PoseToJson(pose);
    run.trajectory.Add(static_cast<double>(k), pose);
  }
  run.report["settings"]["camera_pitch_deg"] = tilt * 180.0 / M_PI;
  run.report["frames"] = frames;
  Summarise(&run, nullptr, "stereo", total_ms);
  const Eigen::Vector3d end = run.trajectory.back().pose.translation;
  run.report["summary"]["final_position_m"] = {end.x(), end.y(), end.z()};
  run.report["summary"]["heading_change_deg"] =
      std::atan2((run.trajectory.back().pose.rotation * Eigen::Vector3d::UnitX()).y(),
                 (run.trajectory.back().pose.rotation * Eigen::Vector3d::UnitX()).x()) * 180.0 / M_PI;
  return run;
}

}  // namespace traverse
