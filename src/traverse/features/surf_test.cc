// SURF against known answers (box filters vs dense templates, synthetic
// blobs, rotated patterns, photometric changes), and the validation the
// [Stereo VO] issue asks for: repeatability and matching precision of SURF,
// U-SURF, SIFT and ORB on real Devon Island images warped by known
// homographies.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numeric>
#include <random>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test_support.h"
#include "traverse/features/feature.h"
#include "traverse/features/matching.h"
#include "traverse/features/opencv_features.h"
#include "traverse/features/surf.h"
#include "traverse/image/integral.h"

namespace traverse {
namespace {

// Sanitizer builds run the real-data validation on fewer pairs (same checks).
using testing::kSanitized;

constexpr double kPi = 3.14159265358979323846;

// ----------------------------------------------------------------------------
// Box filters

// Dense Dxx, Dyy, Dxy templates of side L = 3 l written out from the paper's
// description (Bay et al. 2008, Fig. 1 and 4), independently of the
// integral-image implementation.
struct DenseTemplates {
  cv::Mat xx, yy, xy;  // CV_64F, L × L, centre at (L / 2, L / 2)
};

DenseTemplates MakeDenseTemplates(int filter_size) {
  const int l = filter_size / 3, c = filter_size / 2;
  DenseTemplates t{cv::Mat::zeros(filter_size, filter_size, CV_64F), cv::Mat::zeros(filter_size, filter_size, CV_64F),
                   cv::Mat::zeros(filter_size, filter_size, CV_64F)};
  for (int r = 0; r < filter_size; ++r) {
    for (int q = 0; q < filter_size; ++q) {
      const int dy = r - c, dx = q - c;
      // Dyy: lobes of l rows × (2l - 1) columns, +1 -2 +1 from top to bottom.
      if (std::abs(dx) <= l - 1) t.yy.at<double>(r, q) = std::abs(dy) <= (l - 1) / 2 ? -2.0 : 1.0;
      if (std::abs(dy) <= l - 1) t.xx.at<double>(r, q) = std::abs(dx) <= (l - 1) / 2 ? -2.0 : 1.0;
      // Dxy: l × l lobes, +1 top-left and bottom-right, -1 elsewhere, 0 on the cross.
      if (dx != 0 && dy != 0 && std::abs(dx) <= l && std::abs(dy) <= l) t.xy.at<double>(r, q) = (dx > 0) == (dy > 0) ? 1.0 : -1.0;
    }
  }
  return t;
}

double Correlate(const cv::Mat& image, const cv::Mat& kernel, int x, int y) {
  const int c = kernel.rows / 2;
  double sum = 0.0;
  for (int r = 0; r < kernel.rows; ++r) {
    for (int q = 0; q < kernel.cols; ++q) sum += kernel.at<double>(r, q) * image.at<uint8_t>(y + r - c, x + q - c);
  }
  return sum;
}

TEST(SurfFilters, FilterSizesFollowThePaper) {
  const int expected[4][4] = {{9, 15, 21, 27}, {15, 27, 39, 51}, {27, 51, 75, 99}, {51, 99, 147, 195}};
  for (int o = 0; o < 4; ++o) {
    for (int i = 0; i < 4; ++i) EXPECT_EQ(SurfFilterSize(o, i), expected[o][i]) << o << " " << i;
  }
  EXPECT_FLOAT_EQ(SurfFilterScale(9.0f), 1.2f);
  EXPECT_FLOAT_EQ(SurfFilterScale(27.0f), 3.6f);
}

TEST(SurfFilters, BoxHessianEqualsDenseTemplates) {
  cv::Mat image(160, 180, CV_8U);
  cv::RNG(11).fill(image, cv::RNG::UNIFORM, 0, 256);
  cv::Mat image_f;
  image.convertTo(image_f, CV_32F, 1.0 / 255.0);
  const IntegralImageU32 sat(image);
  const IntegralImage sat_f(image_f);
  std::mt19937 rng(12);
  for (int filter_size : {9, 15, 21, 27, 51, 75}) {
    const DenseTemplates t = MakeDenseTemplates(filter_size);
    const double norm = 1.0 / (255.0 * filter_size * filter_size);
    const int h = filter_size / 2;
    std::uniform_int_distribution<int> ux(h, image.cols - 1 - h), uy(h, image.rows - 1 - h);
    for (int k = 0; k < 20; ++k) {
      const int x = ux(rng), y = uy(rng);
      const SurfBoxHessian box = ComputeSurfBoxHessian(sat, x, y, filter_size);
      const double xx = Correlate(image, t.xx, x, y) * norm, yy = Correlate(image, t.yy, x, y) * norm,
                   xy = Correlate(image, t.xy, x, y) * norm;
      ASSERT_NEAR(box.dxx, xx, 1e-6) << "L " << filter_size << " at " << x << "," << y;
      ASSERT_NEAR(box.dyy, yy, 1e-6);
      ASSERT_NEAR(box.dxy, xy, 1e-6);
      EXPECT_NEAR(box.Determinant(), xx * yy - 0.81 * xy * xy, 1e-6);
      const SurfBoxHessian box_f = ComputeSurfBoxHessian(sat_f, x, y, filter_size);
      ASSERT_NEAR(box_f.dxx, xx, 1e-5);
      ASSERT_NEAR(box_f.dxy, xy, 1e-5);
    }
  }
}

// ----------------------------------------------------------------------------
// Synthetic images

// Background plus Gaussian blobs (amplitude in grey levels), 8-bit.
struct Blob {
  double x, y, sigma, amplitude;
};

cv::Mat RenderBlobs(cv::Size size, double background, const std::vector<Blob>& blobs) {
  cv::Mat image(size, CV_64F, cv::Scalar(background));
  for (const Blob& b : blobs) {
    const int r = static_cast<int>(std::ceil(5 * b.sigma));
    for (int y = std::max(0, static_cast<int>(b.y) - r); y <= std::min(size.height - 1, static_cast<int>(b.y) + r); ++y) {
      for (int x = std::max(0, static_cast<int>(b.x) - r); x <= std::min(size.width - 1, static_cast<int>(b.x) + r); ++x) {
        const double d2 = (x - b.x) * (x - b.x) + (y - b.y) * (y - b.y);
        image.at<double>(y, x) += b.amplitude * std::exp(-d2 / (2 * b.sigma * b.sigma));
      }
    }
  }
  cv::Mat out;
  image.convertTo(out, CV_8U);
  return out;
}

// Random blob texture, roughly like a rock field.
cv::Mat RandomTexture(cv::Size size, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, size.width), uy(0, size.height), us(1.5, 7.0), ua(-70, 70);
  std::vector<Blob> blobs;
  for (int i = 0; i < count; ++i) blobs.push_back({ux(rng), uy(rng), us(rng), ua(rng)});
  return RenderBlobs(size, 128, blobs);
}

const Keypoint* Nearest(const std::vector<Keypoint>& keypoints, cv::Point2f p, float* distance) {
  const Keypoint* best = nullptr;
  *distance = std::numeric_limits<float>::infinity();
  for (const Keypoint& kp : keypoints) {
    const float d = static_cast<float>(cv::norm(kp.pt - p));
    if (d < *distance) {
      *distance = d;
      best = &kp;
    }
  }
  return best;
}

// A Gaussian blob of standard deviation σ maximises the scale-normalised
// det H at one scale proportional to σ (Lindeberg 1998), so SURF's s must be
// proportional to σ; the sign of the Laplacian tells dark from bright.
//
// The constant is not 1: s = 1.2 L / 9 names the σ whose second derivative
// the 9 × 9 box's central lobe imitates, but by its second moments the Dyy
// box (a box of width l convolved with a second difference of step l) acts
// like a Gaussian of variance l²/12 + l²/6 = l²/4, i.e. σ = L / 6 = 1.25 s.
// A blob is therefore selected at s ≈ 0.8 σ; Bay's convention for s is kept,
// as in OpenCV, so that scales compare across implementations.
TEST(Surf, GaussianBlobFoundAtItsCentreWithScaleProportionalToSigma) {
  const SurfExtractor surf;
  std::vector<double> ratios;
  for (double sigma : {2.5, 3.5, 5.0, 7.0, 10.0}) {
    for (double amplitude : {-120.0, 120.0}) {
      const cv::Point2f centre(100.37f, 91.81f);
      const cv::Mat image = RenderBlobs({200, 180}, 128, {{centre.x, centre.y, sigma, amplitude}});
      const std::vector<Keypoint> kps = surf.Detect(image);
      ASSERT_FALSE(kps.empty()) << "σ " << sigma;
      const Keypoint& kp = kps.front();  // the strongest
      EXPECT_LT(cv::norm(kp.pt - centre), 0.1 + 0.02 * sigma) << "σ " << sigma << " at " << kp.pt;
      EXPECT_EQ(kp.laplacian_sign, amplitude < 0 ? 1 : -1) << "σ " << sigma;
      ratios.push_back(kp.scale / sigma);
    }
  }
  const double mean = std::accumulate(ratios.begin(), ratios.end(), 0.0) / static_cast<double>(ratios.size());
  EXPECT_GT(mean, 0.7);
  EXPECT_LT(mean, 0.85);
  for (double r : ratios) EXPECT_NEAR(r / mean, 1.0, 0.08);  // proportional to σ from 2.5 to 10 px
}

// A faint dark blob on a strong linear intensity ramp (float image, no
// clipping), rendered rotated by θ: box Haar wavelets are exact on a ramp,
// the ramp dominates every response and the blob's radial gradients are
// symmetric about it, so the orientation must be the ramp direction and turn
// by exactly θ. Angles are in image coordinates: the rotation [c -s; s c] on
// (x, y) turns them by +θ. (On real texture SURF's orientation is far less
// exact: the box wavelets pull it towards the image axes; the validation
// below measures what that costs.)
TEST(Surf, OrientationTurnsWithTheImage) {
  const cv::Size size(200, 200);
  const cv::Point2d centre(99.5, 99.5);
  const double ramp_direction = 0.3;  // rad, before rotation
  const auto render = [&](double theta) {
    cv::Mat image(size, CV_32F);
    const double c = std::cos(ramp_direction + theta), s = std::sin(ramp_direction + theta);
    for (int y = 0; y < size.height; ++y) {
      for (int x = 0; x < size.width; ++x) {
        const double dx = x - centre.x, dy = y - centre.y;
        const double grey = 128.0 + 1.0 * (c * dx + s * dy) - 3.0 * std::exp(-(dx * dx + dy * dy) / (2 * 4.0 * 4.0));
        image.at<float>(y, x) = static_cast<float>(grey / 255.0);
      }
    }
    return image;
  };
  const SurfExtractor surf({.hessian_threshold = 1e-8});
  const SurfExtractor usurf({.hessian_threshold = 1e-8, .upright = true});
  for (double degrees : {0.0, 17.0, 45.0, 90.0, 133.0, 200.0, 301.0}) {
    const double theta = degrees * kPi / 180.0;
    const cv::Mat image = render(theta);
    const Features f = surf.Extract(image);
    float distance;
    const Keypoint* kp = Nearest(f.keypoints, cv::Point2f(centre), &distance);
    ASSERT_NE(kp, nullptr);
    ASSERT_LT(distance, 0.2f) << degrees;
    const double error = std::remainder(kp->angle - (ramp_direction + theta), 2 * kPi);
    EXPECT_LT(std::fabs(error) * 180.0 / kPi, 0.5) << "rotation " << degrees << "°";
    EXPECT_GE(kp->angle, 0.0f);
    EXPECT_LT(kp->angle, 2 * kPi);
    for (const Keypoint& u : usurf.Extract(image).keypoints) EXPECT_EQ(u.angle, 0.0f);
  }
}

// The wavelets cancel a brightness offset and unit length cancels a contrast
// gain: on float images (no quantisation) the descriptor is invariant to
// I -> a I + b up to rounding, and so are orientation and position.
TEST(Surf, InvariantToBrightnessAndContrast) {
  const cv::Mat texture = RandomTexture({320, 240}, 400, 21);
  cv::Mat f0, f1;
  texture.convertTo(f0, CV_32F, 0.6 / 255.0, 0.1);
  texture.convertTo(f1, CV_32F, 0.3 / 255.0, 0.45);
  for (bool upright : {false, true}) {
    const SurfExtractor surf({.upright = upright});
    const Features a = surf.Extract(f0);
    ASSERT_GT(a.size(), 50);
    const Features b = surf.Describe(f1, a.keypoints);
    for (int i = 0; i < a.size(); ++i) {
      ASSERT_NEAR(cv::norm(a.descriptors.row(i), b.descriptors.row(i)), 0.0, 1e-4) << i;
      ASSERT_NEAR(a.keypoints[static_cast<size_t>(i)].angle, b.keypoints[static_cast<size_t>(i)].angle, 1e-3);
    }
    // Detection: det H scales by the gain squared; positions do not move.
    SurfOptions scaled_threshold;
    scaled_threshold.upright = upright;
    scaled_threshold.hessian_threshold = 1e-4 * 0.25;
    const std::vector<Keypoint> kb = SurfExtractor(scaled_threshold).Detect(f1);
    int found = 0;
    for (const Keypoint& kp : a.keypoints) {
      float d;
      Nearest(kb, kp.pt, &d);
      found += d < 1e-3f;
    }
    EXPECT_GE(found, a.size() - 2);
  }
  // 8-bit images quantise a I + b; the descriptors then stay close.
  cv::Mat g0, g1;
  texture.convertTo(g0, CV_8U, 0.8, 20);
  texture.convertTo(g1, CV_8U, 0.5, 70);
  const SurfExtractor surf;
  const Features a = surf.Extract(g0);
  const Features b = surf.Describe(g1, a.keypoints);
  std::vector<double> d;
  for (int i = 0; i < a.size(); ++i) d.push_back(cv::norm(a.descriptors.row(i), b.descriptors.row(i)));
  std::sort(d.begin(), d.end());
  EXPECT_LT(d[d.size() / 2], 0.03);
}

// Sub-pixel refinement: a smooth image shifted by a fraction of a pixel gives
// keypoints shifted by the same fraction, up to the sub-sample bias of
// quadratic vertex fitting ("pixel locking", about 0.06 px here at octave 0,
// more at the coarser steps of higher octaves).
TEST(Surf, SubPixelPositionsFollowATranslation) {
  const cv::Mat texture = RandomTexture({320, 240}, 250, 31);
  cv::Mat smooth;
  cv::GaussianBlur(texture, smooth, cv::Size(0, 0), 1.0);
  cv::Mat f0, f1;
  smooth.convertTo(f0, CV_32F, 1.0 / 255.0);
  const cv::Point2f shift(0.3f, -0.45f);
  const cv::Mat affine = (cv::Mat_<double>(2, 3) << 1, 0, shift.x, 0, 1, shift.y);
  cv::warpAffine(f0, f1, affine, f0.size(), cv::INTER_CUBIC, cv::BORDER_REFLECT_101);
  const SurfExtractor surf({.upright = true});
  const std::vector<Keypoint> a = surf.Detect(f0), b = surf.Detect(f1);
  std::vector<double> errors;
  for (const Keypoint& kp : a) {
    if (kp.pt.x < 40 || kp.pt.y < 40 || kp.pt.x > 280 || kp.pt.y > 200) continue;
    float d;
    const Keypoint* m = Nearest(b, kp.pt + shift, &d);
    if (m != nullptr && d < 1.0f && std::fabs(m->scale / kp.scale - 1.0f) < 0.1f) errors.push_back(d);
  }
  ASSERT_GT(errors.size(), 40u);
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() / 2], 0.1);
  EXPECT_LT(errors[errors.size() * 9 / 10], 0.25);
}

TEST(Surf, DescriptorsAreUnitLengthAndKeypointsOrderedByResponse) {
  const cv::Mat image = RandomTexture({256, 256}, 300, 41);
  const SurfExtractor all;
  const Features f = all.Extract(image);
  f.CheckConsistent();
  ASSERT_GT(f.size(), 100);
  EXPECT_EQ(f.descriptors.cols, 64);
  EXPECT_EQ(f.descriptors.type(), CV_32F);
  for (int i = 0; i < f.size(); ++i) {
    EXPECT_NEAR(cv::norm(f.descriptors.row(i)), 1.0, 1e-5);
    if (i > 0) {
      EXPECT_GE(f.keypoints[static_cast<size_t>(i) - 1].response, f.keypoints[static_cast<size_t>(i)].response);
    }
    EXPECT_GE(f.keypoints[static_cast<size_t>(i)].response, 1e-4f);
    EXPECT_TRUE(f.keypoints[static_cast<size_t>(i)].laplacian_sign == 1 || f.keypoints[static_cast<size_t>(i)].laplacian_sign == -1);
  }
  // max_features keeps exactly the strongest: a prefix of the full list.
  const Features capped = SurfExtractor({.max_features = 40}).Extract(image);
  ASSERT_EQ(capped.size(), 40);
  for (int i = 0; i < 40; ++i) {
    EXPECT_EQ(capped.keypoints[static_cast<size_t>(i)].pt, f.keypoints[static_cast<size_t>(i)].pt);
    EXPECT_EQ(cv::norm(capped.descriptors.row(i), f.descriptors.row(i)), 0.0);
  }
  // A higher threshold keeps a subset.
  const std::vector<Keypoint> strong = SurfExtractor({.hessian_threshold = 1e-3}).Detect(image);
  EXPECT_LT(strong.size(), f.keypoints.size());
  for (const Keypoint& kp : strong) EXPECT_GE(kp.response, 1e-3f);
}

TEST(Surf, IdenticalForEveryThreadCount) {
  const cv::Mat image = RandomTexture({300, 220}, 300, 51);
  const Features one = SurfExtractor({.num_threads = 1}).Extract(image);
  const Features three = SurfExtractor({.num_threads = 3}).Extract(image);
  ASSERT_EQ(one.size(), three.size());
  for (int i = 0; i < one.size(); ++i) {
    EXPECT_EQ(one.keypoints[static_cast<size_t>(i)].pt, three.keypoints[static_cast<size_t>(i)].pt);
    EXPECT_EQ(one.keypoints[static_cast<size_t>(i)].angle, three.keypoints[static_cast<size_t>(i)].angle);
  }
  EXPECT_EQ(cv::norm(one.descriptors, three.descriptors, cv::NORM_INF), 0.0);
}

TEST(Surf, EightBitSixteenBitAndFloatInputsAgree) {
  const cv::Mat image = RandomTexture({240, 200}, 200, 61);
  cv::Mat as_float, as_16;
  image.convertTo(as_float, CV_32F, 1.0 / 255.0);
  image.convertTo(as_16, CV_16U, 257.0);  // 255 · 257 = 65535
  const SurfExtractor surf;
  const Features a = surf.Extract(image), b = surf.Extract(as_float), c = surf.Extract(as_16);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), c.size());
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_LT(cv::norm(a.keypoints[static_cast<size_t>(i)].pt - b.keypoints[static_cast<size_t>(i)].pt), 1e-3);
    EXPECT_LT(cv::norm(a.descriptors.row(i), b.descriptors.row(i)), 1e-3);
    EXPECT_LT(cv::norm(a.descriptors.row(i), c.descriptors.row(i)), 1e-3);
  }
}

TEST(Surf, MaskBordersAndDegenerateImages) {
  const cv::Mat image = RandomTexture({200, 160}, 200, 71);
  cv::Mat mask(image.size(), CV_8U, cv::Scalar(0));
  mask(cv::Rect(0, 0, 100, 160)).setTo(255);
  const Features masked = SurfExtractor().Extract(image, mask);
  ASSERT_GT(masked.size(), 10);
  for (const Keypoint& kp : masked.keypoints) EXPECT_LT(std::lround(kp.pt.x), 100);

  // Flat and tiny images have no blobs; nothing breaks.
  EXPECT_TRUE(SurfExtractor().Extract(cv::Mat(120, 120, CV_8U, cv::Scalar(77))).empty());
  EXPECT_TRUE(SurfExtractor().Extract(cv::Mat(20, 300, CV_8U, cv::Scalar(0))).empty());
  EXPECT_EQ(SurfExtractor().Extract(cv::Mat(20, 300, CV_8U, cv::Scalar(0))).descriptors.cols, 64);

  // Keypoints whose window crosses the border (or lies mostly outside) still
  // get a finite unit descriptor.
  std::vector<Keypoint> edge(4);
  edge[0].pt = {2.0f, 80.0f};
  edge[1].pt = {199.0f, 0.0f};
  edge[2].pt = {-5.0f, -5.0f};
  edge[3].pt = {100.0f, 150.0f};
  for (Keypoint& kp : edge) kp.scale = 4.0f;
  for (bool upright : {false, true}) {
    const Features f = SurfExtractor({.upright = upright}).Describe(image, edge);
    for (int i = 0; i < f.size(); ++i) {
      EXPECT_TRUE(cv::checkRange(f.descriptors.row(i)));
      EXPECT_NEAR(cv::norm(f.descriptors.row(i)), 1.0, 1e-4) << i;
    }
  }
}

TEST(Surf, RejectsBadOptions) {
  // Without a live binder the message names the struct and its field.
  const auto message = [](const SurfOptions& options) {
    return testing::ErrorMessage([&] { SurfExtractor s(options); });
  };
  EXPECT_EQ(message({.hessian_threshold = -1.0}).rfind("SurfOptions: hessian_threshold: expected", 0), 0);
  EXPECT_EQ(message({.num_octaves = 0}).rfind("SurfOptions: num_octaves: expected", 0), 0);
  EXPECT_EQ(message({.initial_step = 5}).rfind("SurfOptions: initial_step: expected", 0), 0);
}

// ----------------------------------------------------------------------------
// Validation on real rover images warped by known homographies
//
// Repeatability (Mikolajczyk & Schmid, IJCV 2005; Mikolajczyk et al., IJCV
// 2005): among the keypoints of A and B that lie in the part both images see
// (8 px inside each image after mapping), the fraction with a one-to-one
// partner within 2.5 px of its mapped position whose scale overlaps: the
// circles of radii σ_A · sqrt|det J_H| and σ_B, concentric, overlap with an
// error 1 - (r_min / r_max)² of at most 40 %. Matching precision: the
// fraction of ratio-test (0.8) mutual matches whose B keypoint lies within
// 3 px of H(A keypoint); matching score: correct matches over the common
// keypoint count.

cv::Point2d Apply(const cv::Matx33d& h, const cv::Point2d& p) {
  const cv::Vec3d q = h * cv::Vec3d(p.x, p.y, 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

double LocalScale(const cv::Matx33d& h, const cv::Point2d& p) {
  const double e = 0.5;
  const cv::Point2d a = Apply(h, {p.x - e, p.y}), b = Apply(h, {p.x + e, p.y});
  const cv::Point2d c = Apply(h, {p.x, p.y - e}), d = Apply(h, {p.x, p.y + e});
  const double j00 = (b.x - a.x) / (2 * e), j10 = (b.y - a.y) / (2 * e);
  const double j01 = (d.x - c.x) / (2 * e), j11 = (d.y - c.y) / (2 * e);
  return std::sqrt(std::fabs(j00 * j11 - j01 * j10));
}

bool InsideWithMargin(const cv::Point2d& p, cv::Size size, double margin) {
  return p.x >= margin && p.y >= margin && p.x <= size.width - 1 - margin && p.y <= size.height - 1 - margin;
}

// Rotation by `angle` and zoom `scale` about the image centre, then a
// projective row (px, py) and a shift: maps A pixels to B pixels.
cv::Matx33d MakeHomography(cv::Size size, double angle, double scale, double px, double py, double tx, double ty) {
  const double cx = (size.width - 1) / 2.0, cy = (size.height - 1) / 2.0;
  const cv::Matx33d to_centre(1, 0, -cx, 0, 1, -cy, 0, 0, 1), back(1, 0, cx + tx, 0, 1, cy + ty, 0, 0, 1);
  const double c = std::cos(angle) * scale, s = std::sin(angle) * scale;
  const cv::Matx33d rotate_scale(c, -s, 0, s, c, 0, 0, 0, 1), projective(1, 0, 0, 0, 1, 0, px, py, 1);
  return back * projective * rotate_scale * to_centre;
}

// B = gain · A(H⁻¹ x) + bias + N(0, noise²), 8-bit; outside A reflected, so
// the border brings no artificial edge (those parts are outside the common
// region anyway).
cv::Mat WarpImage(const cv::Mat& a, const cv::Matx33d& h, double gain, double bias, double noise, uint32_t seed) {
  cv::Mat warped;
  cv::warpPerspective(a, warped, cv::Mat(h), a.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT_101);
  cv::Mat f;
  warped.convertTo(f, CV_32F, gain, bias);
  cv::Mat n(f.size(), CV_32F);
  cv::RNG(seed).fill(n, cv::RNG::NORMAL, 0.0, noise);
  f += n;
  cv::Mat out;
  f.convertTo(out, CV_8U);
  return out;
}

struct Scores {
  int common = 0;           // min(common keypoints of A, of B)
  int correspondences = 0;  // repeated keypoints
  int matches = 0;
  int correct = 0;
  void Add(const Scores& o) {
    common += o.common;
    correspondences += o.correspondences;
    matches += o.matches;
    correct += o.correct;
  }
  double repeatability() const { return common ? static_cast<double>(correspondences) / common : 0.0; }
  double precision() const { return matches ? static_cast<double>(correct) / matches : 0.0; }
  double matching_score() const { return common ? static_cast<double>(correct) / common : 0.0; }
};

Scores EvaluatePair(const Features& fa, const Features& fb, const cv::Matx33d& h, cv::Size size) {
  constexpr double kMargin = 8.0, kRepeatPx = 2.5, kMaxOverlapError = 0.4, kMatchPx = 3.0;
  const cv::Matx33d h_inv = h.inv();
  std::vector<int> in_a, in_b;
  std::vector<cv::Point2d> mapped;
  std::vector<double> mapped_scale;
  std::vector<char> common_a(static_cast<size_t>(fa.size()), 0);
  for (int i = 0; i < fa.size(); ++i) {
    const cv::Point2d p(fa.keypoints[static_cast<size_t>(i)].pt);
    const cv::Point2d q = Apply(h, p);
    if (!InsideWithMargin(p, size, kMargin) || !InsideWithMargin(q, size, kMargin)) continue;
    common_a[static_cast<size_t>(i)] = 1;
    in_a.push_back(i);
    mapped.push_back(q);
    mapped_scale.push_back(fa.keypoints[static_cast<size_t>(i)].scale * LocalScale(h, p));
  }
  for (int j = 0; j < fb.size(); ++j) {
    const cv::Point2d p(fb.keypoints[static_cast<size_t>(j)].pt);
    if (InsideWithMargin(p, size, kMargin) && InsideWithMargin(Apply(h_inv, p), size, kMargin)) in_b.push_back(j);
  }
  Scores s;
  s.common = static_cast<int>(std::min(in_a.size(), in_b.size()));
  // One-to-one correspondences, closest first.
  struct Candidate {
    double distance;
    int a, b;
  };
  std::vector<Candidate> candidates;
  for (size_t x = 0; x < in_a.size(); ++x) {
    for (int j : in_b) {
      const Keypoint& kb = fb.keypoints[static_cast<size_t>(j)];
      const double d = std::hypot(mapped[x].x - kb.pt.x, mapped[x].y - kb.pt.y);
      if (d > kRepeatPx) continue;
      const double r = std::min<double>(mapped_scale[x], kb.scale) / std::max<double>(mapped_scale[x], kb.scale);
      if (1.0 - r * r > kMaxOverlapError) continue;
      candidates.push_back({d, static_cast<int>(x), j});
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& p, const Candidate& q) {
    return p.distance != q.distance ? p.distance < q.distance : (p.a != q.a ? p.a < q.a : p.b < q.b);
  });
  std::vector<char> used_a(in_a.size(), 0), used_b(static_cast<size_t>(fb.size()), 0);
  for (const Candidate& c : candidates) {
    if (used_a[static_cast<size_t>(c.a)] || used_b[static_cast<size_t>(c.b)]) continue;
    used_a[static_cast<size_t>(c.a)] = used_b[static_cast<size_t>(c.b)] = 1;
    ++s.correspondences;
  }
  for (const Match& m : MatchDescriptors(fa, fb, MatchOptions{})) {
    if (!common_a[static_cast<size_t>(m.query)]) continue;
    ++s.matches;
    const cv::Point2d q = Apply(h, cv::Point2d(fa.keypoints[static_cast<size_t>(m.query)].pt));
    const cv::Point2f& pb = fb.keypoints[static_cast<size_t>(m.train)].pt;
    if (std::hypot(q.x - pb.x, q.y - pb.y) <= kMatchPx) ++s.correct;
  }
  return s;
}

struct Warp {
  const char* name;
  cv::Matx33d h;
  double gain, bias, noise;
};

TEST(SurfValidation, RepeatabilityAndMatchingPrecisionOnWarpedDevonImages) {
  TRV_REQUIRE_DATA("devon_island");
  const std::filesystem::path dir = testing::DataDir() / "devon_island" / "images";
  std::vector<cv::Mat> frames;
  for (const char* name : {"grey-rectified-left-000010.pgm", "grey-rectified-left-000050.pgm",
                           "grey-rectified-left-000090.pgm"}) {
    cv::Mat image = cv::imread((dir / name).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(image.empty()) << (dir / name);
    frames.push_back(image);
    if (kSanitized) break;
  }
  const cv::Size size = frames[0].size();
  const double deg = kPi / 180.0;
  const std::vector<Warp> warps = {
      {"rotation 20°", MakeHomography(size, 20 * deg, 1.0, 0, 0, 0, 0), 1.0, 0.0, 2.0},
      {"zoom 0.8", MakeHomography(size, 0, 0.8, 0, 0, 0, 0), 1.0, 0.0, 2.0},
      {"zoom 1.25", MakeHomography(size, 0, 1.25, 0, 0, 0, 0), 1.0, 0.0, 2.0},
      {"8° + 1.1 + perspective", MakeHomography(size, 8 * deg, 1.1, 2e-4, -3e-4, 0, 0), 1.0, 0.0, 2.0},
      {"shift + gain 0.7 + noise 4", MakeHomography(size, 0, 1.0, 0, 0, 0.37, -0.21), 0.7, 30.0, 4.0},
  };
  FeatureOptions options;
  options.surf.max_features = options.sift.max_features = options.orb.max_features = 1000;
  const std::vector<std::string> names = {"surf", "usurf", "sift", "orb"};
  std::vector<Scores> total(names.size());
  std::vector<std::vector<Scores>> per_warp(names.size(), std::vector<Scores>(warps.size()));
  for (size_t d = 0; d < names.size(); ++d) {
    const std::unique_ptr<FeatureExtractor> extractor = MakeFeatureExtractor(names[d], options);
    for (size_t f = 0; f < frames.size(); ++f) {
      const Features fa = extractor->Extract(frames[f]);
      for (size_t w = 0; w < warps.size(); ++w) {
        const cv::Mat b = WarpImage(frames[f], warps[w].h, warps[w].gain, warps[w].bias, warps[w].noise,
                                    static_cast<uint32_t>(100 + 10 * f + w));
        const Scores s = EvaluatePair(fa, extractor->Extract(b), warps[w].h, size);
        per_warp[d][w].Add(s);
        total[d].Add(s);
      }
    }
  }
  // The table (docs/features.md quotes it).
  std::printf("\n%-28s", "repeatability / precision");
  for (const std::string& n : names) std::printf(" %14s", n.c_str());
  std::printf("\n");
  for (size_t w = 0; w < warps.size(); ++w) {
    std::printf("%-28s", warps[w].name);
    for (size_t d = 0; d < names.size(); ++d) {
      std::printf("    %.2f / %.2f", per_warp[d][w].repeatability(), per_warp[d][w].precision());
    }
    std::printf("\n");
  }
  std::printf("%-28s", "all pairs");
  for (size_t d = 0; d < names.size(); ++d) std::printf("    %.2f / %.2f", total[d].repeatability(), total[d].precision());
  std::printf("\n%-28s", "matching score");
  for (size_t d = 0; d < names.size(); ++d) std::printf("           %.2f", total[d].matching_score());
  std::printf("\n%-28s", "correct matches");
  for (size_t d = 0; d < names.size(); ++d) std::printf("         %6d", total[d].correct);
  std::printf("\n\n");

  const Scores& surf = total[0];
  const Scores& usurf = total[1];
  const Scores& sift = total[2];
  // SURF within a sensible margin of SIFT (Bay et al. report the two
  // comparable; on these pairs SIFT's upsampled base octave keeps more of the
  // smallest blobs under zoom, and SURF's box filters lose some under rotation).
  EXPECT_GT(surf.repeatability(), sift.repeatability() - 0.12);
  EXPECT_GT(surf.precision(), sift.precision() - 0.06);
  EXPECT_GT(surf.repeatability(), 0.5);
  EXPECT_GT(surf.precision(), 0.9);
  EXPECT_GT(surf.matching_score(), 0.35);
  // U-SURF: as good as SURF where the camera does not roll (all warps but
  // the 20° rotation), and still usable at 20°.
  for (size_t w = 1; w < warps.size(); ++w) {
    EXPECT_GT(per_warp[1][w].precision(), per_warp[0][w].precision() - 0.03) << warps[w].name;
  }
  EXPECT_GT(usurf.precision(), 0.85);
}

}  // namespace
}  // namespace traverse
