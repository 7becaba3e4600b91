#include "traverse/features/lk_tracker.h"

#include <fmt/format.h>

#include <cmath>

#include <opencv2/video/tracking.hpp>

#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse {

void LkTrackerOptions::Check() const {
  constexpr const char* kOwner = "LkTrackerOptions";
  if (window_px < 3 || window_px % 2 == 0) {
    throw OptionError(kOwner, "window_px", fmt::format("an odd window side >= 3 [px], got {}", window_px));
  }
  if (levels < 0 || levels > 8) throw OptionError(kOwner, "levels", fmt::format("0 to 8 levels, got {}", levels));
  if (backward_levels < 0 || backward_levels > levels) {
    throw OptionError(kOwner, "backward_levels", fmt::format("0 to levels ({}), got {}", levels, backward_levels));
  }
  if (!(max_fb_error_px > 0.0f)) {
    throw OptionError(kOwner, "max_fb_error_px", fmt::format("a positive distance [px], got {}", max_fb_error_px));
  }
  if (max_iterations < 1) {
    throw OptionError(kOwner, "max_iterations", fmt::format("at least 1, got {}", max_iterations));
  }
  if (!(epsilon >= 0.0)) throw OptionError(kOwner, "epsilon", fmt::format("a non-negative step [px], got {}", epsilon));
  if (!(min_eigen_threshold >= 0.0)) {
    throw OptionError(kOwner, "min_eigen_threshold",
                      fmt::format("a non-negative threshold, got {}", min_eigen_threshold));
  }
}

LkPyramid BuildLkPyramid(const cv::Mat& image, const LkTrackerOptions& options) {
  options.Check();
  TRV_CHECK(!image.empty() && image.type() == CV_8UC1) << "LK pyramids are built from 8-bit grey images";
  LkPyramid pyramid;
  const int w = options.window_px;
  pyramid.max_level_ = cv::buildOpticalFlowPyramid(image, pyramid.levels_, cv::Size(w, w), options.levels);
  pyramid.window_px_ = w;
  return pyramid;
}

namespace {

// One cv::calcOpticalFlowPyrLK pass; `to` holds the initial guesses and
// receives the answers.
std::vector<uchar> Pass(const LkPyramid& from, const LkPyramid& to, const std::vector<cv::Point2f>& from_points,
                        std::vector<cv::Point2f>* to_points, int max_level, const LkTrackerOptions& options) {
  const cv::TermCriteria stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, options.max_iterations,
                              options.epsilon);
  std::vector<uchar> status;
  std::vector<float> error;  // OpenCV's mean residual per point (not reported)
  cv::calcOpticalFlowPyrLK(from.mats(), to.mats(), from_points, *to_points, status, error,
                           cv::Size(options.window_px, options.window_px), max_level, stop,
                           cv::OPTFLOW_USE_INITIAL_FLOW, options.min_eigen_threshold);
  return status;
}

}  // namespace

std::vector<LkTrack> TrackPoints(const LkPyramid& from, const LkPyramid& to,
                                 const std::vector<cv::Point2f>& from_points,
                                 const std::vector<cv::Point2f>& initial_guesses, const LkTrackerOptions& options) {
  options.Check();
  TRV_CHECK_EQ(from_points.size(), initial_guesses.size());
  std::vector<LkTrack> tracks(from_points.size());
  if (from_points.empty()) return tracks;
  TRV_CHECK(!from.empty() && !to.empty()) << "tracking needs both pyramids";
  TRV_CHECK(from.window_px() == options.window_px && to.window_px() == options.window_px)
      << "pyramids built for a " << from.window_px() << " / " << to.window_px() << " px window, tracking with "
      << options.window_px;

  std::vector<cv::Point2f> forward = initial_guesses;
  const std::vector<uchar> forward_ok = Pass(from, to, from_points, &forward, options.levels, options);
  for (size_t i = 0; i < tracks.size(); ++i) {
    tracks[i].point = forward[i];
    tracks[i].ok = forward_ok[i] != 0;
  }
  if (!options.forward_backward) return tracks;

  // Back from the forward answers, started where a good track returns.
  std::vector<cv::Point2f> back = from_points;
  const std::vector<uchar> back_ok = Pass(to, from, forward, &back, options.backward_levels, options);
  // Compared squared, in float: the tolerance stays exact at its boundary.
  const float max2 = options.max_fb_error_px * options.max_fb_error_px;
  for (size_t i = 0; i < tracks.size(); ++i) {
    if (!tracks[i].ok || !back_ok[i]) {
      tracks[i].ok = false;
      continue;
    }
    const float dx = back[i].x - from_points[i].x, dy = back[i].y - from_points[i].y;
    const float d2 = dx * dx + dy * dy;
    tracks[i].fb_error_px = std::sqrt(d2);
    tracks[i].ok = d2 <= max2;  // false for NaN as well
  }
  return tracks;
}

}  // namespace traverse
