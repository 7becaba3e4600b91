#include "traverse/stereo/sparse_stereo.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <random>

#include "traverse/util/error.h"

namespace traverse {
namespace {

// A continuous, band-limited random texture: a sum of sinusoids with
// wavelengths of 5–40 px (an anti-aliased image has little energy nearer Nyquist), evaluated exactly wherever it is sampled, so a
// shifted copy is an exact rectified pair (no resampling of an image).
class Texture {
 public:
  explicit Texture(uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> angle(0, 2 * std::numbers::pi), wavelength(5.0, 40.0);
    for (int i = 0; i < 40; ++i) {
      const double a = angle(rng), k = 2 * std::numbers::pi / wavelength(rng);
      waves_.push_back(
          {k * std::cos(a), k * std::sin(a), angle(rng), 1.0 / (1.0 + 0.02 * (2 * std::numbers::pi / k))});
    }
  }
  double operator()(double x, double y) const {
    double v = 0.0;
    for (const Wave& w : waves_) v += w.amplitude * std::sin(w.kx * x + w.ky * y + w.phase);
    return v;
  }
  // 8-bit image of f(x + shift(x, y), y).
  cv::Mat Render(int width, int height, const std::function<double(double, double)>& shift) const {
    cv::Mat out(height, width, CV_8U);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        out.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(128.0 + 18.0 * (*this)(x + shift(x, y), y));
      }
    }
    return out;
  }

 private:
  struct Wave {
    double kx, ky, phase, amplitude;
  };
  std::vector<Wave> waves_;
};

const auto kNoShift = [](double, double) { return 0.0; };

std::vector<Eigen::Vector2d> RandomPoints(int n, double x0, double x1, double y0, double y1, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(x0, x1), uy(y0, y1);
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i < n; ++i) pts.emplace_back(ux(rng), uy(rng));
  return pts;
}

TEST(SparseStereo, RecoversAConstantSubpixelDisparity) {
  const Texture texture(1);
  const double d = 23.37;
  const cv::Mat left = texture.Render(640, 480, kNoShift);
  const cv::Mat right = texture.Render(640, 480, [&](double, double) { return d; });
  // Left point u sees right point u - d.
  const auto pts = RandomPoints(500, 60, 620, 20, 460, 2);
  const auto matches = MatchSparseStereo(left, right, pts, SparseStereoOptions{});
  int valid = 0;
  double worst = 0, sum_sq = 0;
  for (const StereoCorrespondence& c : matches) {
    if (!c.valid) continue;
    ++valid;
    worst = std::max(worst, std::abs(c.disparity - d));
    sum_sq += std::pow(c.disparity - d, 2);
    EXPECT_DOUBLE_EQ(c.right.y(), c.left.y());
  }
  EXPECT_GT(valid, 480);
  // Sub-pixel: ZNCC peak, then 1-D Lucas-Kanade on bicubic samples; the
  // residual is interpolation error of the 8-bit images.
  EXPECT_LT(std::sqrt(sum_sq / valid), 0.02);
  EXPECT_LT(worst, 0.06);
}

TEST(SparseStereo, FollowsASlantedPlane) {
  const Texture texture(3);
  auto disparity = [](double x, double y) { return 10.0 + 0.02 * x + 0.08 * y; };
  const cv::Mat left = texture.Render(640, 480, kNoShift);
  const cv::Mat right = texture.Render(640, 480, disparity);
  const auto pts = RandomPoints(400, 100, 620, 20, 460, 4);
  const auto matches = MatchSparseStereo(left, right, pts, SparseStereoOptions{});
  double sum_sq = 0;
  int valid = 0;
  for (const StereoCorrespondence& c : matches) {
    if (!c.valid) continue;
    ++valid;
    // right x = u - d where u - d + d(u - d, y) = ... solve for the true right x.
    double xr = c.left.x() - disparity(c.left.x(), c.left.y());
    for (int it = 0; it < 20; ++it) xr = c.left.x() - disparity(xr, c.left.y());
    sum_sq += std::pow(c.right.x() - xr, 2);
  }
  EXPECT_GT(valid, 360);
  std::printf("slanted plane: rms %.4f px\n", std::sqrt(sum_sq / valid));
  // The row gradient (0.9 px over 11 rows) is estimated with the disparity;
  // the column gradient (a 2 % horizontal scale) is not, and limits the
  // accuracy. The square window alone: 0.09 px.
  EXPECT_LT(std::sqrt(sum_sq / valid), 0.04);
}

// Level ground ahead of a stereo head: the disparity grows by ~b/h px per
// image row (0.24 at 1 m with a 24 cm baseline), so a square window's rows
// disagree by ±1.2 px over 11 rows. Estimating that row gradient with the
// disparity (the right window sheared) removes the error the shear causes.
TEST(SparseStereo, EstimatesTheRowGradientOfGroundLikeSlant) {
  const Texture texture(7);
  const double gradient = 0.25;
  auto disparity = [&](double, double y) { return 20.0 + gradient * (y - 200.0); };
  const cv::Mat left = texture.Render(640, 480, kNoShift);
  const cv::Mat right = texture.Render(640, 480, disparity);
  const auto pts = RandomPoints(400, 120, 620, 210, 465, 8);
  struct Stats {
    int valid = 0;
    double sum = 0.0, sum_sq = 0.0, gradient_worst = 0.0;
  };
  auto run = [&](bool estimate_slope) {
    SparseStereoOptions o;
    o.estimate_slope = estimate_slope;
    Stats s;
    for (const StereoCorrespondence& c : MatchSparseStereo(left, right, pts, o)) {
      if (!c.valid) continue;
      ++s.valid;
      // The disparity depends on the row only: the true one is d(v).
      const double e = c.disparity - disparity(0.0, c.left.y());
      s.sum += e;
      s.sum_sq += e * e;
      s.gradient_worst = std::max(s.gradient_worst, std::abs(c.disparity_row_gradient - (estimate_slope ? gradient : 0.0)));
    }
    return s;
  };
  const Stats square = run(false), sheared = run(true);
  ASSERT_GT(square.valid, 300);
  ASSERT_GT(sheared.valid, 300);
  const double rms_square = std::sqrt(square.sum_sq / square.valid);
  const double rms_sheared = std::sqrt(sheared.sum_sq / sheared.valid);
  std::printf("row gradient %.2f: square window rms %.4f px (mean %+.4f), sheared rms %.4f px (mean %+.4f), worst gradient error %.4f\n",
              gradient, rms_square, square.sum / square.valid, rms_sheared, sheared.sum / sheared.valid,
              sheared.gradient_worst);
  EXPECT_LT(rms_sheared, 0.02);
  EXPECT_LT(std::abs(sheared.sum / sheared.valid), 0.005);
  EXPECT_LT(rms_sheared, rms_square / 3.0);
  EXPECT_LT(sheared.gradient_worst, 0.02);
  EXPECT_EQ(square.gradient_worst, 0.0);  // not estimated: reported as 0
}

TEST(SparseStereo, RejectsTexturelessBorderAndOutOfRange) {
  const Texture texture(5);
  cv::Mat left = texture.Render(320, 240, kNoShift);
  cv::Mat right = texture.Render(320, 240, [](double, double) { return 12.0; });
  left(cv::Rect(100, 100, 60, 60)).setTo(128);
  right(cv::Rect(88, 100, 60, 60)).setTo(128);
  const std::vector<Eigen::Vector2d> pts = {{130, 130}, {2, 100}, {200, 120}};
  SparseStereoOptions options;
  auto m = MatchSparseStereo(left, right, pts, options);
  EXPECT_FALSE(m[0].valid);
  EXPECT_EQ(m[0].reject_reason, "texture");
  EXPECT_FALSE(m[1].valid);
  EXPECT_EQ(m[1].reject_reason, "border");
  EXPECT_TRUE(m[2].valid);
  EXPECT_NEAR(m[2].disparity, 12.0, 0.1);
  options.max_disparity = 8.0;  // the true disparity is outside the range
  m = MatchSparseStereo(left, right, pts, options);
  EXPECT_FALSE(m[2].valid && std::abs(m[2].disparity - 12.0) < 1.0);
  options = {};
  options.window_radius = 1;
  EXPECT_THROW(MatchSparseStereo(left, right, pts, options), Error);
  EXPECT_THROW(MatchSparseStereo(left, right(cv::Rect(0, 0, 100, 100)), pts, SparseStereoOptions{}), Error);
}

TEST(SparseStereo, VerticalSearchAbsorbsARectificationResidual) {
  const Texture texture(6);
  const cv::Mat left = texture.Render(640, 480, kNoShift);
  // The right image one row lower: right(x, y) = left(x + 30, y - 1).
  cv::Mat right(left.size(), CV_8U);
  for (int y = 0; y < right.rows; ++y) {
    for (int x = 0; x < right.cols; ++x) {
      right.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(128.0 + 18.0 * texture(x + 30.0, y - 1.0));
    }
  }
  const auto pts = RandomPoints(200, 60, 620, 20, 460, 7);
  SparseStereoOptions options;
  int valid_flat = 0, valid_search = 0;
  for (const auto& c : MatchSparseStereo(left, right, pts, options)) valid_flat += c.valid;
  options.vertical_search = 1;
  for (const auto& c : MatchSparseStereo(left, right, pts, options)) {
    if (!c.valid) continue;
    ++valid_search;
    EXPECT_DOUBLE_EQ(c.right.y(), c.left.y() + 1.0);
    EXPECT_NEAR(c.disparity, 30.0, 0.15);
  }
  EXPECT_GT(valid_search, 190);
  EXPECT_LT(valid_flat, valid_search);
}

}  // namespace
}  // namespace traverse
