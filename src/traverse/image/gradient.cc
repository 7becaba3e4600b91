#include "traverse/image/gradient.h"

#include <vector>

#include <opencv2/core.hpp>

#include "traverse/util/check.h"

namespace traverse {
namespace {

// Weights [w_side, w_centre, w_side] of the smoothing across the derivative.
struct Smoothing {
  float side;
  float centre;
};

Smoothing SmoothingOf(GradientKernel kernel) {
  switch (kernel) {
    case GradientKernel::kCentral: return {0.0f, 1.0f};
    case GradientKernel::kSobel: return {0.25f, 0.5f};
    case GradientKernel::kScharr: return {3.0f / 16.0f, 10.0f / 16.0f};
  }
  return {0.0f, 1.0f};
}

// Index reflected into [0, n) without repeating the edge (BORDER_REFLECT_101).
int Reflect101(int i, int n) {
  if (n == 1) return 0;
  if (i < 0) return -i;
  if (i >= n) return 2 * n - 2 - i;
  return i;
}

// Derivative along each row: central difference, one-sided at both ends
// (linear extrapolation of the image).
void RowDerivative(const float* src, int n, float* out) {
  if (n == 1) {
    out[0] = 0.0f;
    return;
  }
  out[0] = src[1] - src[0];
  for (int i = 1; i + 1 < n; ++i) out[i] = 0.5f * (src[i + 1] - src[i - 1]);
  out[n - 1] = src[n - 1] - src[n - 2];
}

// gx: derivative along rows, then smoothing down the columns.
cv::Mat DerivativeX(const cv::Mat& img, Smoothing s) {
  cv::Mat d(img.size(), CV_32F);
  for (int r = 0; r < img.rows; ++r) RowDerivative(img.ptr<float>(r), img.cols, d.ptr<float>(r));
  if (s.side == 0.0f) return d;
  cv::Mat out(img.size(), CV_32F);
  for (int r = 0; r < img.rows; ++r) {
    const float* up = d.ptr<float>(Reflect101(r - 1, img.rows));
    const float* mid = d.ptr<float>(r);
    const float* down = d.ptr<float>(Reflect101(r + 1, img.rows));
    float* o = out.ptr<float>(r);
    for (int c = 0; c < img.cols; ++c) o[c] = s.side * (up[c] + down[c]) + s.centre * mid[c];
  }
  return out;
}

// gy: derivative down the columns (one-sided at the top and bottom rows), then
// smoothing along the rows.
cv::Mat DerivativeY(const cv::Mat& img, Smoothing s) {
  cv::Mat d(img.size(), CV_32F);
  for (int r = 0; r < img.rows; ++r) {
    float* o = d.ptr<float>(r);
    if (img.rows == 1) {
      for (int c = 0; c < img.cols; ++c) o[c] = 0.0f;
      continue;
    }
    const int r0 = r == 0 ? 0 : r - 1;
    const int r1 = r == img.rows - 1 ? r : r + 1;
    const float k = r1 - r0 == 2 ? 0.5f : 1.0f;
    const float* a = img.ptr<float>(r0);
    const float* b = img.ptr<float>(r1);
    for (int c = 0; c < img.cols; ++c) o[c] = k * (b[c] - a[c]);
  }
  if (s.side == 0.0f) return d;
  cv::Mat out(img.size(), CV_32F);
  for (int r = 0; r < img.rows; ++r) {
    const float* src = d.ptr<float>(r);
    float* o = out.ptr<float>(r);
    for (int c = 0; c < img.cols; ++c) {
      const float left = src[Reflect101(c - 1, img.cols)];
      const float right = src[Reflect101(c + 1, img.cols)];
      o[c] = s.side * (left + right) + s.centre * src[c];
    }
  }
  return out;
}

}  // namespace

Gradients ComputeGradients(const cv::Mat& image, GradientKernel kernel) {
  TRV_CHECK(!image.empty() && image.channels() == 1) << "gradients of an empty or multi-channel image";
  cv::Mat img;
  if (image.depth() == CV_32F) {
    img = image;
  } else {
    image.convertTo(img, CV_32F);
  }
  const Smoothing s = SmoothingOf(kernel);
  return {DerivativeX(img, s), DerivativeY(img, s)};
}

cv::Mat GradientMagnitude(const Gradients& gradients) {
  TRV_CHECK(gradients.gx.type() == CV_32F && gradients.gy.type() == CV_32F &&
            gradients.gx.size() == gradients.gy.size())
      << "gradient magnitude needs two CV_32F images of the same size";
  cv::Mat magnitude;
  cv::magnitude(gradients.gx, gradients.gy, magnitude);
  return magnitude;
}

}  // namespace traverse
