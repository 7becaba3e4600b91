#include "traverse/odometry/stereo_vo.h"

#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/stopwatch.h"

namespace traverse {
namespace {


}  // namespace

void StereoVoOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "StereoVoOptions");
  b.AddEnum("features", &detector, "detector", kFeatureDetectorNames,
            "VO: feature detector and descriptor (usurf: upright SURF, surf, sift, orb)");
  features.Bind(b);
  {
    OptionsBinder::Scope bucketing_scope(b, "BucketingOptions");
    b.Add("bucket-size", &bucketing.cell_width, "cell_width", "VO: feature bucketing cell size [px] (square cells)");
    b.Add("bucket-features", &bucketing.max_per_cell, "max_per_cell", "VO: strongest features kept per bucket");
  }
  b.AddEnum("stereo-matching", &stereo_matching, "stereo_matching", kStereoMatchingNames,
            "VO: how left features are found in the right image (correlation: ZNCC along the row with sub-pixel "
            "refinement; descriptor: right-image features matched within the epipolar band)");
  correlation.Bind(b);
  b.Add("stereo-band", &stereo_max_row_difference_px, "stereo_max_row_difference_px",
        "VO descriptor stereo: epipolar band half-height [px]");
  {
    OptionsBinder::Scope match_scope(b, "MatchOptions");
    b.Add("stereo-ratio", &stereo_descriptor_match.max_ratio, "max_ratio", "VO descriptor stereo: ratio test");
  }
  temporal_match.Bind(b);
  b.Add("prior-radius", &prior_radius_px, "prior_radius_px",
        "VO: temporal search radius around the motion prior's prediction [px]");
  b.Add("refine-temporal", &refine_temporal, "refine_temporal",
        "VO: refine temporal matches by tracking the reference patch (LK)");
  b.Add("refine-window", &refine_window_px, "refine_window_px",
        "VO: Lucas-Kanade window side for refinement and tracking [px], odd");
  b.Add("track", &track_with_prior, "track_with_prior",
        "VO: also track every reference point from the motion prior's prediction (LK)");
  b.Add("track-max-fb-error", &track_max_fb_error_px, "track_max_fb_error_px",
        "VO: forward-backward tracking tolerance [px]");
  step.Bind(b);
  b.Add("min-image-stddev", &min_image_stddev, "min_image_stddev",
        "VO: frames with a smaller grey-level spread are black [DN]");
}

void StereoVoOptions::Check() const {
  constexpr const char* kOwner = "StereoVoOptions";
  if (!HasEnumName(detector, kFeatureDetectorNames)) {
    throw OptionError(kOwner, "detector",
                      fmt::format("one of {}, got {}", EnumChoices(kFeatureDetectorNames),
                                  EnumName(detector, kFeatureDetectorNames)));
  }
  features.Check();
  // The cell is square (--bucket-size sets its width; the height follows).
  BucketingOptions square = bucketing;
  square.cell_height = square.cell_width;
  square.Check();
  if (!HasEnumName(stereo_matching, kStereoMatchingNames)) {
    throw OptionError(
        kOwner, "stereo_matching",
        fmt::format("correlation or descriptor, got {}", EnumName(stereo_matching, kStereoMatchingNames)));
  }
  correlation.Check();
  if (!(stereo_max_row_difference_px >= 0.0f)) {
    throw OptionError(kOwner, "stereo_max_row_difference_px",
                      fmt::format("a non-negative band [px], got {}", stereo_max_row_difference_px));
  }
  stereo_descriptor_match.Check();
  temporal_match.Check();
  if (!(prior_radius_px > 0.0f)) {
    throw OptionError(kOwner, "prior_radius_px", fmt::format("a positive radius [px], got {}", prior_radius_px));
  }
  if (refine_window_px < 3 || refine_window_px % 2 == 0) {
    throw OptionError(kOwner, "refine_window_px",
                      fmt::format("an odd window side >= 3 [px], got {}", refine_window_px));
  }
  if (!(track_max_fb_error_px > 0.0f)) {
    throw OptionError(kOwner, "track_max_fb_error_px",
                      fmt::format("a positive tolerance [px], got {}", track_max_fb_error_px));
  }
  step.Check();
  if (!(min_image_stddev >= 0.0)) {
    throw OptionError(kOwner, "min_image_stddev", fmt::format("a non-negative spread [DN], got {}", min_image_stddev));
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
    constexpr double kPi = std::numbers::pi;
    j["sigma_rotation_deg"] = {sd(3) * 180.0 / kPi, sd(4) * 180.0 / kPi, sd(5) * 180.0 / kPi};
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
  extractor_ = MakeFeatureExtractor(EnumName(options_.detector, kFeatureDetectorNames), options_.features);
  track_options_ = {.window_px = options_.refine_window_px,
                    .levels = options_.track_levels,
                    .backward_levels = 1,
                    .forward_backward = true,
                    .max_fb_error_px = options_.track_max_fb_error_px};
  track_options_.Check();
  // A refined match is known to a pixel or two: no coarse levels needed, and
  // refine_max_shift_px, not a backward pass, rejects what moved too far.
  refine_options_ = track_options_;
  refine_options_.levels = 1;
  refine_options_.forward_backward = false;
}

void StereoVisualOdometry::Reset() {
  reference_ = FrameData{};
  has_reference_ = false;
}

StereoVoStep StereoVisualOdometry::Process(int64_t id, const cv::Mat& left, const cv::Mat& right,
                                           const std::optional<Rigid3d>& prior) {
  const auto start = Stopwatch::Now();
  StereoVoStep step;
  step.first = !has_reference_;
  if (has_reference_) step.reference_id = reference_.id;
  auto finish = [&](StereoVoStep& s) -> StereoVoStep {
    s.ms_total = MsSince(start);
    return s;
  };
  if (std::optional<std::string> reason = RejectUnusableFrame(left, right)) {
    step.reason = std::move(*reason);
    return finish(step);
  }

  FrameData current = Analyse(left, right, &step);
  current.left = left.clone();  // the caller may reuse its buffer for the next frame
  current.id = id;
  const int stereo_points = static_cast<int>(current.observations.size());
  if (!has_reference_) {
    if (stereo_points < MinStereoPoints()) {
      step.reason = fmt::format("only {} stereo points", stereo_points);
    } else {
      AdoptReference(std::move(current), &step);
    }
    return finish(step);
  }
  if (stereo_points < MinStereoPoints()) {
    step.reason = fmt::format("only {} stereo points (at least {} needed)", stereo_points, MinStereoPoints());
    return finish(step);
  }

  auto t0 = Stopwatch::Now();
  const std::vector<cv::Point2f> predicted = prior ? PredictReferencePoints(*prior) : std::vector<cv::Point2f>{};
  const std::vector<Match> matches = MatchTemporal(current, predicted);
  ReferenceLinks links = RefineMatches(matches, &current);
  if (prior && options_.track_with_prior) step.tracked = TrackFromPrior(predicted, &current, &links);
  const Correspondences correspondences = ReobserveInRight(links, current, right);
  step.temporal_matches = static_cast<int>(correspondences.reference.size());
  step.ms_temporal = MsSince(t0);

  EstimateMotion(correspondences, &step);
  // Also after a failed step: the frame is good, the motion to it unknown.
  AdoptReference(std::move(current), &step);
  return finish(step);
}

// A frame that cannot be measured is reported and never becomes the
// reference, so the next good frame is measured against the last good one.
std::optional<std::string> StereoVisualOdometry::RejectUnusableFrame(const cv::Mat& left, const cv::Mat& right) const {
  if (left.empty() || right.empty() || left.type() != CV_8UC1 || right.type() != CV_8UC1 ||
      left.size() != right.size()) {
    return "unreadable frame (expected two 8-bit grey images of one size)";
  }
  // Black, saturated or covered: nothing to measure.
  cv::Scalar mean, stddev;
  cv::meanStdDev(left, mean, stddev);
  if (stddev[0] < options_.min_image_stddev) {
    return fmt::format("black or featureless frame (grey-level spread {:.2f} DN)", stddev[0]);
  }
  // The same image again (a duplicated frame from the logger): a zero
  // motion would be measured, which the rover did not make.
  if (has_reference_ && reference_.left.size() == left.size()) {
    const double mad = cv::norm(left, reference_.left, cv::NORM_L1) / static_cast<double>(left.total());
    if (mad < options_.duplicate_frame_mad) return "duplicated frame (identical to the reference frame)";
  }
  return std::nullopt;
}

StereoVisualOdometry::FrameData StereoVisualOdometry::Analyse(const cv::Mat& left, const cv::Mat& right,
                                                              StereoVoStep* step) const {
  auto t0 = Stopwatch::Now();
  const Features candidates = DetectBucketed(left);
  step->features = candidates.size();
  step->ms_features = MsSince(t0);

  t0 = Stopwatch::Now();
  FrameData frame;
  MatchInRight(candidates, left, right, &frame);
  step->stereo_points = static_cast<int>(frame.observations.size());
  step->ms_stereo = MsSince(t0);
  return frame;
}

// Bucketed before they are described: descriptors are the costly part, and
// most detections fall in a few textured cells that bucketing thins out.
Features StereoVisualOdometry::DetectBucketed(const cv::Mat& left) const {
  const std::vector<Keypoint> detected = extractor_->Detect(left);
  return extractor_->Describe(left,
                              SelectKeypoints(detected, BucketFeatures(detected, left.size(), options_.bucketing)));
}

// Only features seen in both images are kept: a point without a depth
// cannot constrain the 3-D alignment.
void StereoVisualOdometry::MatchInRight(const Features& candidates, const cv::Mat& left, const cv::Mat& right,
                                        FrameData* frame) const {
  std::vector<int> selected;
  if (options_.stereo_matching == StereoMatching::kCorrelation) {
    std::vector<Eigen::Vector2d> points;
    points.reserve(candidates.keypoints.size());
    for (const Keypoint& k : candidates.keypoints) points.emplace_back(k.pt.x, k.pt.y);
    const std::vector<StereoCorrespondence> c = MatchSparseStereo(left, right, points, options_.correlation);
    for (size_t i = 0; i < c.size(); ++i) {
      if (!c[i].valid) continue;
      selected.push_back(static_cast<int>(i));
      frame->observations.push_back({c[i].left.x(), c[i].left.y(), c[i].right.x(), c[i].right.y()});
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
      frame->observations.push_back({l.x, l.y, r.x, r.y});
    }
  }
  frame->features = SelectFeatures(candidates, selected);
}

// Where the prior puts each reference point in the current left image, to
// search for it there; NaN where the point has no depth or falls behind the
// camera.
std::vector<cv::Point2f> StereoVisualOdometry::PredictReferencePoints(const Rigid3d& prior) const {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<cv::Point2f> predicted(reference_.observations.size(), cv::Point2f(nan, nan));
  const Rigid3d cur_from_ref = prior.Inverse();
  for (size_t i = 0; i < predicted.size(); ++i) {
    const TriangulatedPoint p = Triangulate(geometry_, reference_.observations[i], options_.step.triangulation);
    if (!p.ok()) continue;
    const Eigen::Vector3d p_in_cur = cur_from_ref * p.point;
    if (p_in_cur.z() <= 1e-3) continue;
    const StereoObservation o = ProjectToStereo(geometry_, p_in_cur);
    predicted[i] = {static_cast<float>(o.u_left), static_cast<float>(o.v_left)};
  }
  return predicted;
}

// Reference features to current ones by descriptor; within prior_radius_px
// of the prediction when there is one (fewer wrong matches over repeated
// texture, and faster), else over the whole image.
std::vector<Match> StereoVisualOdometry::MatchTemporal(const FrameData& current,
                                                       const std::vector<cv::Point2f>& predicted) const {
  if (predicted.empty()) return MatchDescriptors(reference_.features, current.features, options_.temporal_match);
  return MatchWithPrior(reference_.features, current.features, predicted, options_.prior_radius_px,
                        options_.temporal_match);
}

// Detector positions repeat to a few tenths of a pixel between frames; the
// reference patch tracked from the matched keypoint lands on the same scene
// point to a few hundredths, which is what the motion's accuracy rests on.
// A refined point is found again in the right image (ReobserveInRight);
// without refinement a match keeps the current feature's own observation.
StereoVisualOdometry::ReferenceLinks StereoVisualOdometry::RefineMatches(const std::vector<Match>& matches,
                                                                         FrameData* current) {
  const size_t nref = reference_.observations.size();
  ReferenceLinks links{std::vector<int>(nref, -1), std::vector<cv::Point2f>(nref, cv::Point2f(-1.0f, -1.0f))};
  if (!options_.refine_temporal || matches.empty()) {
    for (const Match& m : matches) links.feature[static_cast<size_t>(m.query)] = m.train;
    return links;
  }
  std::vector<cv::Point2f> from, matched;
  for (const Match& m : matches) {
    const StereoObservation& a = reference_.observations[static_cast<size_t>(m.query)];
    const StereoObservation& b = current->observations[static_cast<size_t>(m.train)];
    from.emplace_back(static_cast<float>(a.u_left), static_cast<float>(a.v_left));
    matched.emplace_back(static_cast<float>(b.u_left), static_cast<float>(b.v_left));
  }
  const std::vector<LkTrack> refined =
      TrackPoints(PyramidOf(&reference_), PyramidOf(current), from, matched, refine_options_);
  const float max_shift2 = options_.refine_max_shift_px * options_.refine_max_shift_px;
  for (size_t i = 0; i < matches.size(); ++i) {
    const float dx = refined[i].point.x - matched[i].x, dy = refined[i].point.y - matched[i].y;
    if (!refined[i].ok || !(dx * dx + dy * dy <= max_shift2)) continue;
    links.left_pixel[static_cast<size_t>(matches[i].query)] = refined[i].point;
  }
  return links;
}

// Detectors repeat only part of their keypoints over a long step; tracking
// every remaining reference point from its predicted position adds far more
// correspondences, and the forward-backward check (Kalal et al., ICPR 2010)
// drops the tracks that drifted. Points whose window would leave the image
// are not tracked: LK would fit the border. Returns how many were added.
int StereoVisualOdometry::TrackFromPrior(const std::vector<cv::Point2f>& predicted, FrameData* current,
                                         ReferenceLinks* links) {
  const cv::Mat& image = current->left;
  const float margin = 0.5f * static_cast<float>(options_.refine_window_px);
  const auto outside = [&](const cv::Point2f& p) {
    return p.x < margin || p.y < margin || p.x > image.cols - 1 - margin || p.y > image.rows - 1 - margin;
  };
  std::vector<cv::Point2f> from, guess;
  std::vector<size_t> which;
  for (size_t i = 0; i < predicted.size(); ++i) {
    if (links->left_pixel[i].x >= 0.0f || links->feature[i] >= 0 || !std::isfinite(predicted[i].x)) continue;
    if (outside(predicted[i])) continue;
    const StereoObservation& a = reference_.observations[i];
    from.emplace_back(static_cast<float>(a.u_left), static_cast<float>(a.v_left));
    guess.push_back(predicted[i]);
    which.push_back(i);
  }
  if (from.empty()) return 0;
  const std::vector<LkTrack> tracks =
      TrackPoints(PyramidOf(&reference_), PyramidOf(current), from, guess, track_options_);
  int tracked = 0;
  for (size_t j = 0; j < tracks.size(); ++j) {
    if (!tracks[j].ok || outside(tracks[j].point)) continue;
    links->left_pixel[which[j]] = tracks[j].point;
    ++tracked;
  }
  return tracked;
}

// A refined or tracked position is a new left observation; its right one
// is searched along the row as for a new feature, so both halves of the
// current observation come from this frame's images.
StereoVisualOdometry::Correspondences StereoVisualOdometry::ReobserveInRight(const ReferenceLinks& links,
                                                                             const FrameData& current,
                                                                             const cv::Mat& right) const {
  Correspondences out;
  std::vector<Eigen::Vector2d> points;
  std::vector<size_t> which;
  for (size_t i = 0; i < links.feature.size(); ++i) {
    if (links.feature[i] >= 0) {
      out.reference.push_back(reference_.observations[i]);
      out.current.push_back(current.observations[static_cast<size_t>(links.feature[i])]);
    } else if (links.left_pixel[i].x >= 0.0f) {
      points.emplace_back(links.left_pixel[i].x, links.left_pixel[i].y);
      which.push_back(i);
    }
  }
  const std::vector<StereoCorrespondence> c = MatchSparseStereo(current.left, right, points, options_.correlation);
  for (size_t j = 0; j < c.size(); ++j) {
    if (!c[j].valid) continue;
    out.reference.push_back(reference_.observations[which[j]]);
    out.current.push_back({c[j].left.x(), c[j].left.y(), c[j].right.x(), c[j].right.y()});
  }
  return out;
}

void StereoVisualOdometry::EstimateMotion(const Correspondences& correspondences, StereoVoStep* step) const {
  const auto t0 = Stopwatch::Now();
  const StereoStepResult r = EstimateStereoStep(geometry_, correspondences.reference, correspondences.current,
                                                options_.step);
  step->ms_motion = MsSince(t0);
  step->ok = r.motion.success;
  if (step->ok) {
    step->motion = r.motion.cam1_from_cam2;
    step->covariance = r.motion.covariance;
    step->inliers = r.motion.inliers;
    step->rms_error_m = r.motion.rms_error_m;
    step->chi2_per_dof = r.motion.chi2_per_dof;
  } else {
    step->reason = r.motion.failure_reason;
  }
}

// Only a frame with enough stereo points can be measured against; the
// caller checks that.
void StereoVisualOdometry::AdoptReference(FrameData current, StereoVoStep* step) {
  reference_ = std::move(current);
  has_reference_ = true;
  step->became_reference = true;
}

// Built once per image: a frame is tracked into as the current frame and
// from as the next step's reference, and keeps its pyramid in between.
const LkPyramid& StereoVisualOdometry::PyramidOf(FrameData* frame) const {
  if (frame->pyramid.empty()) frame->pyramid = BuildLkPyramid(frame->left, track_options_);
  return frame->pyramid;
}

}  // namespace traverse
