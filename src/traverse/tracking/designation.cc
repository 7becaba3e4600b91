#include "traverse/tracking/designation.h"

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "traverse/util/error.h"

namespace traverse {

cv::Mat DesignatedPatch(const cv::Mat& image, const Eigen::Vector2d& pixel, int size, double min_texture_dn,
                        const DesignationSource& source) {
  const int half = size / 2;
  if (!(pixel.allFinite() && pixel.x() >= -0.5 && pixel.y() >= -0.5 && pixel.x() <= image.cols - 0.5 &&
        pixel.y() <= image.rows - 0.5)) {
    throw Error(source.file, source.field,
                fmt::format("a pixel inside the {}x{} image, got ({}, {})", image.cols, image.rows, pixel.x(),
                            pixel.y()));
  }
  // One pixel more than the template's half-size: getRectSubPix
  // interpolates between the two pixels around a sub-pixel position.
  if (pixel.x() - half - 1 < 0 || pixel.y() - half - 1 < 0 || pixel.x() + half + 1 > image.cols - 1 ||
      pixel.y() + half + 1 > image.rows - 1) {
    throw Error(source.file, source.field,
                fmt::format("a pixel at least {} px inside the image border ({}), got ({}, {})", half + 1,
                            source.template_name, pixel.x(), pixel.y()));
  }
  cv::Mat patch;
  cv::getRectSubPix(image, cv::Size(size, size), cv::Point2f(static_cast<float>(pixel.x()), static_cast<float>(pixel.y())),
                    patch, CV_32F);
  cv::Scalar mean, stddev;
  cv::meanStdDev(patch, mean, stddev);
  if (stddev[0] < min_texture_dn) {
    throw Error(source.file, source.field,
                fmt::format("a textured point (the {} px patch at ({:.1f}, {:.1f}) varies by {:.2f} DN, below "
                            "{} DN: sky, shadow or featureless ground)",
                            size, pixel.x(), pixel.y(), stddev[0], min_texture_dn));
  }
  return patch;
}

}  // namespace traverse
