// The checks a designated pixel passes before a tracker cuts its template
// there, shared by the target tracker and the landmark tracker so both
// refuse the same things in the same words.
//
//   const cv::Mat patch = DesignatedPatch(image, pixel, 41, 3.0, {"--target", "", "the largest template"});
#pragma once

#include <string>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

namespace traverse {

// How a refusal names the designation: Error(file, field, ...), and the
// template in the border message ("the largest template").
struct DesignationSource {
  std::string file;
  std::string field;
  std::string template_name;
};

// The size × size patch of `image` (CV_32F, bilinear) centred on `pixel`.
// Throws Error naming `source` when the pixel is outside the image, nearer
// its border than size/2 + 1 px (the template plus the pixel bilinear
// sampling needs), or the patch varies by less than min_texture_dn (sky,
// shadow, featureless ground).
cv::Mat DesignatedPatch(const cv::Mat& image, const Eigen::Vector2d& pixel, int size, double min_texture_dn,
                        const DesignationSource& source);

}  // namespace traverse
