// Visual target tracking for single-command instrument placement: a point
// designated in the left image of a stereo pair is followed, image by image,
// while the rover drives to it in ~25 cm steps (Nesnas, Bajracharya, Madison
// et al., "Visual target tracking for rover-based planetary exploration",
// IEEE Aerospace Conference 2004).
//
//   TargetTracker tracker(geometry, options);             // rectified stereo geometry
//   TargetState s = tracker.Designate(left0, right0, {412.3, 233.8});  // throws Error: sky, no texture, ...
//   for each later pair:
//     Rigid3d cur_from_prev = ...;   // rectified-left camera motion from the rover's estimate + mast angles
//     TargetState s = tracker.Update(left, right, cur_from_prev);
//     if (s.status == TargetStatus::kLost) break;        // left the view: never invented afterwards
//
// Per step:
//  1. Prediction. The last 3D position is carried into the new camera frame
//     by the motion estimate and projected; the range change predicts the
//     template's growth (the warp's scale).
//  2. Coarse search. The largest original template, warped by the predicted
//     affine map and sampled from the pyramid level of matching scale, is
//     correlated (normalised cross-correlation) over a window around the
//     prediction. No peak above min_ncc: the prediction stands (fallback
//     "prediction").
//  3. Affine refinement. Affine Lucas–Kanade in its inverse compositional
//     form (Baker & Matthews, "Lucas-Kanade 20 years on", IJCV 2004) aligns
//     templates of several sizes, all cut once from the ORIGINAL designation
//     image, largest first (the coarse match), then smaller ones (accuracy);
//     matching the original, never the last image, keeps the track from
//     drifting. A level that does not converge, correlates below
//     min_affine_ncc or jumps away keeps the previous level's result
//     (fallback "affine level K"); levels a coarse match leaves
//     unconfirmed are tried again from the prediction (the path confirming
//     more levels wins: a look-alike peak a few pixels off draws them away);
//     a coarse peak no level confirms is trusted only within
//     search_radius_px of the prediction (else fallback "coarse match
//     unconfirmed": the prediction stands).
//  3a. 3D refinement (refine_3d). Stereo triangulates the target's
//     neighbourhood in this image (on the pyramid level of matching scale,
//     each point re-matched at full resolution), and the 6-DoF pose between
//     this camera and the designation camera is the one under which those
//     points' intensities best match the ORIGINAL image (Levenberg–Marquardt
//     on a Huber cost with gain and offset; points the designation camera
//     could not see, by its own stereo, are left out; the rotation's prior
//     is the motion estimate, the translation starts where the affine result
//     puts the target). The tracked pixel is then the one whose surface
//     point that pose maps onto the designated pixel (from a full-resolution
//     stereo grid around it). Unlike an affine map of the image, this
//     follows a curved face that turns from side-on to seen from above. Not
//     converged, below refine_min_ncc or more than refine_max_shift_px
//     (pyramid-level px) from its start: again from the prediction, and
//     failing that the affine result stands (fallback "3d refinement").
//  4. Stereo verification. The tracked point is matched along its row in
//     the right image (NCC, sub-pixel) and triangulated; a 3D point farther
//     from the prediction than its error bound, or no match, keeps the
//     predicted range along the tracked pixel's ray (fallback "stereo").
//
// All pixel coordinates are in the rectified left image (OpenCV convention:
// the centre of pixel (0, 0) is (0, 0)); 3D points in the rectified left
// camera frame (x right, y down, z forward), metres.
#pragma once

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "traverse/geometry/rigid3.h"
#include "traverse/stereo/triangulation.h"

namespace traverse {

struct TargetTrackerOptions {
  // Sides of the original templates [px], odd, >= 7, strictly decreasing:
  // the first is the coarse match, the last sets the accuracy.
  std::vector<int> template_sizes_px = {41, 25, 15};
  // Half-size of the NCC search window around the prediction [px of the
  // full-resolution image], >= 1 (it widens to the prediction's error
  // bound); also how far from the prediction a coarse peak no affine level
  // confirms may lie.
  int search_radius_px = 48;
  // Accept the coarse NCC peak from this score, in (-1, 1).
  double min_ncc = 0.5;
  // An affine level is kept when its final NCC reaches this, in (-1, 1).
  double min_affine_ncc = 0.6;
  // An affine level may move the point at most this far from where it
  // started [px of the pyramid level it runs on], > 0.
  double max_affine_shift_px = 4.0;
  int affine_iterations = 40;       // per level, >= 1
  double affine_epsilon_px = 1e-3;  // stop when the update moves the template's corners less [px], > 0
  // The recent template: the largest side [px] of the patch cut from the
  // last tracked image (0: none; it grows with the target from 9 px), odd,
  // >= 7; its result is kept when it lies within
  // recent_bound_px · max(1, scale) of the original templates' (> 0).
  int recent_template_px = 0;
  double recent_bound_px = 2.0;
  // Designation: the largest template's intensity standard deviation must
  // reach this [DN] (a textureless patch cannot be tracked), > 0.
  double min_texture_dn = 3.0;
  // Stereo: window side [px] (odd, >= 5), minimum NCC of the match and
  // the range of depths searched at designation [m].
  int stereo_window_px = 11;
  double min_stereo_ncc = 0.7;
  double min_range_m = 0.3;
  double max_range_m = 60.0;
  // Template pixels count in the affine fit when their own stereo disparity
  // is within this fraction of the designated point's (at least 0.5 px):
  // the target's surface, not the ground before or behind it, in (0, 1).
  double surface_depth_tolerance = 0.05;
  // The error bound of the predicted 3D position: abs + rel · range [m];
  // a stereo point within verify_sigmas of it confirms the track.
  double prediction_error_abs_m = 0.05;
  double prediction_error_rel = 0.03;
  double verify_sigmas = 3.0;
  // 3D refinement (after the affine levels): the target's neighbourhood in
  // this image, triangulated by stereo on the pyramid level of matching
  // scale, is aligned photometrically with the ORIGINAL image over the 6-DoF
  // pose between the two cameras, and the designated pixel carried through
  // that 3D mapping; the curved, tilting surface an affine map cannot follow.
  bool refine_3d = true;
  // At most this many points in the alignment (a grid of the level's
  // pixels), >= 50.
  int refine_points = 900;
  // The prior on the rotation between the designation and this camera
  // from the motion estimate [rad], > 0: a small patch barely separates a
  // rotation from a sideways translation.
  double refine_rotation_sigma_rad = 0.03;
  // The refined pixel may lie at most this many pixels of the pyramid level
  // from the affine result (> 0), and the alignment's final NCC must reach
  // refine_min_ncc, in (-1, 1): lower than min_affine_ncc, as it compares
  // the far side-on view with a close one from above.
  double refine_max_shift_px = 4.0;
  double refine_min_ncc = 0.5;
  // Throws OptionError("TargetTrackerOptions", field, expectation).
  void Check() const;
};

enum class TargetStatus {
  kTracked,    // image match (possibly with affine or stereo fallbacks)
  kPredicted,  // no image match: the prediction stands
  kLost,       // out of the image (or behind the camera): lost from here on
};
const char* TargetStatusName(TargetStatus status);

struct TargetState {
  TargetStatus status = TargetStatus::kTracked;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();     // rectified left image
  Eigen::Vector3d point = Eigen::Vector3d::Zero();     // rectified left camera frame [m]
  Eigen::Vector2d predicted = Eigen::Vector2d::Zero();  // the motion prediction's pixel
  bool stereo_ok = false;  // point from this step's stereo match (else the predicted range)
  double ncc = 0.0;         // coarse NCC peak (NaN when the search was not run)
  double affine_ncc = 0.0;  // NCC of the last accepted affine level
  double recent_ncc = std::numeric_limits<double>::quiet_NaN();  // NCC of the recent template (NaN: not used)
  int affine_levels = 0;    // affine levels accepted (of template_sizes_px)
  double scale = 1.0;       // image px per original template px
  // The template outline in the image: the largest template's corners
  // through the current warp (for overlays).
  std::vector<Eigen::Vector2d> outline;
  // Fallbacks used in this step, e.g. {"affine level 3", "stereo"}; empty
  // when every stage succeeded.
  std::vector<std::string> fallbacks;
};

class TargetTracker {
 public:
  // Throws on invalid geometry or options.
  TargetTracker(const RectifiedGeometry& geometry, const TargetTrackerOptions& options = {});

  // Designates `pixel` of the rectified left image `left` (8-bit grey, the
  // pair's size): cuts the templates and triangulates the point. Throws
  // Error("--target", "", ...) naming the reason when the point cannot be
  // tracked: outside the image (or too close to its border for the
  // templates), a textureless patch (sky, shadow, sand), no stereo match or
  // a disparity outside [min_range_m, max_range_m].
  TargetState Designate(const cv::Mat& left, const cv::Mat& right, const Eigen::Vector2d& pixel);

  // One step: `cur_from_prev` moves points from the previous image's camera
  // frame into this one's (the motion estimate, mast angles included). Once
  // lost, every later call returns kLost with the last prediction.
  TargetState Update(const cv::Mat& left, const cv::Mat& right, const Rigid3d& cur_from_prev);

  const TargetState& state() const { return state_; }
  bool designated() const { return !templates_.empty(); }
  const RectifiedGeometry& geometry() const { return geometry_; }

  // Stereo match of `pixel` of `left` along its row of `right` within
  // disparities [d_min, d_max] (stereo_window_px, min_stereo_ncc); the
  // triangulated point or nothing (no match above min_stereo_ncc, or the
  // window leaves an image).
  std::optional<Eigen::Vector3d> StereoPoint(const cv::Mat& left, const cv::Mat& right, const Eigen::Vector2d& pixel,
                                             double d_min, double d_max, double* score = nullptr) const;
  Eigen::Vector2d Project(const Eigen::Vector3d& p) const;

 private:
  struct Template;
  // Cuts a size × size template centred on `pixel` of `image` (CV_32F),
  // weighted by `mask` (offsets within ±mask_half) when given; false when it
  // leaves the image or has no structure.
  static bool BuildTemplate(const cv::Mat& image, const Eigen::Vector2d& pixel, int size,
                            const std::vector<float>* mask, int mask_half, Template* out);
  // StereoPoint with a window of `window_px` and a minimum score `min_ncc`.
  std::optional<Eigen::Vector3d> StereoMatch(const cv::Mat& left, const cv::Mat& right, const Eigen::Vector2d& pixel,
                                             double d_min, double d_max, int window_px, double min_ncc,
                                             double* score) const;
  // 8-bit image -> CV_32F pyramid, halved per level down to 64 px.
  static void BuildPyramid(const cv::Mat& image, std::vector<cv::Mat>* pyramid);
  // 1 for the offsets within ±half of `pixel` whose stereo disparity is
  // within the surface tolerance of d0, else 0 (all 1 when few are).
  std::vector<float> SurfaceMask(const cv::Mat& left, const cv::Mat& right, const Eigen::Vector2d& pixel, int half,
                                 double d0) const;
  bool AlignLevel(const Template& t, const cv::Mat& image, Eigen::Matrix<double, 2, 3>* warp, double* ncc) const;
  // The 3D refinement of `pixel` (full resolution) on pyramid level `level`
  // (`range_m`: the predicted range; `scale`: image px per original px at
  // the target; `motion_from_orig`: the motion estimate from the
  // designation camera's frame into this one, whose rotation is the prior).
  // Nothing when too few points triangulate or the alignment does not
  // converge.
  struct Refined {
    Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
    double ncc = 0.0;  // of the aligned intensities, robust weights
  };
  std::optional<Refined> Refine3d(const Eigen::Vector2d& pixel, double range_m, double scale, int level,
                                  const Rigid3d& motion_from_orig) const;
  double PredictionBound(const Eigen::Vector3d& p) const;

  RectifiedGeometry geometry_;
  TargetTrackerOptions options_;
  std::vector<Template> templates_;  // by decreasing size
  // Warp of the original image's template coordinates (relative to the
  // designated pixel) into the current full-resolution image.
  Eigen::Matrix<double, 2, 3> warp_ = Eigen::Matrix<double, 2, 3>::Zero();
  std::vector<cv::Mat> pyramid_;        // current left image, CV_32F, halved per level
  std::vector<cv::Mat> right_pyramid_;  // current right image, as pyramid_ (3D refinement only)
  cv::Mat original_gx_, original_gy_;   // central-difference gradients of original_
  // Disparities of the designation image within ±original_disparity_half_
  // of the designated pixel (NaN: no match).
  cv::Mat original_disparity_;
  int original_disparity_half_ = 0;
  Eigen::Vector3d origin_point_ = Eigen::Vector3d::Zero();  // the designated point, designation camera frame
  // The designation camera's frame in the current one by the chain of
  // motion estimates (the 3D refinement's start and rotation prior).
  Rigid3d motion_from_orig_;
  cv::Mat original_;          // designation image, CV_32F
  cv::Mat previous_;          // the last tracked image, CV_32F
  Eigen::Vector2d previous_pixel_ = Eigen::Vector2d::Zero();
  std::vector<float> previous_mask_;
  Eigen::Vector2d origin_ = Eigen::Vector2d::Zero();  // designated pixel
  TargetState state_;
  bool lost_ = false;

 public:
  ~TargetTracker();
  TargetTracker(TargetTracker&&) noexcept;
  TargetTracker& operator=(TargetTracker&&) noexcept;
};

}  // namespace traverse
