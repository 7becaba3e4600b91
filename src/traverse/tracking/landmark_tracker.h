// Monocular landmark tracking for the low-cost rover style of visual
// servoing (one fixed forward camera, no mast): several landmarks designated
// by pixel in one image are followed independently, image by image, while
// the rover drives toward them (visual_servo.h steers and stops on them).
//
//   LandmarkTracker tracker(options);
//   tracker.Designate(image0, {{301.5, 240.0}, {352.0, 238.5}});  // throws Error naming the landmark
//   for each later image:
//     double scale = range.Scale(last_range_m);   // expected growth D0 / D (visual_servo.h), 1 if unknown
//     const std::vector<LandmarkState>& s = tracker.Update(image, scale);
//     if (s[k].status == LandmarkStatus::kLost) ...  // lost from here on: never invented afterwards
//
// Per landmark and image (one task per landmark, taken in turn by the
// calling thread and num_threads − 1 helpers; the landmarks share nothing,
// so the results do not depend on the thread count):
//  1. The ORIGINAL template (cut once from the designation image, never
//     replaced, so the track cannot drift the way a template updated from
//     the last image does: Matthews, Ishikawa & Baker, "The template update
//     problem", PAMI 2004) is compared with the current image resampled by
//     1 / scale around the landmark's last position plus the caller's
//     shift, or the caller's prediction (UpdateAt) (cv::warpAffine after a
//     Gaussian prefilter against aliasing). Matching a reduced image to the
//     fixed template instead of an enlarged template to the image keeps the
//     cost per update constant while the landmark grows eightfold on an
//     approach, and in reduced pixels a landmark the rover drives straight
//     at hardly moves (its image offset from the principal point grows with
//     the scale), so a small search window suffices.
//  2. Normalised cross-correlation (cv::matchTemplate, TM_CCOEFF_NORMED)
//     over search_radius_px reduced pixels around that position; the
//     peak is refined to sub-pixel by a parabola through it and its two
//     neighbours along each axis, on a window resampled around the
//     estimate until the correction is below 0.02 px (at most three
//     passes): a parabola through a peak sampled at whole pixels is pulled
//     toward the nearest sample by up to ~0.2 px (peak locking), one
//     through a peak on a sample is not.
//  3. A peak below min_ncc, or a template that no longer fits inside the
//     image, makes the landmark kLost from then on.
//
// Pixel coordinates follow OpenCV: the centre of pixel (0, 0) is (0, 0).
#pragma once

#include <memory>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

namespace traverse {

class ThreadPool;

struct LandmarkTrackerOptions {
  // Side of each landmark's template [px of the designation image], odd, in
  // [7, 127]: large enough to be distinctive, small enough to stay on one
  // object (a rock's face) at the designation range.
  int template_px = 17;
  // Half-size of the search window around the last position [px of the
  // image reduced by 1 / scale], in [1, 256]: how far a landmark may move
  // between two updates (plus the caller's shift), in the landmark's own
  // designation-image pixels.
  int search_radius_px = 12;
  // A landmark whose NCC peak falls below this is lost, in (-1, 1).
  double min_ncc = 0.6;
  // Designation: the template's intensity standard deviation must reach
  // this [DN] (a textureless patch cannot be tracked), > 0.
  double min_texture_dn = 3.0;
  // Threads updating the landmarks, the caller's included (one task per
  // landmark); <= 0: the hardware concurrency. The results do not depend
  // on it.
  int num_threads = 1;
  // Throws OptionError("LandmarkTrackerOptions", field, expectation).
  void Check() const;
};

enum class LandmarkStatus {
  kTracked,  // matched in the last image
  kLost,     // below min_ncc or out of the image: lost from then on
};
const char* LandmarkStatusName(LandmarkStatus status);

struct LandmarkState {
  LandmarkStatus status = LandmarkStatus::kTracked;
  // The last tracked position (for a lost landmark: where it was last seen).
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  // The designated pixel (designation image).
  Eigen::Vector2d designated = Eigen::Vector2d::Zero();
  // NCC peak of the last update (1 at designation; for a lost landmark the
  // score of the update that lost it, NaN if it left the image).
  double ncc = 1.0;
  // Update count (since Designate) of the image that lost it, -1 while tracked.
  int lost_at_update = -1;
};

class LandmarkTracker {
 public:
  // Throws OptionError for invalid options.
  explicit LandmarkTracker(const LandmarkTrackerOptions& options = {});
  ~LandmarkTracker();
  LandmarkTracker(LandmarkTracker&&) noexcept;
  LandmarkTracker& operator=(LandmarkTracker&&) noexcept;

  // Designates `pixels` of `image` (8-bit grey), at least one, replacing
  // any earlier designation (which stands if this one fails). Throws
  // Error("--landmarks", "landmark K", ...) (K from 1, in the order given)
  // when a landmark cannot be tracked: outside the image, too close to its
  // border for the template, or a textureless patch (sky, shadow, sand).
  const std::vector<LandmarkState>& Designate(const cv::Mat& image, const std::vector<Eigen::Vector2d>& pixels);

  // One image (8-bit grey, the designation image's size). `scale` is the
  // landmarks' expected size relative to the designation image (image px
  // per template px, e.g. D0 / D from the range estimate), in [0.1, 20];
  // `shift_px` the image motion the caller expects since the last image
  // from its own command (e.g. (-fx·tan α, 0) after turning by α toward
  // +u), added to every landmark's last position before the search.
  const std::vector<LandmarkState>& Update(const cv::Mat& image, double scale,
                                           const Eigen::Vector2d& shift_px = Eigen::Vector2d::Zero());
  // The same with one predicted pixel per landmark (in designation order;
  // a lost landmark's is not used), e.g. each last position carried
  // through the camera's measured rotation and expanded about the focus of
  // expansion by the range change: the search is centred there. Throws
  // Error when the count differs from the landmarks'.
  const std::vector<LandmarkState>& UpdateAt(const cv::Mat& image, double scale,
                                             const std::vector<Eigen::Vector2d>& predicted);

  // The image region Update / UpdateAt(image, scale, ...) reads for each landmark
  // still tracked (an empty rect for a lost one), clipped to the image: a
  // caller with a windowed readout needs only these pixels.
  std::vector<cv::Rect> SearchWindows(double scale, const Eigen::Vector2d& shift_px = Eigen::Vector2d::Zero()) const;
  std::vector<cv::Rect> SearchWindowsAt(double scale, const std::vector<Eigen::Vector2d>& predicted) const;

  const std::vector<LandmarkState>& landmarks() const { return states_; }
  int num_tracked() const;
  int updates() const { return updates_; }

 private:
  // One landmark's update, its search centred on `predicted`; touches only states_[k].
  void UpdateOne(size_t k, const cv::Mat& image, double scale, const Eigen::Vector2d& predicted);
  // The source region of a reduced search window centred on `predicted`.
  cv::Rect2d SourceRegion(const Eigen::Vector2d& predicted, double scale) const;
  std::vector<Eigen::Vector2d> Shifted(const Eigen::Vector2d& shift_px) const;

  LandmarkTrackerOptions options_;
  std::vector<cv::Mat> templates_;  // CV_32F, template_px square, from the designation image
  std::vector<LandmarkState> states_;
  cv::Size image_size_;
  int updates_ = 0;
  std::unique_ptr<ThreadPool> pool_;  // num_threads − 1 helpers; null for one thread
};

}  // namespace traverse
