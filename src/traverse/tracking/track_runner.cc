#include "traverse/tracking/track_runner.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/tracking.hpp>

#include "traverse/io/image_file.h"
#include "traverse/odometry/dead_reckoning.h"
#include "traverse/odometry/image_source.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

using Clock = std::chrono::steady_clock;

// Raw left image <-> rectified left image (identity for a rig that needs no
// rectification).
struct PixelMap {
  const PinholeCamera* raw = nullptr;
  Eigen::Matrix3d rect_from_left = Eigen::Matrix3d::Identity();
  RectifiedGeometry rect;
  bool identity = true;

  Eigen::Vector2d ToRect(const Eigen::Vector2d& px) const {
    if (identity) return px;
    const Eigen::Vector3d r = rect_from_left * raw->Unproject(px);
    return {rect.cu_px + rect.fx_px * r.x() / r.z(), rect.cv_px + rect.fy_px * r.y() / r.z()};
  }
  Eigen::Vector2d ToRaw(const Eigen::Vector2d& px) const {
    if (identity) return px;
    const Eigen::Vector3d r((px.x() - rect.cu_px) / rect.fx_px, (px.y() - rect.cv_px) / rect.fy_px, 1.0);
    const std::optional<Eigen::Vector2d> p = raw->Project(rect_from_left.transpose() * r);
    return p.value_or(Eigen::Vector2d(std::nan(""), std::nan("")));
  }
};

// OpenCV's generic trackers on the left images, for comparison: a box of
// the largest template's size centred on the designation.
class OpenCvBoxTracker {
 public:
  OpenCvBoxTracker(TrackerKind kind, const cv::Mat& image, const Eigen::Vector2d& pixel, int size) {
    if (kind == TrackerKind::kCsrt) {
      tracker_ = cv::TrackerCSRT::create();
    } else {
      tracker_ = cv::TrackerKCF::create();
    }
    box_ = cv::Rect(static_cast<int>(std::lround(pixel.x())) - size / 2, static_cast<int>(std::lround(pixel.y())) - size / 2,
                    size, size);
    offset_ = pixel - Eigen::Vector2d(box_.x + 0.5 * (size - 1), box_.y + 0.5 * (size - 1));
    tracker_->init(Bgr(image), box_);
  }
  // The box centre (shifted as the designation was inside the first box),
  // or nothing when the tracker reports a failure.
  std::optional<Eigen::Vector2d> Update(const cv::Mat& image) {
    if (!tracker_->update(Bgr(image), box_)) return std::nullopt;
    return Eigen::Vector2d(box_.x + 0.5 * (box_.width - 1), box_.y + 0.5 * (box_.height - 1)) + offset_;
  }
  const cv::Rect& box() const { return box_; }

 private:
  static cv::Mat Bgr(const cv::Mat& grey) {
    cv::Mat bgr;
    cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
    return bgr;
  }
  cv::Ptr<cv::Tracker> tracker_;
  cv::Rect box_;
  Eigen::Vector2d offset_ = Eigen::Vector2d::Zero();
};

std::optional<Eigen::Vector3d> TargetInWorld(const Dataset& ds) {
  const auto it = ds.metadata.find("target");
  if (it == ds.metadata.end() || !it->is_object()) return std::nullopt;
  const auto w = it->find("world");
  if (w == it->end() || !w->is_array() || w->size() != 3) return std::nullopt;
  for (const auto& v : *w) {
    if (!v.is_number()) return std::nullopt;
  }
  return Eigen::Vector3d((*w)[0].get<double>(), (*w)[1].get<double>(), (*w)[2].get<double>());
}

}  // namespace

void TrackRunOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "TrackRunOptions");
  b.AddEnum("motion", &motion, "motion", kTrackMotionNames,
            "the rover's motion between frames for the prediction: deadreckoning (wheels + gyro), groundtruth, none");
  b.AddEnum("tracker", &tracker, "tracker", kTrackerKindNames,
            "traverse (NCC + affine templates + stereo), or OpenCV's csrt or kcf for comparison");
  OptionsBinder::Scope inner(b, "TargetTrackerOptions");
  b.Add("template-sizes", &target.template_sizes_px, "template_sizes_px",
        "sides of the original templates [px], odd, decreasing");
  b.Add("search-radius", &target.search_radius_px, "search_radius_px", "smallest NCC search radius [px]");
  b.Add("min-ncc", &target.min_ncc, "min_ncc", "accept the coarse NCC peak from this score");
  b.Add("recent-template", &target.recent_template_px, "recent_template_px",
        "largest side of the last image's template [px] (0: original templates only)");
  b.Add("refine-3d", &target.refine_3d, "refine_3d",
        "align the target's stereo-triangulated neighbourhood with the designation image over the 6-DoF pose");
}

void TrackRunOptions::Check() const {
  if (!HasEnumName(motion, kTrackMotionNames)) throw OptionError("TrackRunOptions", "motion", "a known motion source");
  if (!HasEnumName(tracker, kTrackerKindNames)) throw OptionError("TrackRunOptions", "tracker", "a known tracker");
  target.Check();
}

std::optional<Designation> DatasetDesignation(const Dataset& ds) {
  if (!ds.target) return std::nullopt;
  const std::string manifest = (ds.root / "dataset.json").string();
  if (!ds.stereo || ds.target->camera != ds.stereo->left) {
    throw Error(manifest, "target.camera",
                "the stereo pair's left camera" + (ds.stereo ? " '" + ds.stereo->left + "'" : std::string()) +
                    ", got '" + ds.target->camera + "'");
  }
  return Designation{ds.target->frame, ds.target->pixel, manifest, "target.pixel"};
}

TrackReport RunTracking(const Dataset& ds, const Designation& designation, const TrackRunOptions& options,
                        const std::function<void()>& on_frame) {
  options.Check();
  const std::string manifest = (ds.root / "dataset.json").string();
  const StereoImageSource source(ds);
  if (designation.frame < 0 || designation.frame >= static_cast<int64_t>(ds.frames.size())) {
    throw Error("--frame", "", fmt::format("a frame in [0, {}], got {}", ds.frames.size() - 1, designation.frame));
  }
  const DatasetCamera& left = ds.Camera(ds.stereo->left);
  CheckImageFiles(ds, static_cast<int>(ds.frames.size()), {&left, &ds.Camera(ds.stereo->right)});
  PixelMap map;
  map.raw = &left.intrinsics;
  map.rect = source.geometry();
  map.identity = source.rectified_input();
  map.rect_from_left = source.left_from_rect().RotationMatrix().transpose();
  const Rigid3d left_from_rect = source.left_from_rect();
  const auto rover_from_rect = [&](const Frame& f) { return ds.RoverFromCamera(left, f) * left_from_rect; };

  TrackReport report;
  report.dataset = ds.root.string();
  report.designation = designation;
  report.options = options;
  std::optional<DeadReckoning> dr;
  TrackMotion motion = options.motion;
  if (motion == TrackMotion::kDeadReckoning) {
    if (!ds.wheels || ds.wheel_samples.size() < 2) {
      throw Error(manifest, "wheels", "wheel data for --motion deadreckoning (or --motion groundtruth|none)");
    }
    dr.emplace(ds);
  }
  if (motion == TrackMotion::kGroundTruth && !ds.groundtruth) {
    throw Error(manifest, "groundtruth", "a ground-truth trajectory for --motion groundtruth");
  }
  report.motion_used = EnumName(motion, kTrackMotionNames);
  // rover_prev_from_rover_cur from the motion source.
  const auto rover_motion = [&](double t0, double t1) -> Rigid3d {
    if (motion == TrackMotion::kDeadReckoning) {
      if (const std::optional<Rigid3d> m = dr->RelativeMotion(t0, t1)) return *m;
      return Rigid3d();
    }
    if (motion == TrackMotion::kGroundTruth) {
      const std::optional<Rigid3d> a = ds.groundtruth->Interpolate(t0, 1e-6), b = ds.groundtruth->Interpolate(t1, 1e-6);
      if (a && b) return a->Inverse() * *b;
    }
    return Rigid3d();
  };
  // Ground truth of the designated point.
  const std::optional<Eigen::Vector3d> target_world = TargetInWorld(ds);
  report.has_truth = target_world.has_value() && ds.groundtruth.has_value();

  TargetTracker tracker(source.geometry(), options.target);
  std::optional<OpenCvBoxTracker> box;
  const size_t first = static_cast<size_t>(designation.frame);
  StereoImages pair = source.Decode(ds.frames[first]);
  if (!pair.problem.empty()) throw Error(manifest, "frames", "a readable designation frame: " + pair.problem);
  source.Rectify(&pair);
  const Eigen::Vector2d rect_pixel = map.ToRect(designation.pixel);
  TargetState state;
  try {
    state = tracker.Designate(pair.left, pair.right, rect_pixel);
  } catch (const OptionError&) {
    throw;
  } catch (const Error& e) {
    // The tracker names --target; the pixel may have come from dataset.json.
    if (e.file() != "--target" || designation.file == "--target") throw;
    throw Error(designation.file, designation.field, e.expectation());
  }
  if (options.tracker != TrackerKind::kTraverse) {
    box.emplace(options.tracker, pair.left, rect_pixel, options.target.template_sizes_px.front());
  }
  size_t last_used = first;
  bool lost = false;
  for (size_t i = first; i < ds.frames.size(); ++i) {
    const Frame& f = ds.frames[i];
    TrackFrame out;
    out.frame = f.index;
    out.t = f.t;
    const auto t0 = Clock::now();
    if (i > first) {
      pair = source.Decode(f);
      source.Rectify(&pair);
      const Rigid3d cur_from_prev = rover_from_rect(f).Inverse() *
                                    rover_motion(ds.frames[last_used].t, f.t).Inverse() *
                                    rover_from_rect(ds.frames[last_used]);
      if (!pair.problem.empty()) {
        // An unusable image: no update; the motion is carried to the next frame.
        out.status = lost ? TargetStatus::kLost : TargetStatus::kPredicted;
        out.fallbacks = "image (" + pair.problem + ")";
        const Eigen::Vector3d p = cur_from_prev * state.point;
        out.pixel = map.ToRaw(tracker.Project(p));
        out.point = left_from_rect * p;
      } else if (box) {
        // Comparison trackers: 2D from OpenCV, 3D from our stereo matcher.
        const Eigen::Vector3d p_pred = cur_from_prev * state.point;
        state.predicted = tracker.Project(p_pred);
        std::optional<Eigen::Vector2d> px = lost ? std::nullopt : box->Update(pair.left);
        if (!px || !(px->x() >= 0 && px->y() >= 0 && px->x() <= pair.left.cols - 1 && px->y() <= pair.left.rows - 1)) {
          lost = true;
          state.status = TargetStatus::kLost;
          state.pixel = state.predicted;
          state.point = p_pred;
        } else {
          state.status = TargetStatus::kTracked;
          state.pixel = *px;
          const double fb = source.geometry().fx_px * source.geometry().baseline_m;
          const std::optional<Eigen::Vector3d> p = tracker.StereoPoint(
              pair.left, pair.right, *px, fb / options.target.max_range_m, fb / options.target.min_range_m);
          state.stereo_ok = p.has_value();
          state.point = p ? *p : p_pred;
          state.fallbacks = p ? std::vector<std::string>{} : std::vector<std::string>{"stereo"};
        }
        const cv::Rect& r = box->box();
        state.outline = {Eigen::Vector2d(r.x, r.y), Eigen::Vector2d(r.x + r.width, r.y),
                         Eigen::Vector2d(r.x + r.width, r.y + r.height), Eigen::Vector2d(r.x, r.y + r.height)};
        last_used = i;
      } else {
        state = tracker.Update(pair.left, pair.right, cur_from_prev);
        lost = state.status == TargetStatus::kLost;
        last_used = i;
      }
    }
    out.update_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    if (out.fallbacks.empty()) {
      out.status = state.status;
      out.pixel = map.ToRaw(state.pixel);
      out.point = left_from_rect * state.point;
      out.stereo_ok = state.stereo_ok;
      out.ncc = state.ncc;
      for (const std::string& fb : state.fallbacks) out.fallbacks += (out.fallbacks.empty() ? "" : ";") + fb;
      for (const Eigen::Vector2d& c : state.outline) out.outline.push_back(map.ToRaw(c));
    }
    if (ds.mast && left.on_mast && out.status != TargetStatus::kLost) {
      out.pointing = ds.mast->AnglesToward(rover_from_rect(f) * state.point);
    }
    if (report.has_truth) {
      if (const std::optional<Rigid3d> world_from_rover = ds.groundtruth->Interpolate(f.t, 1e-6)) {
        const Eigen::Vector3d p_rect = (*world_from_rover * rover_from_rect(f)).Inverse() * *target_world;
        out.true_point = left_from_rect * p_rect;
        if (p_rect.z() > 0) out.true_pixel = map.ToRaw(tracker.Project(p_rect));
        if (out.true_pixel) out.px_error = (out.pixel - *out.true_pixel).norm();
        out.error_3d_m = (out.point - *out.true_point).norm();
      }
    }
    report.frames.push_back(std::move(out));
    if (on_frame) on_frame();
  }
  return report;
}

nlohmann::json TrackReport::ToJson() const {
  nlohmann::json j;
  j["dataset"] = dataset;
  j["designation"] = {{"frame", designation.frame}, {"pixel", {designation.pixel.x(), designation.pixel.y()}}};
  j["tracker"] = EnumName(options.tracker, kTrackerKindNames);
  j["motion"] = motion_used;
  j["settings"] = settings;
  int tracked = 0, predicted = 0, lost = 0, with_fallback = 0;
  double total_ms = 0.0;
  int updates = 0;
  int64_t first_lost = -1;
  for (size_t k = 0; k < frames.size(); ++k) {
    const TrackFrame& f = frames[k];
    if (f.status == TargetStatus::kTracked) ++tracked;
    if (f.status == TargetStatus::kPredicted) ++predicted;
    if (f.status == TargetStatus::kLost) {
      ++lost;
      if (first_lost < 0) first_lost = f.frame;
    }
    if (!f.fallbacks.empty()) ++with_fallback;
    if (k > 0) {
      total_ms += f.update_ms;
      ++updates;
    }
  }
  nlohmann::json summary = {{"frames", frames.size()},
                            {"tracked", tracked},
                            {"predicted", predicted},
                            {"lost_frames", lost},
                            {"first_lost_frame", first_lost >= 0 ? nlohmann::json(first_lost) : nlohmann::json(nullptr)},
                            {"frames_with_fallback", with_fallback},
                            {"mean_update_ms", updates > 0 ? total_ms / updates : 0.0}};
  if (!frames.empty()) {
    const TrackFrame& last = frames.back();
    summary["final_pixel"] = {last.pixel.x(), last.pixel.y()};
    summary["final_point_m"] = {last.point.x(), last.point.y(), last.point.z()};
    summary["final_status"] = TargetStatusName(last.status);
  }
  if (has_truth && !frames.empty()) {
    double max_px = 0.0, max_3d = 0.0;
    for (const TrackFrame& f : frames) {
      if (f.status == TargetStatus::kLost) continue;
      max_px = std::max(max_px, f.px_error);
      max_3d = std::max(max_3d, f.error_3d_m);
    }
    summary["final_px_error"] = frames.back().px_error;
    summary["final_3d_error_m"] = frames.back().error_3d_m;
    summary["max_px_error"] = max_px;
    summary["max_3d_error_m"] = max_3d;
    summary["final_range_m"] = frames.back().true_point ? frames.back().true_point->norm() : 0.0;
  }
  j["summary"] = summary;
  return j;
}

std::string TrackCsv(const TrackReport& report) {
  std::string out =
      "frame,t,u,v,X,Y,Z,status,stereo,fallback,ncc,pan_rad,tilt_rad,true_u,true_v,px_error,error_3d_m\n";
  for (const TrackFrame& f : report.frames) {
    const auto num = [](double v) { return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string(); };
    out += fmt::format("{},{:.6f},{:.3f},{:.3f},{:.5f},{:.5f},{:.5f},{},{},\"{}\",{},{},{},{},{},{},{}\n", f.frame, f.t,
                       f.pixel.x(), f.pixel.y(), f.point.x(), f.point.y(), f.point.z(), TargetStatusName(f.status),
                       f.stereo_ok ? 1 : 0, f.fallbacks, num(f.ncc), f.pointing ? num(f.pointing->first) : "",
                       f.pointing ? num(f.pointing->second) : "", f.true_pixel ? num(f.true_pixel->x()) : "",
                       f.true_pixel ? num(f.true_pixel->y()) : "", f.true_pixel ? num(f.px_error) : "",
                       f.true_point ? num(f.error_3d_m) : "");
  }
  return out;
}

cv::Mat TrackOverlay(const Dataset& ds, const TrackFrame& frame) {
  const Frame* f = nullptr;
  for (const Frame& c : ds.frames) {
    if (c.index == frame.frame) f = &c;
  }
  cv::Mat bgr;
  if (f == nullptr) return bgr;
  std::string why;
  const cv::Mat grey = ReadGreyImageFile(ds.ImagePath(f->left), &why);
  if (grey.empty()) return bgr;
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  const cv::Scalar colour = frame.status == TargetStatus::kTracked ? cv::Scalar(0, 220, 0)
                            : frame.status == TargetStatus::kPredicted ? cv::Scalar(0, 200, 255)
                                                                        : cv::Scalar(0, 0, 255);
  if (frame.outline.size() == 4) {
    std::vector<cv::Point> poly;
    for (const Eigen::Vector2d& c : frame.outline) poly.emplace_back(static_cast<int>(std::lround(c.x())), static_cast<int>(std::lround(c.y())));
    cv::polylines(bgr, poly, true, colour, 1, cv::LINE_AA);
  }
  const cv::Point p(static_cast<int>(std::lround(frame.pixel.x())), static_cast<int>(std::lround(frame.pixel.y())));
  cv::drawMarker(bgr, p, colour, cv::MARKER_CROSS, 21, 1, cv::LINE_AA);
  if (frame.true_pixel) {
    cv::circle(bgr, cv::Point(static_cast<int>(std::lround(frame.true_pixel->x())), static_cast<int>(std::lround(frame.true_pixel->y()))),
               4, cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
  }
  return bgr;
}

}  // namespace traverse
