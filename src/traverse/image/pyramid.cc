#include "traverse/image/pyramid.h"

#include <fmt/format.h>

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse {

void PyramidOptions::Check() const {
  if (num_levels < 1) throw Error("pyramid options", "num_levels", fmt::format("at least 1, got {}", num_levels));
  if (!(std::isfinite(scale_factor) && scale_factor > 1.0)) {
    throw Error("pyramid options", "scale_factor", fmt::format("a ratio above 1, got {}", scale_factor));
  }
  if (!(std::isfinite(sigma) && sigma > 0.0)) {
    throw Error("pyramid options", "sigma", fmt::format("a positive blur in pixels, got {}", sigma));
  }
  if (min_size < 1) throw Error("pyramid options", "min_size", fmt::format("at least 1 pixel, got {}", min_size));
}

ImagePyramid::ImagePyramid(const cv::Mat& image, const PyramidOptions& options) {
  options.Check();
  TRV_CHECK(!image.empty() && image.channels() == 1) << "pyramid of an empty or multi-channel image";
  levels_.push_back(image);
  for (int i = 1; i < options.num_levels; ++i) {
    const cv::Mat& prev = levels_.back();
    const int cols = static_cast<int>(std::lround(prev.cols / options.scale_factor));
    const int rows = static_cast<int>(std::lround(prev.rows / options.scale_factor));
    if (cols < options.min_size || rows < options.min_size) break;
    // Anti-aliasing blur for the actual (integer-size) ratio of each axis.
    const double sx = static_cast<double>(prev.cols) / cols;
    const double sy = static_cast<double>(prev.rows) / rows;
    const double sigma_x = options.sigma * std::sqrt(std::max(sx * sx - 1.0, 0.0));
    const double sigma_y = options.sigma * std::sqrt(std::max(sy * sy - 1.0, 0.0));
    cv::Mat blurred;
    cv::GaussianBlur(prev, blurred, cv::Size(0, 0), sigma_x, sigma_y, cv::BORDER_REFLECT_101);
    cv::Mat next;
    cv::resize(blurred, next, cv::Size(cols, rows), 0.0, 0.0, cv::INTER_LINEAR);
    levels_.push_back(next);
  }
}

const cv::Mat& ImagePyramid::level(int i) const {
  TRV_CHECK(i >= 0 && i < num_levels()) << "pyramid level " << i << " of " << num_levels();
  return levels_[static_cast<size_t>(i)];
}

double ImagePyramid::scale_x(int i) const { return static_cast<double>(levels_[0].cols) / level(i).cols; }
double ImagePyramid::scale_y(int i) const { return static_cast<double>(levels_[0].rows) / level(i).rows; }

cv::Point2d ImagePyramid::ToLevel(const cv::Point2d& p0, int i) const {
  return {(p0.x + 0.5) / scale_x(i) - 0.5, (p0.y + 0.5) / scale_y(i) - 0.5};
}

cv::Point2d ImagePyramid::FromLevel(const cv::Point2d& pi, int i) const {
  return {(pi.x + 0.5) * scale_x(i) - 0.5, (pi.y + 0.5) * scale_y(i) - 0.5};
}

bool InBilinearBounds(const cv::Mat& image, double u, double v) {
  // Written so that NaN fails every comparison.
  return u >= 0.0 && v >= 0.0 && u <= image.cols - 1.0 && v <= image.rows - 1.0;
}

namespace {

template <typename P>
float Bilinear(const cv::Mat& image, double u, double v) {
  // At the last row/column the weight of the next pixel is 0: clamp the index
  // instead of reading past the edge.
  const int x0 = std::min(static_cast<int>(u), image.cols - 2 < 0 ? 0 : image.cols - 2);
  const int y0 = std::min(static_cast<int>(v), image.rows - 2 < 0 ? 0 : image.rows - 2);
  const int x1 = std::min(x0 + 1, image.cols - 1);
  const int y1 = std::min(y0 + 1, image.rows - 1);
  const float ax = static_cast<float>(u - x0);
  const float ay = static_cast<float>(v - y0);
  const P* r0 = image.ptr<P>(y0);
  const P* r1 = image.ptr<P>(y1);
  const float top = static_cast<float>(r0[x0]) + ax * (static_cast<float>(r0[x1]) - static_cast<float>(r0[x0]));
  const float bottom = static_cast<float>(r1[x0]) + ax * (static_cast<float>(r1[x1]) - static_cast<float>(r1[x0]));
  return top + ay * (bottom - top);
}

}  // namespace

float SampleBilinear(const cv::Mat& image, double u, double v) {
  TRV_CHECK(InBilinearBounds(image, u, v)) << "bilinear sample at (" << u << ", " << v << ") outside a "
                                          << image.cols << "×" << image.rows << " image";
  TRV_CHECK(image.channels() == 1 && (image.depth() == CV_8U || image.depth() == CV_32F))
      << "bilinear sampling needs a single-channel CV_8U or CV_32F image";
  return image.depth() == CV_8U ? Bilinear<uint8_t>(image, u, v) : Bilinear<float>(image, u, v);
}

std::optional<float> TrySampleBilinear(const cv::Mat& image, double u, double v) {
  if (!InBilinearBounds(image, u, v)) return std::nullopt;
  return SampleBilinear(image, u, v);
}

}  // namespace traverse
