// Stereo visual odometry from images, as flown on Mars rovers (Maimone,
// Cheng & Matthies, "Two years of visual odometry on the Mars Exploration
// Rovers", JFR 24(3), 2007; Matthies & Shafer, "Error modeling in stereo
// navigation", IEEE J. Robotics & Automation 3(3), 1987):
//
//   1. features in the rectified left image (SURF by default; SIFT or ORB),
//      bucketed so they spread over the image, and only the kept ones
//      described;
//   2. stereo: each feature found in the right image along its epipolar row
//      (ZNCC search over the disparity range, left-right check, sub-pixel
//      refinement; stereo/sparse_stereo.h), or by descriptor matching within
//      the epipolar band (`stereo_matching = StereoMatching::kDescriptor`);
//   3. temporal: the previous frame's stereo features matched to the
//      current ones by descriptor (ratio test, mutual check), within a radius
//      of where the motion prior puts them when one is given; each match
//      refined by tracking the reference patch (pyramidal Lucas-Kanade,
//      features/lk_tracker.h), and with a prior every other reference point
//      tracked from its predicted position under a forward-backward check;
//      tracked points are found again in the right image;
//   4. the step: triangulation with a 3x3 covariance per point, RANSAC on
//      3-D-3-D correspondences with the 3-point solver, and the
//      maximum-likelihood alignment weighted by each point's inverse
//      covariance (odometry/motion_estimation.h), with its 6x6 covariance.
//
//   StereoVisualOdometry vo(rectified_geometry, StereoVoOptions{});
//   StereoVoStep first = vo.Process(0, left0, right0);         // no motion yet
//   StereoVoStep step  = vo.Process(1, left1, right1, prior);  // ref_from_cur prior, optional
//   if (step.ok) cam0_from_cam1 = step.motion;                  // step.reference_id == 0
//
// Frames: every motion is ref_from_cur of the rectified left camera
// (x right, y down, z forward): p_ref = motion * p_cur, where the reference
// is the last frame that was analysed successfully (step.reference_id;
// normally the previous frame). Images must already be rectified
// (RectifiedStereo::RectifyImages) and 8-bit grey.
//
// A step that cannot be estimated (too few features, stereo points or
// inliers; a black or duplicated frame) is reported with ok = false and a
// reason; the caller falls back (odometry/vo_runner.h). A frame that has
// enough stereo points becomes the reference for the next step even when
// its own step failed; a black or duplicated frame never does, so the next
// good frame is measured against the last good one.
#pragma once

#include <algorithm>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>

#include "traverse/features/feature.h"
#include "traverse/features/lk_tracker.h"
#include "traverse/features/matching.h"
#include "traverse/geometry/rigid3.h"
#include "traverse/odometry/motion_estimation.h"
#include "traverse/stereo/sparse_stereo.h"
#include "traverse/stereo/triangulation.h"
#include "traverse/util/options.h"

namespace traverse {

// The feature detector and descriptor; kFeatureDetectorNames gives each
// its --features name, which is also MakeFeatureExtractor's name for it.
enum class FeatureDetector { kUprightSurf, kSurf, kSift, kOrb };
inline const EnumNames<FeatureDetector> kFeatureDetectorNames = {{"usurf", FeatureDetector::kUprightSurf},
                                                                 {"surf", FeatureDetector::kSurf},
                                                                 {"sift", FeatureDetector::kSift},
                                                                 {"orb", FeatureDetector::kOrb}};

// How left features are found in the right image.
enum class StereoMatching { kCorrelation, kDescriptor };
inline const EnumNames<StereoMatching> kStereoMatchingNames = {{"correlation", StereoMatching::kCorrelation},
                                                               {"descriptor", StereoMatching::kDescriptor}};

struct StereoVoOptions {
  // usurf: upright SURF, the default; a rover's camera rolls little between
  // frames, and skipping the orientation saves about 3 ms per frame.
  FeatureDetector detector = FeatureDetector::kUprightSurf;  // usurf | surf | sift | orb
  FeatureOptions features;                 // per-detector settings
  BucketingOptions bucketing{.cell_width = 48, .cell_height = 48, .max_per_cell = 6};
  StereoMatching stereo_matching = StereoMatching::kCorrelation;  // correlation | descriptor
  // For stereo_matching = correlation: 7 × 7 windows with the disparity's
  // row gradient estimated. The window's mean surface stands for its centre;
  // on rough ground that offset grows with the window, and it changes
  // between frames as the ground nears: on the simulated mock-rover
  // traverse 11 × 11 windows drift 1.7 %, 7 × 7 0.6 % (docs/odometry.md).
  SparseStereoOptions correlation{.window_radius = 3};
  float stereo_max_row_difference_px = 1.5f;    // for stereo_matching = descriptor
  MatchOptions stereo_descriptor_match{.max_ratio = 0.9f};
  MatchOptions temporal_match{.max_ratio = 0.8f};
  // Search radius around the motion prior's prediction [px]; without a
  // prior the whole image is searched.
  float prior_radius_px = 40.0f;
  // Refine each temporal match by tracking the reference feature's patch
  // into the current left image (pyramidal Lucas-Kanade started at the
  // matched keypoint), then find the refined point again in the current
  // right image. Detector positions repeat to a few tenths of a pixel
  // between frames; the tracked patch lands on the same scene point to a
  // few hundredths, which is what the motion's accuracy rests on.
  bool refine_temporal = true;
  // With a motion prior, track every reference stereo point into the
  // current image by pyramidal Lucas-Kanade started at its predicted
  // position, kept when tracking back lands within track_max_fb_error_px of
  // where it started (Kalal et al., forward-backward error, ICPR 2010), and
  // add the tracks to the descriptor matches: far more correspondences than
  // detector repeatability alone gives over a long step.
  bool track_with_prior = true;
  int track_levels = 3;                  // pyramid levels above the base
  float track_max_fb_error_px = 0.3f;
  // LK window side [px], odd. As with the stereo window, the window's mean
  // surface stands for its centre, an offset that grows with the window on
  // rough ground: on the mock-rover traverse windows of 15, 11, 9 and 7 px
  // drift 1.15, 0.57, 0.14 and 0.46 % (docs/odometry.md).
  int refine_window_px = 9;
  float refine_max_shift_px = 2.0f;  // tracked point farther than this from the matched keypoint: dropped
  StereoStepOptions step;
  // A frame whose grey-level standard deviation is below this is "black"
  // (or saturated, or a lens cap): the step fails without matching [DN].
  double min_image_stddev = 2.0;
  // Mean absolute difference below which two frames are the same image
  // (a duplicated frame) [DN].
  double duplicate_frame_mad = 0.05;

  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("StereoVoOptions", field, ...)
};

// What one call to Process() did.
struct StereoVoStep {
  bool ok = false;          // a motion was estimated
  bool first = false;       // no reference frame yet: nothing to estimate
  std::string reason;       // why not, when !ok and !first
  int64_t reference_id = -1;  // the frame `motion` is relative to (-1: none)
  bool became_reference = false;  // this frame is the reference for the next step
  Rigid3d motion;           // ref_from_cur (rectified left camera), when ok
  Matrix6d covariance = Matrix6d::Zero();  // of motion: left perturbation (ρ, φ) in the reference frame
  int features = 0;         // detected in the left image (after bucketing)
  int stereo_points = 0;    // of those, matched in the right image
  int temporal_matches = 0; // matched to the reference frame's stereo points (descriptor + tracked)
  int tracked = 0;          // of the reference points, found by tracking from the prior
  int inliers = 0;
  double rms_error_m = 0.0;
  double chi2_per_dof = 0.0;
  double ms_features = 0.0, ms_stereo = 0.0, ms_temporal = 0.0, ms_motion = 0.0, ms_total = 0.0;
  nlohmann::json ToJson() const;
};

class StereoVisualOdometry {
 public:
  StereoVisualOdometry(const RectifiedGeometry& geometry, const StereoVoOptions& options);

  // Adds rectified stereo frame `id`. `prior` (ref_from_cur), when given,
  // restricts the temporal search; it is never returned as the motion.
  StereoVoStep Process(int64_t id, const cv::Mat& left, const cv::Mat& right,
                       const std::optional<Rigid3d>& prior = std::nullopt);
  // Forgets the reference frame (the next Process() starts anew).
  void Reset();
  bool has_reference() const { return has_reference_; }
  int64_t reference_id() const { return has_reference_ ? reference_.id : -1; }
  const RectifiedGeometry& geometry() const { return geometry_; }

 private:
  struct FrameData {
    Features features;                          // stereo-matched left features only
    std::vector<StereoObservation> observations;  // one per feature
    cv::Mat left;                               // for the duplicate test and tracking
    LkPyramid pyramid;                          // of `left`, built on first use
    int64_t id = -1;
  };
  // Where each reference point lies in the current frame, by index of the
  // reference point: a current feature (whose own stereo observation
  // serves), or a position in the current left image still to be found in
  // the right image; at most one of the two.
  struct ReferenceLinks {
    std::vector<int> feature;             // current feature index; -1: none
    std::vector<cv::Point2f> left_pixel;  // x < 0: none
  };
  // Matching 3-D observations of the reference and the current frame.
  struct Correspondences {
    std::vector<StereoObservation> reference, current;
  };

  // The steps of Process(), in order.
  std::optional<std::string> RejectUnusableFrame(const cv::Mat& left, const cv::Mat& right) const;
  FrameData Analyse(const cv::Mat& left, const cv::Mat& right, StereoVoStep* step) const;
  Features DetectBucketed(const cv::Mat& left) const;
  void MatchInRight(const Features& candidates, const cv::Mat& left, const cv::Mat& right, FrameData* frame) const;
  std::vector<cv::Point2f> PredictReferencePoints(const Rigid3d& prior) const;
  std::vector<Match> MatchTemporal(const FrameData& current, const std::vector<cv::Point2f>& predicted) const;
  ReferenceLinks RefineMatches(const std::vector<Match>& matches, FrameData* current);
  int TrackFromPrior(const std::vector<cv::Point2f>& predicted, FrameData* current, ReferenceLinks* links);
  Correspondences ReobserveInRight(const ReferenceLinks& links, const FrameData& current, const cv::Mat& right) const;
  void EstimateMotion(const Correspondences& correspondences, StereoVoStep* step) const;
  void AdoptReference(FrameData current, StereoVoStep* step);

  const LkPyramid& PyramidOf(FrameData* frame) const;
  int MinStereoPoints() const { return std::max(options_.step.motion.min_inliers, 3); }

  RectifiedGeometry geometry_;
  StereoVoOptions options_;
  std::unique_ptr<FeatureExtractor> extractor_;
  // Tracking from the motion prior (built with its levels, which the
  // pyramids are made for) and the refinement of descriptor matches.
  LkTrackerOptions track_options_, refine_options_;
  FrameData reference_;
  bool has_reference_ = false;
};

}  // namespace traverse
