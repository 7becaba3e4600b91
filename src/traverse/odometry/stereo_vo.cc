#include "traverse/odometry/stereo_vo.h"

#include <chrono>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "traverse/features/surf.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

}  // namespace

void StereoVoOptions::Bind(OptionsBinder& b) {
  b.Add("features", &detector, "VO: feature detector and descriptor (usurf: upright SURF, surf, sift, orb)");
  features.Bind(b);
  b.Add("bucket-size", &bucketing.cell_width, "VO: feature bucketing cell size [px] (square cells)");
  b.Add("bucket-features", &bucketing.max_per_cell, "VO: strongest features kept per bucket");
  b.Add("stereo-matching", &stereo_matching,
        "VO: how left features are found in the right image (correlation: ZNCC along the row with sub-pixel "
        "refinement; descriptor: right-image features matched within the epipolar band)");
  correlation.Bind(b);
  b.Add("stereo-band", &stereo_max_row_difference_px, "VO descriptor stereo: epipolar band half-height [px]");
  b.Add("stereo-ratio", &stereo_descriptor_match.max_ratio, "VO descriptor stereo: ratio test");
  temporal_match.Bind(b);
  b.Add("prior-radius", &prior_radius_px, "VO: temporal search radius around the motion prior's prediction [px]");
  b.Add("refine-temporal", &refine_temporal, "VO: refine temporal matches by tracking the reference patch (LK)");
  b.Add("refine-window", &refine_window_px, "VO: Lucas-Kanade window side for refinement and tracking [px], odd");
  b.Add("track", &track_with_prior, "VO: also track every reference point from the motion prior's prediction (LK)");
  b.Add("track-max-fb-error", &track_max_fb_error_px, "VO: forward-backward tracking tolerance [px]");
  step.Bind(b);
  b.Add("min-image-stddev", &min_image_stddev, "VO: frames with a smaller grey-level spread are black [DN]");
}

void StereoVoOptions::Check() const {
  if (detector != "usurf" && detector != "surf" && detector != "sift" && detector != "orb") {
    throw Error("--features", "", fmt::format("one of usurf, surf, sift, orb, got '{}'", detector));
  }
  features.Check();
  // The cell is square (--bucket-size sets its width; the height follows).
  BucketingOptions square = bucketing;
  square.cell_height = square.cell_width;
  square.Check();
  if (stereo_matching != "correlation" && stereo_matching != "descriptor") {
    throw Error("--stereo-matching", "", fmt::format("correlation or descriptor, got '{}'", stereo_matching));
  }
  correlation.Check();
  if (!(stereo_max_row_difference_px >= 0.0f)) {
    throw Error("--stereo-band", "", fmt::format("a non-negative band [px], got {}", stereo_max_row_difference_px));
  }
  stereo_descriptor_match.Check();
  temporal_match.Check();
  if (!(prior_radius_px > 0.0f)) {
    throw Error("--prior-radius", "", fmt::format("a positive radius [px], got {}", prior_radius_px));
  }
  if (refine_window_px < 3 || refine_window_px % 2 == 0) {
    throw Error("--refine-window", "", fmt::format("an odd window side >= 3 [px], got {}", refine_window_px));
  }
  step.Check();
  if (!(min_image_stddev >= 0.0)) {
    throw Error("--min-image-stddev", "", fmt::format("a non-negative spread [DN], got {}", min_image_stddev));
  }
}

nlohmann::json StereoVoStep::ToJson() const {
  nlohmann::json j = {{"ok", ok},
                      {"features", features},
                      {"stereo_points", stereo_points},
                      {"temporal_matches", temporal_matches},
                      {"tracked", tracked},
                      {"inliers", inliers},
                      {"ms", {{"features", ms_features},
                              {"stereo", ms_stereo},
                              {"temporal", ms_temporal},
                              {"motion", ms_motion},
                              {"total", ms_total}}}};
  if (!ok && !first) j["reason"] = reason;
  if (reference_id >= 0) j["reference"] = reference_id;
  if (ok) {
    j["rms_error_m"] = rms_error_m;
    j["chi2_per_dof"] = chi2_per_dof;
    const Vector6d sd = covariance.diagonal().cwiseSqrt();
    j["sigma_translation_m"] = {sd(0), sd(1), sd(2)};
    j["sigma_rotation_deg"] = {sd(3) * 180.0 / M_PI, sd(4) * 180.0 / M_PI, sd(5) * 180.0 / M_PI};
  }
  return j;
}

StereoVisualOdometry::StereoVisualOdometry(const RectifiedGeometry& geometry, const StereoVoOptions& options)
    : geometry_(geometry), options_(options) {
  options_.bucketing.cell_height = options_.bucketing.cell_width;
  options_.Check();
  if (!geometry_.IsValid()) {
    throw Error("stereo calibration", "baseline_m",
                fmt::format("a rectified rig with positive focal lengths and baseline, got f = {} px, b = {} m",
                            geometry_.fx_px, geometry_.baseline_m));
  }
  extractor_ = MakeFeatureExtractor(options_.detector, options_.features);
}

void StereoVisualOdometry::Reset() {
  reference_ = FrameData{};
  has_reference_ = false;
}

StereoVisualOdometry::FrameData StereoVisualOdometry::Analyse(const cv::Mat& left, const cv::Mat& right,
                                                              StereoVoStep* step) const {
  FrameData frame;
  auto t0 = Clock::now();
  Features candidates;
  if (const auto* surf = dynamic_cast<const SurfExtractor*>(extractor_.get())) {
    // Bucket the detections, then describe only what is kept.
    std::vector<Keypoint> detected = surf->Detect(left);
    const std::vector<int> kept = BucketFeatures(detected, left.size(), options_.bucketing);
    std::vector<Keypoint> selected_keypoints;
    selected_keypoints.reserve(kept.size());
    for (int i : kept) selected_keypoints.push_back(detected[static_cast<size_t>(i)]);
    candidates = surf->Describe(left, std::move(selected_keypoints));
  } else {
    const Features all = extractor_->Extract(left);
    candidates = SelectFeatures(all, BucketFeatures(all.keypoints, left.size(), options_.bucketing));
  }
  step->features = candidates.size();
  step->ms_features = MsSince(t0);

  t0 = Clock::now();
  std::vector<int> selected;
  if (options_.stereo_matching == "correlation") {
    std::vector<Eigen::Vector2d> points;
    points.reserve(candidates.keypoints.size());
    for (const Keypoint& k : candidates.keypoints) points.emplace_back(k.pt.x, k.pt.y);
    const std::vector<StereoCorrespondence> c = MatchSparseStereo(left, right, points, options_.correlation);
    for (size_t i = 0; i < c.size(); ++i) {
      if (!c[i].valid) continue;
      selected.push_back(static_cast<int>(i));
      frame.observations.push_back({c[i].left.x(), c[i].left.y(), c[i].right.x(), c[i].right.y()});
    }
  } else {
    const Features right_features = extractor_->Extract(right);
    StereoMatchConstraint band;
    band.max_row_difference = options_.stereo_max_row_difference_px;
    band.min_disparity = static_cast<float>(options_.correlation.min_disparity);
    band.max_disparity = static_cast<float>(options_.correlation.max_disparity);
    for (const Match& m : MatchStereo(candidates, right_features, band, options_.stereo_descriptor_match)) {
      selected.push_back(m.query);
      const cv::Point2f& l = candidates.keypoints[static_cast<size_t>(m.query)].pt;
      const cv::Point2f& r = right_features.keypoints[static_cast<size_t>(m.train)].pt;
      frame.observations.push_back({l.x, l.y, r.x, r.y});
    }
  }
  frame.features = SelectFeatures(candidates, selected);
  step->stereo_points = static_cast<int>(frame.observations.size());
  step->ms_stereo = MsSince(t0);
  return frame;
}

StereoVoStep StereoVisualOdometry::Process(int64_t id, const cv::Mat& left, const cv::Mat& right,
                                           const std::optional<Rigid3d>& prior) {
  const auto start = Clock::now();
  StereoVoStep step;
  step.first = !has_reference_;
  if (has_reference_) step.reference_id = reference_.id;
  auto finish = [&](StereoVoStep& s) -> StereoVoStep {
    s.ms_total = MsSince(start);
    return s;
  };
  if (left.empty() || right.empty() || left.type() != CV_8UC1 || right.type() != CV_8UC1 ||
      left.size() != right.size()) {
    step.reason = "unreadable frame (expected two 8-bit grey images of one size)";
    return finish(step);
  }

  // Black, saturated or covered: nothing to measure, keep the reference.
  cv::Scalar mean, stddev;
  cv::meanStdDev(left, mean, stddev);
  if (stddev[0] < options_.min_image_stddev) {
    step.reason = fmt::format("black or featureless frame (grey-level spread {:.2f} DN)", stddev[0]);
    return finish(step);
  }
  // The same image again (a duplicated frame from the logger): a zero
  // motion would be measured, which the rover did not make.
  if (has_reference_ && reference_.left.size() == left.size()) {
    const double mad = cv::norm(left, reference_.left, cv::NORM_L1) / static_cast<double>(left.total());
    if (mad < options_.duplicate_frame_mad) {
      step.reason = "duplicated frame (identical to the reference frame)";
      return finish(step);
    }
  }

  FrameData current = Analyse(left, right, &step);
  current.left = left.clone();  // the caller may reuse its buffer for the next frame
  current.id = id;
  const int min_points = std::max(options_.step.motion.min_inliers, 3);
  const bool usable = static_cast<int>(current.observations.size()) >= min_points;
  auto adopt = [&] {
    if (!usable) return;
    reference_ = std::move(current);
    has_reference_ = true;
    step.became_reference = true;
  };
  if (!has_reference_) {
    if (!usable) step.reason = fmt::format("only {} stereo points", current.observations.size());
    adopt();
    return finish(step);
  }
  if (!usable) {
    step.reason = fmt::format("only {} stereo points (at least {} needed)", current.observations.size(), min_points);
    return finish(step);
  }

  // Temporal matching, reference → current. The LK pyramids (with their
  // derivatives) are built once per image: the current one is kept for the
  // next step, when this frame is the reference.
  auto t0 = Clock::now();
  const int w = options_.refine_window_px;
  auto pyramid_of = [&](const cv::Mat& image, std::vector<cv::Mat>* pyramid) {
    if (pyramid->empty()) cv::buildOpticalFlowPyramid(image, *pyramid, cv::Size(w, w), options_.track_levels);
    return *pyramid;
  };
  auto ReferencePyramid = [&] { return pyramid_of(reference_.left, &reference_.pyramid); };
  auto CurrentPyramid = [&] { return pyramid_of(left, &current.pyramid); };
  std::vector<Match> matches;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<cv::Point2f> predicted(reference_.observations.size(), cv::Point2f(nan, nan));
  if (prior) {
    const Rigid3d cur_from_ref = prior->Inverse();
    for (size_t i = 0; i < predicted.size(); ++i) {
      predicted[i] = {nan, nan};
      const TriangulatedPoint p = Triangulate(geometry_, reference_.observations[i], options_.step.triangulation);
      if (!p.ok()) continue;
      const Eigen::Vector3d q = cur_from_ref * p.point;
      if (q.z() <= 1e-3) continue;
      predicted[i] = {static_cast<float>(geometry_.fx_px * q.x() / q.z() + geometry_.cu_px),
                      static_cast<float>(geometry_.fy_px * q.y() / q.z() + geometry_.cv_px)};
    }
    matches = MatchWithPrior(reference_.features, current.features, predicted, options_.prior_radius_px,
                             options_.temporal_match);
  } else {
    matches = MatchDescriptors(reference_.features, current.features, options_.temporal_match);
  }
  // Current-image positions per reference point: refined descriptor
  // matches first, then tracks from the prior for the rest.
  const size_t nref = reference_.observations.size();
  std::vector<cv::Point2f> target(nref, cv::Point2f(-1.0f, -1.0f));
  std::vector<int> direct(nref, -1);  // unrefined: the current feature's own stereo observation
  const cv::TermCriteria lk_stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.001);
  if (options_.refine_temporal && !matches.empty()) {
    std::vector<cv::Point2f> from, to;
    for (const Match& m : matches) {
      const StereoObservation& a = reference_.observations[static_cast<size_t>(m.query)];
      const StereoObservation& b = current.observations[static_cast<size_t>(m.train)];
      from.emplace_back(static_cast<float>(a.u_left), static_cast<float>(a.v_left));
      to.emplace_back(static_cast<float>(b.u_left), static_cast<float>(b.v_left));
    }
    const std::vector<cv::Point2f> matched = to;
    std::vector<uchar> status;
    std::vector<float> error;
    cv::calcOpticalFlowPyrLK(ReferencePyramid(), CurrentPyramid(), from, to, status, error, cv::Size(w, w), 1, lk_stop,
                             cv::OPTFLOW_USE_INITIAL_FLOW, 1e-3);
    for (size_t i = 0; i < matches.size(); ++i) {
      const float dx = to[i].x - matched[i].x, dy = to[i].y - matched[i].y;
      if (!status[i] || !(dx * dx + dy * dy <= options_.refine_max_shift_px * options_.refine_max_shift_px)) continue;
      target[static_cast<size_t>(matches[i].query)] = to[i];
    }
  } else {
    for (const Match& m : matches) direct[static_cast<size_t>(m.query)] = m.train;
  }
  if (prior && options_.track_with_prior) {
    std::vector<cv::Point2f> from, to;
    std::vector<size_t> which;
    const float margin = 0.5f * static_cast<float>(w);
    for (size_t i = 0; i < nref; ++i) {
      if (target[i].x >= 0.0f || direct[i] >= 0 || !std::isfinite(predicted[i].x)) continue;
      if (predicted[i].x < margin || predicted[i].y < margin || predicted[i].x > left.cols - 1 - margin ||
          predicted[i].y > left.rows - 1 - margin) {
        continue;
      }
      const StereoObservation& a = reference_.observations[i];
      from.emplace_back(static_cast<float>(a.u_left), static_cast<float>(a.v_left));
      to.push_back(predicted[i]);
      which.push_back(i);
    }
    if (!from.empty()) {
      std::vector<uchar> status, back_status;
      std::vector<float> error;
      cv::calcOpticalFlowPyrLK(ReferencePyramid(), CurrentPyramid(), from, to, status, error, cv::Size(w, w),
                               options_.track_levels,
                               lk_stop, cv::OPTFLOW_USE_INITIAL_FLOW, 1e-3);
      std::vector<cv::Point2f> back = from;
      cv::calcOpticalFlowPyrLK(CurrentPyramid(), ReferencePyramid(), to, back, back_status, error, cv::Size(w, w), 1, lk_stop,
                               cv::OPTFLOW_USE_INITIAL_FLOW, 1e-3);
      const float fb2 = options_.track_max_fb_error_px * options_.track_max_fb_error_px;
      for (size_t j = 0; j < from.size(); ++j) {
        const float dx = back[j].x - from[j].x, dy = back[j].y - from[j].y;
        if (!status[j] || !back_status[j] || !(dx * dx + dy * dy <= fb2)) continue;
        if (to[j].x < margin || to[j].y < margin || to[j].x > left.cols - 1 - margin || to[j].y > left.rows - 1 - margin) {
          continue;
        }
        target[which[j]] = to[j];
        ++step.tracked;
      }
    }
  }
  std::vector<StereoObservation> frame1, frame2;
  std::vector<Eigen::Vector2d> points;
  std::vector<size_t> which;
  for (size_t i = 0; i < nref; ++i) {
    if (direct[i] >= 0) {
      frame1.push_back(reference_.observations[i]);
      frame2.push_back(current.observations[static_cast<size_t>(direct[i])]);
    } else if (target[i].x >= 0.0f) {
      points.emplace_back(target[i].x, target[i].y);
      which.push_back(i);
    }
  }
  const std::vector<StereoCorrespondence> c = MatchSparseStereo(left, right, points, options_.correlation);
  for (size_t j = 0; j < c.size(); ++j) {
    if (!c[j].valid) continue;
    frame1.push_back(reference_.observations[which[j]]);
    frame2.push_back({c[j].left.x(), c[j].left.y(), c[j].right.x(), c[j].right.y()});
  }
  step.temporal_matches = static_cast<int>(frame1.size());
  step.ms_temporal = MsSince(t0);

  t0 = Clock::now();
  const StereoStepResult r = EstimateStereoStep(geometry_, frame1, frame2, options_.step);
  step.ms_motion = MsSince(t0);
  step.ok = r.motion.success;
  if (step.ok) {
    step.motion = r.motion.cam1_from_cam2;
    step.covariance = r.motion.covariance;
    step.inliers = r.motion.inliers;
    step.rms_error_m = r.motion.rms_error_m;
    step.chi2_per_dof = r.motion.chi2_per_dof;
  } else {
    step.reason = r.motion.failure_reason;
  }
  adopt();
  return finish(step);
}

}  // namespace traverse
