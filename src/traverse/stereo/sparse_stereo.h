// Sparse stereo correspondence on a rectified pair: for each left image point,
// the matching right image point on the same row, by normalised
// cross-correlation of a window sampled at the point's sub-pixel position,
// refined to sub-pixel disparity, with a left–right consistency check.
//
// This is the correlation-based stereo matching of the MER visual odometry
// (Cheng, Maimone, Matthies, "Visual odometry on the Mars Exploration
// Rovers", IEEE RAM 2006): features are detected once, in the left image, and
// found in the right image by correlation along the epipolar line — half the
// feature-extraction cost of detecting in both images, and sub-pixel accurate.
// The sub-pixel step estimates, with the disparity, its change down the
// window (the right window sheared): ground seen at a grazing angle changes
// disparity by ~b/h px per row, which a square window averages into errors
// of tenths of a pixel (SparseStereo.EstimatesTheRowGradientOfGroundLikeSlant).
//
//   SparseStereoOptions options;             // 11×11 window, 0.5..128 px
//   std::vector<StereoCorrespondence> m = MatchSparseStereo(left, right, points, options);
//   for (const auto& c : m) if (c.valid) Triangulate(c.left, c.right, ...);
#pragma once

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "traverse/util/options.h"

namespace traverse {

struct SparseStereoOptions {
  // Half size of the correlation window, in pixels (window = 2r+1 square; 2..15).
  int window_radius = 5;
  // Disparity search range uL − uR, in pixels (0 <= min < max <= 1000).
  double min_disparity = 0.5;
  double max_disparity = 128.0;
  // Rows above and below the left row searched in the right image, for
  // rectification residuals (0 for a perfectly rectified pair; 0..3).
  int vertical_search = 0;
  // Minimum zero-mean normalised cross-correlation of a match (-1..1).
  double min_correlation = 0.8;
  // Best and second-best separated peaks must differ by at least this (0..1);
  // rejects repetitive texture.
  double min_peak_margin = 0.02;
  // Left–right check: matching back from the right point must land within
  // this many pixels of the left point (> 0; infinity disables).
  double max_left_right_difference = 1.0;
  // Windows with an intensity standard deviation below this (DN) are skipped
  // as textureless (>= 0).
  double min_window_stddev = 2.0;
  // Sub-pixel refinement with the right window sheared by a disparity that
  // changes linearly down the window, the shear estimated with it. On ground
  // seen from height h the disparity changes by ~b/h px per row (±1.2 px
  // over 11 rows for a 24 cm baseline at 1 m), which a square window turns
  // into errors of tenths of a pixel. false: the square window alone.
  bool estimate_slope = true;

  void Bind(OptionsBinder& b);
  void Check() const;  // throws OptionError("SparseStereoOptions", field, ...)
};

struct StereoCorrespondence {
  bool valid = false;
  std::string reject_reason;  // when !valid: "border", "texture", "correlation", "ambiguous", "left-right"
  Eigen::Vector2d left = Eigen::Vector2d::Zero();   // the query point
  Eigen::Vector2d right = Eigen::Vector2d::Zero();  // same row ± vertical offset found
  double disparity = 0.0;    // left.x − right.x [px]
  double correlation = 0.0;  // ZNCC at the integer peak
  // ∂disparity/∂v over the window [px per row], with estimate_slope (else 0):
  // the local surface's slant, e.g. ~b/h on level ground seen from height h.
  double disparity_row_gradient = 0.0;
};

// One result per point, in order. Images are 8-bit or float single-channel,
// rectified (rows are epipolar lines), of the same size.
std::vector<StereoCorrespondence> MatchSparseStereo(const cv::Mat& left, const cv::Mat& right,
                                                    const std::vector<Eigen::Vector2d>& left_points,
                                                    const SparseStereoOptions& options);

}  // namespace traverse
