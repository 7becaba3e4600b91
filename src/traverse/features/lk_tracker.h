// Pyramidal Lucas–Kanade point tracking (Bouguet, "Pyramidal implementation
// of the Lucas Kanade feature tracker", Intel 2000; OpenCV's
// cv::calcOpticalFlowPyrLK) with the forward–backward check of Kalal,
// Mikolajczyk & Matas, "Forward-backward error: automatic detection of
// tracking failures", ICPR 2010: a point is tracked into the next image, the
// answer is tracked back, and the track is kept only when it lands where it
// started. Used by the stereo VO (refining descriptor matches, tracking
// reference points from the motion prior) and meant for the target and
// landmark trackers.
//
//   LkTrackerOptions options{.window_px = 9, .levels = 3, .max_fb_error_px = 0.3f};
//   LkPyramid a = BuildLkPyramid(image_a, options);   // once per image, reusable
//   LkPyramid b = BuildLkPyramid(image_b, options);
//   std::vector<LkTrack> t = TrackPoints(a, b, points_in_a, guesses_in_b, options);
//   if (t[i].ok) use(t[i].point);                      // passed the forward-backward check
//
//   // Refining a position already known to a pixel or two: no coarse levels,
//   // no backward pass (the same pyramids serve).
//   LkTrackerOptions refine = options;
//   refine.levels = 1;
//   refine.forward_backward = false;
//   std::vector<LkTrack> r = TrackPoints(a, b, points_in_a, matched_in_b, refine);
//
// Why each image's pyramid is built once: cv::buildOpticalFlowPyramid also
// stores the Scharr derivatives of every level, which costs as much as
// tracking a few hundred points; a frame is tracked from (as the reference)
// and into (as the current frame), so the VO keeps the pyramid with the frame.
#pragma once

#include <limits>
#include <vector>

#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

namespace traverse {

struct LkTrackerOptions {
  // Side of the square window whose intensities are matched [px], odd, >= 3.
  // The window's mean motion stands for its centre's, so on rough ground
  // (parallax inside the window) smaller is more exact, larger more robust.
  int window_px = 9;
  // Pyramid levels above the base (0: the base only, <= 8): pyramids are
  // built with this many, and the forward pass starts at the coarsest. Each
  // level doubles the motion reachable from the initial guess (about
  // window_px / 2 · 2^levels px).
  int levels = 3;
  // Backward pass of the forward-backward check: coarsest level (<= levels).
  // It starts at the original point, where a good track returns, so it needs
  // no coarse levels: 1 lets it move a few pixels, and no farther.
  int backward_levels = 1;
  bool forward_backward = true;  // run the backward pass and the check
  // A track is kept when tracking it back lands within this distance of its
  // start [px] (> 0); Kalal et al. use the median of all tracks, a fixed
  // bound suits points whose accuracy the caller relies on.
  float max_fb_error_px = 0.3f;
  int max_iterations = 30;              // Gauss-Newton iterations per level (>= 1)
  double epsilon = 0.001;               // stop when an update is shorter [px] (>= 0)
  // Minimum eigenvalue of the window's 2x2 gradient matrix divided by the
  // window's pixel count (cv::calcOpticalFlowPyrLK's minEigThreshold, in its
  // units): flatter windows (no texture, or one edge only, where the motion
  // along the edge is unknown) are not tracked.
  double min_eigen_threshold = 1e-3;

  void Check() const;  // throws OptionError("LkTrackerOptions", field, ...)
};

// An image's LK pyramid: each level with OpenCV's border and interleaved
// derivatives, as cv::buildOpticalFlowPyramid makes it for this window.
class LkPyramid {
 public:
  LkPyramid() = default;
  bool empty() const { return levels_.empty(); }
  int levels() const { return max_level_; }  // levels above the base
  int window_px() const { return window_px_; }
  cv::Size image_size() const { return empty() ? cv::Size() : levels_.front().size(); }
  const std::vector<cv::Mat>& mats() const { return levels_; }  // as OpenCV takes it

 private:
  friend LkPyramid BuildLkPyramid(const cv::Mat& image, const LkTrackerOptions& options);
  std::vector<cv::Mat> levels_;
  int max_level_ = 0;
  int window_px_ = 0;
};

// The pyramid of an 8-bit single-channel image for options.window_px with
// options.levels levels above the base (fewer when the image is too small to
// halve that often). Checks the options.
LkPyramid BuildLkPyramid(const cv::Mat& image, const LkTrackerOptions& options);

struct LkTrack {
  // Where the point went in the `to` image [px] (OpenCV's pixel-centre
  // convention, feature.h); the forward pass's answer, also when !ok.
  cv::Point2f point;
  // The forward pass converged inside the image on a textured window and,
  // with forward_backward, the backward pass did too and returned within
  // max_fb_error_px.
  bool ok = false;
  // Distance from the start to where the backward pass returned [px]; NaN
  // when not checked or when a pass failed.
  float fb_error_px = std::numeric_limits<float>::quiet_NaN();
};

// Tracks from_points (in the image of `from`) into the image of `to`, each
// starting at its initial guess (a prediction, or the point itself). Both
// pyramids must be built with options.window_px, and from_points and
// initial_guesses have one entry per point (checked). Each pass starts at its
// level or at the pyramids' coarsest, whichever is finer. One LkTrack per
// point, in order.
std::vector<LkTrack> TrackPoints(const LkPyramid& from, const LkPyramid& to,
                                 const std::vector<cv::Point2f>& from_points,
                                 const std::vector<cv::Point2f>& initial_guesses, const LkTrackerOptions& options);

}  // namespace traverse
