// Gaussian image pyramids and bilinear resampling.
//
//   ImagePyramid pyramid(gray, {.num_levels = 4, .scale_factor = 2.0});
//   const cv::Mat& coarse = pyramid.level(3);
//   cv::Point2d p3 = pyramid.ToLevel(p0, 3);          // same scene point at level 3
//   std::optional<float> g = TrySampleBilinear(coarse, p3.x, p3.y);
//
// Coordinates follow the project convention (camera/pinhole.h): the centre of
// pixel (0, 0) is at (0, 0), so an image of width W spans [-0.5, W - 0.5].
// A level of width W_i then maps to level 0 by
//   u_0 = (u_i + 0.5) · W_0 / W_i - 0.5,
// which is also the mapping cv::resize uses, so coordinates are exact for
// every level size, including odd ones.
#pragma once

#include <optional>
#include <vector>

#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

namespace traverse {

struct PyramidOptions {
  // Number of levels including the full-resolution image (>= 1). Fewer are
  // built when the next level would be smaller than min_size.
  int num_levels = 4;
  // Size ratio between consecutive levels (> 1; 2 = octaves).
  double scale_factor = 2.0;
  // Gaussian blur every level is assumed to carry, in its own pixels (> 0).
  // Before decimating by s the image is blurred by sigma · sqrt(s² - 1), so
  // that the next level carries the same blur in its own (larger) pixels.
  double sigma = 1.0;
  // Smallest width or height of a level, in pixels (>= 1).
  int min_size = 8;

  void Check() const;  // throws Error("pyramid options", field, ...)
};

class ImagePyramid {
 public:
  // Level 0 shares the input's data (no copy); every level keeps its depth.
  // Requires a non-empty single-channel image (checked).
  explicit ImagePyramid(const cv::Mat& image, const PyramidOptions& options = {});

  int num_levels() const { return static_cast<int>(levels_.size()); }
  const cv::Mat& level(int i) const;
  // Level-0 size over level-i size, per axis (≈ scale_factor^i; exact ratio of
  // the integer sizes).
  double scale_x(int i) const;
  double scale_y(int i) const;

  // A level-0 pixel position in level i, and back.
  cv::Point2d ToLevel(const cv::Point2d& p0, int i) const;
  cv::Point2d FromLevel(const cv::Point2d& pi, int i) const;

 private:
  std::vector<cv::Mat> levels_;
};

// ----------------------------------------------------------------------------
// Bilinear resampling of single-channel CV_8U or CV_32F images.

// True if (u, v) is finite and lies where bilinear interpolation needs no
// pixel outside the image: 0 <= u <= cols - 1 and 0 <= v <= rows - 1.
bool InBilinearBounds(const cv::Mat& image, double u, double v);

// Bilinear interpolation at (u, v); requires InBilinearBounds (checked).
float SampleBilinear(const cv::Mat& image, double u, double v);

// nullopt outside InBilinearBounds.
std::optional<float> TrySampleBilinear(const cv::Mat& image, double u, double v);

}  // namespace traverse
