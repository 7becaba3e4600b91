#include "traverse/odometry/vo_runner.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "traverse/geometry/se3.h"
#include "traverse/odometry/dead_reckoning.h"
#include "traverse/odometry/image_source.h"
#include "traverse/odometry/metrics.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/stopwatch.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

// Errors against the dataset's ground truth, when it has one.
void EvaluateAgainstGroundTruth(const Dataset& ds, OdometryReport* report) {
  if (!ds.groundtruth || report->trajectory.size() < 2) return;
  report->summary.eval = Evaluate(*ds.groundtruth, report->trajectory, EvalOptions{}, "groundtruth", "trajectory.tum");
}

// One camera method's step at one frame, in its camera's frame.
struct CameraStep {
  bool ok = false;
  int64_t reference_id = -1;  // the reference frame's position in the run
  Rigid3d motion;             // ref_from_cur of the method's camera
  std::optional<Matrix6d> covariance;  // of `motion`, left perturbation in the reference camera frame
  std::string reason;         // when !ok
  double ms = 0.0;            // estimation time (image decoding excluded)
};

// What the frame loop needs of a camera method (stereo or mono VO).
struct CameraMethod {
  std::function<Rigid3d(const Frame&)> rover_from_camera;  // of the camera the motions are in
  std::function<int64_t()> reference_id;                   // before the next step; -1: none
  // Estimates frame k (prior: ref_from_cur of the camera) and stores the
  // method's own record of the step in `record`.
  std::function<CameraStep(int k, const Frame&, const std::optional<Rigid3d>& prior, FrameRecord* record)> step;
  // Without dead reckoning, pass the last step's motion as the prior; off
  // for a method that extrapolates (and, once lost, searches) on its own.
  bool constant_velocity_prior = true;
};

// The frame loop shared by the camera methods.
class CameraOdometryLoop {
 public:
  CameraOdometryLoop(const Dataset& ds, const std::optional<DeadReckoning>& dr, bool use_dr, const CameraMethod& method)
      : ds_(ds), dr_(dr), use_dr_(use_dr), method_(method) {}

  void Run(int n, const OdometryProgress& progress, OdometryReport* report) {
    report->summary.fallbacks = FallbackCounts{};
    world_from_rover_.assign(static_cast<size_t>(n), Rigid3d());
    double total_ms = 0.0;
    for (int k = 0; k < n; ++k) {
      const Frame& f = ds_.frames[static_cast<size_t>(k)];
      FrameRecord record;
      record.index = f.index;
      record.t = f.t;
      record.rover_from_camera = ds_.RoverFromCamera(ds_.LeftCamera(), f);
      const CameraStep step = method_.step(k, f, Prior(k), &record);
      total_ms += step.ms;
      record.ms = step.ms;
      if (k == 0) {
        record.status = FrameStatus::kOrigin;  // the origin of the trajectory, measured or not
        if (!step.ok && !step.reason.empty()) {
          record.reason = step.reason;
          spdlog::warn("frame {} (t = {:.3f} s): not usable as the first reference ({})", f.index, f.t, step.reason);
        }
      } else if (step.ok) {
        Compose(k, step, &record);
      } else {
        FallBack(k, step, &record, &*report->summary.fallbacks);
      }
      if (k > 0) last_rover_motion_ = Pose(k - 1).Inverse() * Pose(k);
      record.world_from_rover = Pose(k);
      report->trajectory.Add(f.t, record.world_from_rover);
      report->frames.push_back(std::move(record));
      if (progress) progress(k + 1, n);
    }
    Summarise(total_ms, report);
    EvaluateAgainstGroundTruth(ds_, report);
  }

 private:
  Rigid3d& Pose(int k) { return world_from_rover_[static_cast<size_t>(k)]; }
  const Frame& FrameAt(int64_t k) const { return ds_.frames[static_cast<size_t>(k)]; }

  // The prior for frame k, ref_from_cur of the method's camera: dead
  // reckoning over the interval, else the last step's motion once per frame
  // of the gap (constant velocity).
  std::optional<Rigid3d> Prior(int k) const {
    const int64_t ref = method_.reference_id();
    if (ref < 0) return std::nullopt;
    std::optional<Rigid3d> rover_ref_from_cur;
    if (use_dr_) rover_ref_from_cur = dr_->RelativeMotion(FrameAt(ref).t, FrameAt(k).t);
    if (!rover_ref_from_cur && last_rover_motion_ && method_.constant_velocity_prior) {
      Rigid3d m;
      for (int64_t i = ref; i < k; ++i) m = m * *last_rover_motion_;
      rover_ref_from_cur = m;
    }
    if (!rover_ref_from_cur) return std::nullopt;
    return method_.rover_from_camera(FrameAt(ref)).Inverse() * *rover_ref_from_cur *
           method_.rover_from_camera(FrameAt(k));
  }

  // The measured step, composed through rover_from_camera at both frames
  // onto the reference frame's pose.
  void Compose(int k, const CameraStep& step, FrameRecord* record) {
    const Rigid3d rover_ref_from_cam_ref = method_.rover_from_camera(FrameAt(step.reference_id));
    Pose(k) = Pose(static_cast<int>(step.reference_id)) * rover_ref_from_cam_ref * step.motion *
              method_.rover_from_camera(FrameAt(k)).Inverse();
    record->status = FrameStatus::kEstimated;
    record->reference_index = step.reference_id;
    if (step.covariance) {
      const Matrix6d ad = Adjoint(rover_ref_from_cam_ref);
      record->step_covariance = ad * *step.covariance * ad.transpose();
    }
  }

  // A failed step: dead reckoning over the last frame interval, else the
  // last motion again.
  void FallBack(int k, const CameraStep& step, FrameRecord* record, FallbackCounts* counts) {
    std::optional<Rigid3d> m;
    if (dr_) m = dr_->RelativeMotion(FrameAt(k - 1).t, FrameAt(k).t);
    if (m) {
      record->fallback = Fallback::kDeadReckoning;
      ++counts->dead_reckoning;
    } else {
      m = last_rover_motion_.value_or(Rigid3d());
      record->fallback = Fallback::kConstantVelocity;
      ++counts->constant_velocity;
    }
    Pose(k) = Pose(k - 1) * *m;
    record->status = FrameStatus::kFallback;
    record->reason = step.reason.empty() ? "no usable reference frame yet" : step.reason;
    spdlog::warn("frame {} (t = {:.3f} s): VO step failed ({}); {} fallback", FrameAt(k).index, FrameAt(k).t,
                 record->reason, FallbackName(record->fallback));
  }

  const Dataset& ds_;
  const std::optional<DeadReckoning>& dr_;
  bool use_dr_;
  const CameraMethod& method_;
  std::vector<Rigid3d> world_from_rover_;
  std::optional<Rigid3d> last_rover_motion_;  // rover_{k-1}_from_rover_k of the last step
};

void RunDeadReckoning(const Dataset& ds, int n, const DeadReckoning& dr, OdometryReport* report) {
  const Stopwatch::TimePoint t0 = Stopwatch::Now();
  std::vector<double> times;
  for (int k = 0; k < n; ++k) times.push_back(ds.frames[static_cast<size_t>(k)].t);
  report->trajectory = dr.Integrate(times);
  report->settings.gyro = dr.uses_gyro();
  for (int k = 0; k < n; ++k) {
    const Frame& f = ds.frames[static_cast<size_t>(k)];
    FrameRecord record;
    record.index = f.index;
    record.t = f.t;
    record.world_from_rover = report->trajectory[static_cast<size_t>(k)].pose;
    record.rover_from_camera = ds.RoverFromCamera(ds.LeftCamera(), f);
    record.status = k == 0 ? FrameStatus::kOrigin : FrameStatus::kIntegrated;
    if (k > 0) record.reference_index = k - 1;
    report->frames.push_back(std::move(record));
  }
  Summarise(MsSince(t0), report);
  EvaluateAgainstGroundTruth(ds, report);
}

MonoRunSummary SummariseMono(const std::vector<FrameRecord>& frames) {
  MonoRunSummary s;
  int estimated = 0;
  for (const FrameRecord& f : frames) {
    if (!f.mono) continue;
    if (f.mono->reseeded && !f.mono->first) ++s.reseeds;
    if (!f.mono->ok) continue;
    ++estimated;
    s.mean_points += f.mono->points;
    s.mean_iterations += f.mono->iterations;
  }
  if (estimated > 0) {
    s.mean_points /= estimated;
    s.mean_iterations /= estimated;
  }
  return s;
}

void RunMono(const Dataset& ds, int n, const OdometryRunOptions& options, const std::optional<DeadReckoning>& dr,
             const OdometryProgress& progress, OdometryReport* report) {
  const std::string manifest = (ds.root / "dataset.json").string();
  const DatasetCamera& camera = ds.LeftCamera();
  const MonoImageSource source(camera.intrinsics);
  const Rigid3d rover_from_cam0 = ds.RoverFromCamera(camera, ds.frames[0]);
  CameraPlane plane;
  MonoRunSettings settings;
  settings.camera = camera.name;
  if (!options.ground_target.empty()) {
    // Checked here: OpenCV would also print a warning of its own for a missing file.
    if (!std::filesystem::is_regular_file(options.ground_target)) {
      throw Error(options.ground_target, "--ground-target", "an existing image file of the chessboard on the ground");
    }
    std::string problem;
    const cv::Mat target = source.Read(options.ground_target, &problem);
    if (target.empty()) throw Error(options.ground_target, "--ground-target", "a usable image: " + problem);
    plane = PlaneFromChessboard(target, source.ideal(), options.target_cols, options.target_rows,
                                options.target_square_m, options.ground_target);
    settings.plane = "chessboard";
  } else {
    plane = PlaneFromRover(rover_from_cam0, options.ground_height_m, manifest + ": cameras." + camera.name);
    settings.plane = "flat ground";
  }
  const GroundPatch patch = MakeGroundPatch(plane, source.ideal(), options.mono.patch);
  MonoVoOptions mono = options.mono;
  mono.min_image_stddev = options.stereo.min_image_stddev;  // the one --min-image-stddev
  MonoVisualOdometry vo(source.ideal(), patch, mono);
  vo.set_rover_from_camera(rover_from_cam0);
  const bool use_dr = dr.has_value() && options.dead_reckoning_prior;
  spdlog::info("mono odometry on '{}': {} frames, camera '{}', plane {:.3f} m from the camera ({}), model {:.2f} x {:.2f} m",
               ds.name, n, camera.name, plane.distance, settings.plane, options.mono.patch.width_m,
               options.mono.patch.depth_m);
  settings.plane_normal = plane.normal;
  settings.plane_distance_m = plane.distance;
  settings.model_vertices_m.assign(patch.vertices.begin(), patch.vertices.end());
  settings.prior = use_dr ? "deadreckoning" : "constant-velocity";
  report->settings.mono = settings;

  CameraMethod method;
  method.rover_from_camera = [&](const Frame& f) { return ds.RoverFromCamera(camera, f); };
  method.reference_id = [&] { return vo.reference_id(); };
  method.constant_velocity_prior = false;
  method.step = [&](int k, const Frame& f, const std::optional<Rigid3d>& prior, FrameRecord* record) {
    std::string problem;
    const cv::Mat img = source.Read(ds.ImagePath(f.left), &problem);
    const Stopwatch::TimePoint t0 = Stopwatch::Now();
    MonoVoStep s = vo.Process(k, img, prior);
    if (!problem.empty()) s.reason = problem;  // more precise than "unreadable frame"
    CameraStep out{s.ok, s.reference_id, s.motion, std::nullopt, s.reason, MsSince(t0)};
    record->mono = std::move(s);
    return out;
  };
  CameraOdometryLoop(ds, dr, use_dr, method).Run(n, progress, report);
  report->summary.mono = SummariseMono(report->frames);
}

void RunStereo(const Dataset& ds, int n, const OdometryRunOptions& options, const std::optional<DeadReckoning>& dr,
               const OdometryProgress& progress, OdometryReport* report) {
  const StereoImageSource source(ds);
  spdlog::info("stereo odometry on '{}': {} frames, {} features, f = {:.1f} px, b = {:.3f} m", ds.name, n,
               EnumName(options.stereo.detector, kFeatureDetectorNames), source.geometry().fx_px,
               source.geometry().baseline_m);
  const DatasetCamera& left_camera = ds.Camera(ds.stereo->left);
  const bool use_dr = dr.has_value() && options.dead_reckoning_prior;
  StereoVisualOdometry vo(source.geometry(), options.stereo);
  const Rigid3d left_from_rect = source.left_from_rect();
  report->settings.stereo =
      StereoRunSettings{.features = EnumName(options.stereo.detector, kFeatureDetectorNames),
                        .stereo_matching = EnumName(options.stereo.stereo_matching, kStereoMatchingNames),
                        .rectified_input = source.rectified_input(),
                        .focal_px = source.geometry().fx_px,
                        .baseline_m = source.geometry().baseline_m,
                        .prior = use_dr ? "deadreckoning" : "constant-velocity"};
  CameraMethod method;
  method.rover_from_camera = [&](const Frame& f) { return ds.RoverFromCamera(left_camera, f) * left_from_rect; };
  method.reference_id = [&] { return vo.reference_id(); };
  method.step = [&](int k, const Frame& f, const std::optional<Rigid3d>& prior, FrameRecord* record) {
    StereoImages images = source.Decode(f);
    const Stopwatch::TimePoint t0 = Stopwatch::Now();
    source.Rectify(&images);
    StereoVoStep s = vo.Process(k, images.left, images.right, prior);
    if (!images.problem.empty()) s.reason = images.problem;  // more precise than "unreadable frame"
    CameraStep out{s.ok, s.reference_id, s.motion, std::nullopt, s.reason, MsSince(t0)};
    if (s.ok) out.covariance = s.covariance;
    record->stereo = std::move(s);
    return out;
  };
  CameraOdometryLoop(ds, dr, use_dr, method).Run(n, progress, report);
}

}  // namespace

void OdometryRunOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "OdometryRunOptions");
  b.AddEnum("method", &method, "method", kOdometryMethodNames, "odometry method: stereo, mono, deadreckoning");
  stereo.Bind(b);
  mono.Bind(b);
  b.Add("ground-height", &ground_height_m, "ground_height_m", "mono: height of the flat ground in the rover frame [m]");
  b.Add("ground-target", &ground_target, "ground_target",
        "mono: image of a chessboard lying on the ground, seen by the camera at the first frame: the plane's pose");
  b.Add("target-cols", &target_cols, "target_cols", "mono: inner corners of the ground chessboard per row");
  b.Add("target-rows", &target_rows, "target_rows", "mono: inner corners of the ground chessboard per column");
  b.Add("target-square", &target_square_m, "target_square_m", "mono: ground chessboard square size [m]");
  b.Add("dead-reckoning-prior", &dead_reckoning_prior, "dead_reckoning_prior",
        "stereo and mono: use wheels + gyro as the motion prior and the fallback when the dataset has them");
  b.Add("max-frames", &max_frames, "max_frames", "process at most this many frames (0: all)");
}

void OdometryRunOptions::Check() const {
  constexpr const char* kOwner = "OdometryRunOptions";
  if (!HasEnumName(method, kOdometryMethodNames)) {
    throw OptionError(
        kOwner, "method",
        fmt::format("one of {}, got {}", EnumChoices(kOdometryMethodNames), EnumName(method, kOdometryMethodNames)));
  }
  if (method == OdometryMethod::kMono) mono.Check();
  if (!std::isfinite(ground_height_m)) throw OptionError(kOwner, "ground_height_m", "a finite height [m]");
  if (max_frames < 0) throw OptionError(kOwner, "max_frames", fmt::format("a count >= 0, got {}", max_frames));
  if (method == OdometryMethod::kStereo) stereo.Check();
}

int FramesToProcess(const Dataset& ds, const OdometryRunOptions& options) {
  const int all = static_cast<int>(ds.frames.size());
  return options.max_frames > 0 ? std::min(options.max_frames, all) : all;
}

void CheckOdometryInput(const Dataset& ds, const OdometryRunOptions& options) {
  options.Check();
  const std::string manifest = (ds.root / "dataset.json").string();
  const int n = FramesToProcess(ds, options);
  if (n < 1) throw Error(manifest, "frames", "at least one frame");
  switch (options.method) {
    case OdometryMethod::kDeadReckoning:
      if (!ds.wheels || ds.wheel_samples.size() < 2) {
        throw Error(manifest, "wheels", "wheel odometry (wheels.csv) for --method deadreckoning");
      }
      break;
    case OdometryMethod::kMono:
      if (!options.ground_target.empty()) RequireRegularFile(options.ground_target, "--ground-target");
      CheckImageFiles(ds, n, {&ds.LeftCamera()});
      break;
    case OdometryMethod::kStereo:
      (void)StereoImageSource(ds);  // the rig's checks
      CheckImageFiles(ds, n, {&ds.Camera(ds.stereo->left), &ds.Camera(ds.stereo->right)});
      break;
  }
}

OdometryReport RunOdometry(const Dataset& ds, const OdometryRunOptions& options, const OdometryProgress& progress) {
  CheckOdometryInput(ds, options);
  const std::string manifest = (ds.root / "dataset.json").string();
  const int n = FramesToProcess(ds, options);
  OdometryReport report;
  report.settings.method = options.method;
  report.settings.dataset = ds.root.string();
  report.settings.frames = n;
  std::optional<DeadReckoning> dr;
  if (ds.wheels && ds.wheel_samples.size() >= 2) dr.emplace(ds);
  switch (report.settings.method) {
    case OdometryMethod::kDeadReckoning:
      if (!dr) throw Error(manifest, "wheels", "wheel odometry (wheels.csv) for --method deadreckoning");
      RunDeadReckoning(ds, n, *dr, &report);
      break;
    case OdometryMethod::kMono:
      RunMono(ds, n, options, dr, progress, &report);
      break;
    case OdometryMethod::kStereo:
      RunStereo(ds, n, options, dr, progress, &report);
      break;
  }
  return report;
}

}  // namespace traverse
