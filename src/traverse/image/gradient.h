// Image gradients on float images.
//
//   Gradients g = ComputeGradients(gray, GradientKernel::kScharr);
//   cv::Mat mag = GradientMagnitude(g);
//
// Every kernel is normalised to intensity units per pixel: on a linear ramp
// I(u, v) = a u + b v + c the result is exactly (a, b) at every pixel, the
// border included. Along the derivative direction the image is extended
// linearly at the border (the difference becomes one-sided there, instead of
// the zero slope that replicated or reflected borders produce); across it,
// the smoothing reflects (BORDER_REFLECT_101).
#pragma once

#include <opencv2/core/mat.hpp>

namespace traverse {

enum class GradientKernel {
  kCentral,  // (I(u+1) - I(u-1)) / 2, no smoothing
  kSobel,    // central difference ⊗ [1 2 1] / 4 across
  kScharr,   // central difference ⊗ [3 10 3] / 16 across (best rotational symmetry of the 3×3 kernels)
};

struct Gradients {
  cv::Mat gx;  // dI/du (u = column, to the right), CV_32F
  cv::Mat gy;  // dI/dv (v = row, downwards), CV_32F
};

// Gradients of a non-empty single-channel image of any depth (checked).
Gradients ComputeGradients(const cv::Mat& image, GradientKernel kernel = GradientKernel::kScharr);

// sqrt(gx² + gy²), CV_32F.
cv::Mat GradientMagnitude(const Gradients& gradients);

}  // namespace traverse
