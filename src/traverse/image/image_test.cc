#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/core.hpp>

#include "test_support.h"
#include "traverse/image/gradient.h"
#include "traverse/image/integral.h"
#include "traverse/image/pyramid.h"

namespace traverse {
namespace {

cv::Mat RandomImage(int rows, int cols, int type, uint32_t seed) {
  cv::Mat image(rows, cols, type);
  cv::RNG rng(seed);
  if (type == CV_8U) {
    rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  } else {
    rng.fill(image, cv::RNG::UNIFORM, -100.0, 100.0);
  }
  return image;
}

template <typename P>
double BruteBoxSum(const cv::Mat& image, int r0, int c0, int r1, int c1) {
  double sum = 0.0;
  for (int r = std::max(r0, 0); r < std::min(r1, image.rows); ++r) {
    for (int c = std::max(c0, 0); c < std::min(c1, image.cols); ++c) sum += image.at<P>(r, c);
  }
  return sum;
}

TEST(IntegralImage, BoxSumsEqualBruteForceForEverySumType) {
  const cv::Mat image = RandomImage(37, 53, CV_8U, 1);
  const IntegralImage sat_d(image);
  const IntegralImageI64 sat_i(image);
  const IntegralImageU32 sat_u(image);
  ASSERT_EQ(sat_d.rows(), 37);
  ASSERT_EQ(sat_d.cols(), 53);
  EXPECT_EQ(sat_d.stride(), 54);
  std::mt19937 rng(2);
  for (int k = 0; k < 2000; ++k) {
    int r0 = std::uniform_int_distribution<int>(0, 37)(rng);
    int r1 = std::uniform_int_distribution<int>(0, 37)(rng);
    int c0 = std::uniform_int_distribution<int>(0, 53)(rng);
    int c1 = std::uniform_int_distribution<int>(0, 53)(rng);
    if (r1 < r0) std::swap(r0, r1);
    if (c1 < c0) std::swap(c0, c1);
    const double expected = BruteBoxSum<uint8_t>(image, r0, c0, r1, c1);
    ASSERT_EQ(sat_d.BoxSum(r0, c0, r1, c1), expected);
    ASSERT_EQ(static_cast<double>(sat_i.BoxSum(r0, c0, r1, c1)), expected);
    ASSERT_EQ(static_cast<double>(sat_u.BoxSum(r0, c0, r1, c1)), expected);
  }
  EXPECT_EQ(sat_d.BoxSum(0, 0, 37, 53), cv::sum(image)[0]);
  EXPECT_EQ(sat_d.BoxSum(5, 7, 5, 20), 0.0);  // empty
}

TEST(IntegralImage, FloatImagesSumInDouble) {
  const cv::Mat image = RandomImage(20, 30, CV_32F, 3);
  const IntegralImage sat(image);
  EXPECT_NEAR(sat.BoxSum(3, 4, 17, 25), BruteBoxSum<float>(image, 3, 4, 17, 25), 1e-9);
  EXPECT_NEAR(sat.BoxSum(0, 0, 20, 30), BruteBoxSum<float>(image, 0, 0, 20, 30), 1e-9);
}

TEST(IntegralImage, ClippedBoxSumsCountOutsidePixelsAsZero) {
  const cv::Mat image = RandomImage(16, 24, CV_8U, 4);
  const IntegralImageI64 sat(image);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> coord(-30, 50);
  for (int k = 0; k < 2000; ++k) {
    const int r0 = coord(rng), r1 = coord(rng), c0 = coord(rng), c1 = coord(rng);
    const double expected = (r1 <= r0 || c1 <= c0) ? 0.0 : BruteBoxSum<uint8_t>(image, r0, c0, r1, c1);
    ASSERT_EQ(static_cast<double>(sat.ClippedBoxSum(r0, c0, r1, c1)), expected)
        << r0 << " " << c0 << " " << r1 << " " << c1;
  }
  EXPECT_EQ(sat.ClippedBoxSum(-10, -10, 0, 100), 0);    // above the image
  EXPECT_EQ(sat.ClippedBoxSum(16, 0, 40, 24), 0);       // below
  EXPECT_EQ(sat.ClippedBoxSum(-5, -5, 100, 100), sat.BoxSum(0, 0, 16, 24));
}

// 4200 × 4100 white pixels sum to 4.39e9 > 2^32: the table wraps, and box
// sums must stay exact by modular arithmetic.
TEST(IntegralImage, Uint32BoxSumsStayExactWhenTheTableWraps) {
  const cv::Mat image(4200, 4100, CV_8U, cv::Scalar(255));
  const IntegralImageU32 sat(image);
  EXPECT_EQ(sat.BoxSum(4100, 4000, 4200, 4100), 255u * 100u * 100u);
  EXPECT_EQ(sat.BoxSum(4190, 0, 4200, 4100), 255u * 10u * 4100u);
  EXPECT_EQ(sat.BoxSum(0, 4099, 4200, 4100), 255u * 4200u);
}

TEST(Pyramid, LevelSizesAndCoordinateMapping) {
  const cv::Mat image(480, 641, CV_8U, cv::Scalar(100));
  const ImagePyramid octaves(image, {.num_levels = 4, .scale_factor = 2.0});
  ASSERT_EQ(octaves.num_levels(), 4);
  EXPECT_EQ(octaves.level(0).data, image.data);  // shared, not copied
  EXPECT_EQ(octaves.level(1).size(), cv::Size(321, 240));  // lround(320.5) = 321
  EXPECT_EQ(octaves.level(2).size(), cv::Size(161, 120));
  EXPECT_EQ(octaves.level(3).size(), cv::Size(81, 60));
  EXPECT_EQ(octaves.level(3).type(), CV_8U);
  // A constant image stays constant (no border darkening).
  double min_value, max_value;
  cv::minMaxLoc(octaves.level(3), &min_value, &max_value);
  EXPECT_EQ(min_value, 100.0);
  EXPECT_EQ(max_value, 100.0);
  // The image edges map onto each other: -0.5 and W - 0.5.
  EXPECT_NEAR(octaves.ToLevel({-0.5, -0.5}, 2).x, -0.5, 1e-12);
  EXPECT_NEAR(octaves.ToLevel({640.5, 479.5}, 2).x, 160.5, 1e-12);
  EXPECT_NEAR(octaves.ToLevel({640.5, 479.5}, 2).y, 119.5, 1e-12);
  const cv::Point2d p = octaves.FromLevel(octaves.ToLevel({123.25, 77.5}, 3), 3);
  EXPECT_NEAR(p.x, 123.25, 1e-12);
  EXPECT_NEAR(p.y, 77.5, 1e-12);

  const ImagePyramid fine(image, {.num_levels = 20, .scale_factor = 1.5, .min_size = 30});
  EXPECT_EQ(fine.level(1).size(), cv::Size(427, 320));
  EXPECT_EQ(fine.num_levels(), 7);  // 480 → 320 → 213 → 142 → 95 → 63 → 42 (→ 28 < 30)
  EXPECT_EQ(fine.level(6).rows, 42);
}

// A Gaussian blob keeps its centre at every level (through the mapping), and
// its width in level pixels shrinks by the scale.
TEST(Pyramid, BlobCentreMapsThroughEveryLevel) {
  cv::Mat image(384, 512, CV_32F);
  const double u0 = 301.3, v0 = 150.8, sigma = 12.0;
  for (int r = 0; r < image.rows; ++r) {
    for (int c = 0; c < image.cols; ++c) {
      image.at<float>(r, c) = static_cast<float>(std::exp(-((c - u0) * (c - u0) + (r - v0) * (r - v0)) / (2 * sigma * sigma)));
    }
  }
  const ImagePyramid pyramid(image, {.num_levels = 4, .scale_factor = 2.0});
  for (int i = 1; i < pyramid.num_levels(); ++i) {
    const cv::Mat& level = pyramid.level(i);
    double sum = 0.0, su = 0.0, sv = 0.0;
    for (int r = 0; r < level.rows; ++r) {
      for (int c = 0; c < level.cols; ++c) {
        const double w = level.at<float>(r, c);
        sum += w;
        su += w * c;
        sv += w * r;
      }
    }
    const cv::Point2d centre = pyramid.FromLevel({su / sum, sv / sum}, i);
    EXPECT_NEAR(centre.x, u0, 0.05) << "level " << i;
    EXPECT_NEAR(centre.y, v0, 0.05) << "level " << i;
  }
}

TEST(Pyramid, RejectsBadOptions) {
  const cv::Mat image(32, 32, CV_8U, cv::Scalar(0));
  EXPECT_NE(testing::ErrorMessage([&] { ImagePyramid p(image, {.scale_factor = 1.0}); }).find("scale_factor"),
            std::string::npos);
  EXPECT_NE(testing::ErrorMessage([&] { ImagePyramid p(image, {.num_levels = 0}); }).find("num_levels"),
            std::string::npos);
}

TEST(Gradient, LinearRampIsExactEverywhereForEveryKernel) {
  cv::Mat ramp(23, 31, CV_32F);
  for (int r = 0; r < ramp.rows; ++r) {
    for (int c = 0; c < ramp.cols; ++c) ramp.at<float>(r, c) = 1.5f * c - 0.75f * r + 10.0f;
  }
  for (GradientKernel kernel : {GradientKernel::kCentral, GradientKernel::kSobel, GradientKernel::kScharr}) {
    const Gradients g = ComputeGradients(ramp, kernel);
    ASSERT_EQ(g.gx.type(), CV_32F);
    ASSERT_EQ(g.gx.size(), ramp.size());
    for (int r = 0; r < ramp.rows; ++r) {
      for (int c = 0; c < ramp.cols; ++c) {
        ASSERT_NEAR(g.gx.at<float>(r, c), 1.5f, 1e-5) << r << "," << c;
        ASSERT_NEAR(g.gy.at<float>(r, c), -0.75f, 1e-5) << r << "," << c;
      }
    }
    const cv::Mat mag = GradientMagnitude(g);
    EXPECT_NEAR(mag.at<float>(0, 0), std::hypot(1.5f, 0.75f), 1e-5);
    EXPECT_NEAR(mag.at<float>(22, 30), std::hypot(1.5f, 0.75f), 1e-5);
  }
}

TEST(Gradient, EightBitInputAndSmoothingWeights) {
  // A vertical step edge: Sobel spreads the 1-px step over [1 2 1]/4 across,
  // which changes nothing on a straight edge; a single bright pixel shows the
  // weights.
  cv::Mat dot(9, 9, CV_8U, cv::Scalar(0));
  dot.at<uint8_t>(4, 4) = 160;
  const Gradients sobel = ComputeGradients(dot, GradientKernel::kSobel);
  EXPECT_FLOAT_EQ(sobel.gx.at<float>(4, 3), 0.5f * 80.0f);   // centre weight 1/2, difference 160/2
  EXPECT_FLOAT_EQ(sobel.gx.at<float>(3, 3), 0.25f * 80.0f);  // side weight 1/4
  EXPECT_FLOAT_EQ(sobel.gx.at<float>(4, 5), -0.5f * 80.0f);
  EXPECT_FLOAT_EQ(sobel.gy.at<float>(3, 4), 0.5f * 80.0f);
  const Gradients scharr = ComputeGradients(dot, GradientKernel::kScharr);
  EXPECT_FLOAT_EQ(scharr.gx.at<float>(4, 3), 10.0f / 16.0f * 80.0f);
  EXPECT_FLOAT_EQ(scharr.gx.at<float>(5, 3), 3.0f / 16.0f * 80.0f);
  const Gradients central = ComputeGradients(dot, GradientKernel::kCentral);
  EXPECT_FLOAT_EQ(central.gx.at<float>(3, 3), 0.0f);
  EXPECT_FLOAT_EQ(central.gx.at<float>(4, 3), 80.0f);
}

TEST(Bilinear, ExactOnRampsAndBoundedByTheImage) {
  cv::Mat ramp(10, 12, CV_32F);
  for (int r = 0; r < ramp.rows; ++r) {
    for (int c = 0; c < ramp.cols; ++c) ramp.at<float>(r, c) = 2.0f * c + 3.0f * r;
  }
  EXPECT_FLOAT_EQ(SampleBilinear(ramp, 4.0, 5.0), 23.0f);
  EXPECT_FLOAT_EQ(SampleBilinear(ramp, 4.25, 5.5), 25.0f);
  EXPECT_FLOAT_EQ(SampleBilinear(ramp, 11.0, 9.0), 49.0f);  // last pixel: no read past the edge
  EXPECT_FLOAT_EQ(SampleBilinear(ramp, 10.5, 8.75), 47.25f);
  EXPECT_TRUE(InBilinearBounds(ramp, 0.0, 0.0));
  EXPECT_FALSE(InBilinearBounds(ramp, -0.01, 3.0));
  EXPECT_FALSE(InBilinearBounds(ramp, 11.01, 3.0));
  EXPECT_FALSE(InBilinearBounds(ramp, 3.0, 9.5));
  EXPECT_FALSE(InBilinearBounds(ramp, std::nan(""), 3.0));
  EXPECT_FALSE(TrySampleBilinear(ramp, 3.0, -1.0).has_value());
  cv::Mat ramp8;
  ramp.convertTo(ramp8, CV_8U);
  EXPECT_FLOAT_EQ(*TrySampleBilinear(ramp8, 4.25, 5.5), 25.0f);
}

}  // namespace
}  // namespace traverse
