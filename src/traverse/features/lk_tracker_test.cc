// The LK tracker on images with a known motion: a smooth random texture
// rendered twice, the second time shifted by a known sub-pixel translation,
// so every point's true position is known; then a patch changed in the
// second image, which the forward-backward check must catch.
#include "traverse/features/lk_tracker.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "test_support.h"

namespace traverse {
namespace {

struct Blob {
  double x, y, sigma, amplitude;
};

std::vector<Blob> RandomBlobs(cv::Size size, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-20, size.width + 20), uy(-20, size.height + 20), us(2.0, 4.0),
      ua(-100, 100);
  std::vector<Blob> blobs(static_cast<size_t>(count));
  for (Blob& b : blobs) b = {ux(rng), uy(rng), us(rng), ua(rng)};
  return blobs;
}

// The texture seen by a camera moved by (dx, dy): pixel (x, y) shows the
// scene at (x - dx, y - dy), so scene point p appears at p + (dx, dy).
// Band-limited (blobs of σ >= 2 px), so interpolation is nearly exact and
// the 8-bit rounding is the only noise.
cv::Mat Render(cv::Size size, const std::vector<Blob>& blobs, double dx, double dy) {
  cv::Mat image(size, CV_64F, cv::Scalar(128));
  for (const Blob& b : blobs) {
    const double cx = b.x + dx, cy = b.y + dy;
    const int r = static_cast<int>(std::ceil(4 * b.sigma));
    const int x0 = std::max(0, static_cast<int>(cx) - r), x1 = std::min(size.width - 1, static_cast<int>(cx) + r);
    const int y0 = std::max(0, static_cast<int>(cy) - r), y1 = std::min(size.height - 1, static_cast<int>(cy) + r);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const double d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
        image.at<double>(y, x) += b.amplitude * std::exp(-d2 / (2 * b.sigma * b.sigma));
      }
    }
  }
  cv::Mat out;
  image.convertTo(out, CV_8U);
  return out;
}

std::vector<cv::Point2f> Grid(cv::Size size, int step, int margin) {
  std::vector<cv::Point2f> points;
  for (int y = margin; y < size.height - margin; y += step) {
    for (int x = margin; x < size.width - margin; x += step) points.emplace_back(x + 0.25f, y + 0.5f);
  }
  return points;
}

const cv::Size kSize(320, 240);

class LkShift : public ::testing::Test {
 protected:
  void SetUp() override {
    blobs_ = RandomBlobs(kSize, 2000, 7);
    a_ = Render(kSize, blobs_, 0.0, 0.0);
  }
  std::vector<Blob> blobs_;
  cv::Mat a_;
  LkTrackerOptions options_;  // 9 px window, 3 levels, 0.3 px forward-backward
};

// The tracked points' distances to the truth [px], and how many were kept.
struct Accuracy {
  int tracked = 0;
  double median = 0.0, worst = 0.0;
};

Accuracy Measure(const std::vector<cv::Point2f>& points, const std::vector<LkTrack>& tracks, double dx, double dy) {
  std::vector<double> errors;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!tracks[i].ok) continue;
    errors.push_back(std::hypot(tracks[i].point.x - (points[i].x + dx), tracks[i].point.y - (points[i].y + dy)));
  }
  Accuracy a;
  a.tracked = static_cast<int>(errors.size());
  if (errors.empty()) return a;
  std::sort(errors.begin(), errors.end());
  a.median = errors[errors.size() / 2];
  a.worst = errors.back();
  return a;
}

// OpenCV's LK carries patches and gradients in 16-bit fixed point and
// interpolates bilinearly, which leaves a few thousandths to hundredths of
// a pixel on 8-bit images: measured on this texture with the 9 px window,
// median 0.010 px and worst 0.044 px (15 px: 0.007 and 0.018).
TEST_F(LkShift, SubPixelTranslationFromTheStartingPoint) {
  const double dx = 0.37, dy = -0.81;
  const cv::Mat b = Render(kSize, blobs_, dx, dy);
  const std::vector<cv::Point2f> points = Grid(kSize, 16, 24);
  const std::vector<LkTrack> tracks =
      TrackPoints(BuildLkPyramid(a_, options_), BuildLkPyramid(b, options_), points, points, options_);
  ASSERT_EQ(tracks.size(), points.size());
  for (const LkTrack& t : tracks) {
    if (t.ok) {
      EXPECT_LE(t.fb_error_px, options_.max_fb_error_px);
    }
  }
  const Accuracy a = Measure(points, tracks, dx, dy);
  EXPECT_GE(a.tracked, 0.97 * static_cast<double>(points.size()));  // the rest: too flat a window
  EXPECT_LT(a.median, 0.015);
  EXPECT_LT(a.worst, 0.06);
}

TEST_F(LkShift, LargerMotionThroughThePyramid) {
  // 11.5 px from the starting guess: beyond a 9 px window at the base,
  // within reach from level 3.
  const double dx = 9.6, dy = 6.3;
  const cv::Mat b = Render(kSize, blobs_, dx, dy);
  const std::vector<cv::Point2f> points = Grid(kSize, 16, 32);
  const std::vector<LkTrack> tracks =
      TrackPoints(BuildLkPyramid(a_, options_), BuildLkPyramid(b, options_), points, points, options_);
  const Accuracy a = Measure(points, tracks, dx, dy);
  EXPECT_GE(a.tracked, 0.95 * static_cast<double>(points.size()));
  EXPECT_LT(a.median, 0.015);
  EXPECT_LT(a.worst, 0.06);
  // From the base level alone the window cannot reach that far.
  LkTrackerOptions base_only = options_;
  base_only.levels = 0;
  base_only.backward_levels = 0;
  const std::vector<LkTrack> from_base =
      TrackPoints(BuildLkPyramid(a_, options_), BuildLkPyramid(b, options_), points, points, base_only);
  const Accuracy b0 = Measure(points, from_base, dx, dy);
  EXPECT_LT(b0.tracked, a.tracked / 2);
}

TEST_F(LkShift, ChangedPatchFailsTheForwardBackwardCheck) {
  const double dx = 0.37, dy = -0.81;
  cv::Mat b = Render(kSize, blobs_, dx, dy);
  // The scene at `target` is covered in the second image by a different
  // texture (another part of the scene), as a rock edge or the rover's own
  // shadow would; the forward pass still finds a best fit somewhere, but it
  // does not lead back.
  const cv::Point2f target(160.25f, 120.5f);
  const cv::Rect cover(148, 108, 25, 25);
  Render(kSize, blobs_, 61.0, -43.0)(cover).copyTo(b(cover));
  const std::vector<cv::Point2f> points = {target, {80.25f, 60.5f}, {240.25f, 180.5f}};
  const std::vector<LkTrack> tracks =
      TrackPoints(BuildLkPyramid(a_, options_), BuildLkPyramid(b, options_), points, points, options_);
  EXPECT_FALSE(tracks[0].ok) << "tracked to " << tracks[0].point << ", back within " << tracks[0].fb_error_px << " px";
  for (size_t i = 1; i < points.size(); ++i) {
    ASSERT_TRUE(tracks[i].ok) << i;
    EXPECT_NEAR(tracks[i].point.x, points[i].x + dx, 0.05);
    EXPECT_NEAR(tracks[i].point.y, points[i].y + dy, 0.05);
  }
  // Without the check the changed patch is reported as tracked, to the wrong place.
  LkTrackerOptions forward_only = options_;
  forward_only.forward_backward = false;
  const std::vector<LkTrack> unchecked =
      TrackPoints(BuildLkPyramid(a_, options_), BuildLkPyramid(b, options_), points, points, forward_only);
  EXPECT_TRUE(std::isnan(unchecked[0].fb_error_px));
  EXPECT_TRUE(unchecked[0].ok);  // 4 px off the truth, as measured
  EXPECT_EQ(unchecked[0].point, tracks[0].point);
  EXPECT_GT(tracks[0].fb_error_px, 1.0f);  // 3.3 px back from where it started
}

TEST_F(LkShift, FlatPatchAndPointsOutsideTheImageFail) {
  cv::Mat b = Render(kSize, blobs_, 0.5, 0.5);
  cv::Mat flat = a_.clone();
  flat(cv::Rect(100, 100, 40, 40)).setTo(cv::Scalar(90));
  const std::vector<cv::Point2f> points = {{120.0f, 120.0f}, {200.0f, 100.0f}};
  const std::vector<cv::Point2f> guesses = {{120.0f, 120.0f}, {-30.0f, 100.0f}};
  const std::vector<LkTrack> tracks =
      TrackPoints(BuildLkPyramid(flat, options_), BuildLkPyramid(b, options_), points, guesses, options_);
  EXPECT_FALSE(tracks[0].ok);  // no texture in the window: the minimum eigenvalue test
  EXPECT_FALSE(tracks[1].ok);  // started outside the image
}

// The VO's two uses must stay what they were: the tracker is one
// cv::calcOpticalFlowPyrLK call per pass with these settings.
TEST_F(LkShift, SameAsCallingOpenCvDirectly) {
  const cv::Mat b = Render(kSize, blobs_, 1.3, 0.4);
  const int w = options_.window_px;
  std::vector<cv::Mat> pa, pb;
  cv::buildOpticalFlowPyramid(a_, pa, cv::Size(w, w), options_.levels);
  cv::buildOpticalFlowPyramid(b, pb, cv::Size(w, w), options_.levels);
  const std::vector<cv::Point2f> from = Grid(kSize, 23, 20);
  std::vector<cv::Point2f> guess = from;
  for (cv::Point2f& g : guess) g += cv::Point2f(0.9f, 0.2f);
  const cv::TermCriteria stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.001);
  std::vector<cv::Point2f> to = guess, back = from;
  std::vector<uchar> status, back_status;
  std::vector<float> error;
  cv::calcOpticalFlowPyrLK(pa, pb, from, to, status, error, cv::Size(w, w), options_.levels, stop,
                           cv::OPTFLOW_USE_INITIAL_FLOW, 1e-3);
  cv::calcOpticalFlowPyrLK(pb, pa, to, back, back_status, error, cv::Size(w, w), 1, stop,
                           cv::OPTFLOW_USE_INITIAL_FLOW, 1e-3);
  const std::vector<LkTrack> t =
      TrackPoints(BuildLkPyramid(a_, options_), BuildLkPyramid(b, options_), from, guess, options_);
  for (size_t i = 0; i < from.size(); ++i) {
    EXPECT_EQ(t[i].point, to[i]);
    const float ex = back[i].x - from[i].x, ey = back[i].y - from[i].y;
    EXPECT_EQ(t[i].ok, status[i] && back_status[i] && ex * ex + ey * ey <= 0.3f * 0.3f);
  }
}

TEST(LkTrackerOptions, RejectsBadSettingsByName) {
  EXPECT_NO_THROW(LkTrackerOptions{}.Check());
  const auto field = [](auto change) {
    LkTrackerOptions o;
    change(o);
    return testing::OptionErrorField([&] { o.Check(); });
  };
  EXPECT_EQ(field([](LkTrackerOptions& o) { o.window_px = 8; }), "LkTrackerOptions.window_px");
  EXPECT_EQ(field([](LkTrackerOptions& o) { o.levels = -1; }), "LkTrackerOptions.levels");
  EXPECT_EQ(field([](LkTrackerOptions& o) { o.backward_levels = 4; }), "LkTrackerOptions.backward_levels");
  EXPECT_EQ(field([](LkTrackerOptions& o) { o.max_fb_error_px = 0.0f; }), "LkTrackerOptions.max_fb_error_px");
  EXPECT_EQ(field([](LkTrackerOptions& o) { o.max_iterations = 0; }), "LkTrackerOptions.max_iterations");
  LkTrackerOptions o;
  o.window_px = 8;
  EXPECT_EQ(testing::ErrorMessage([&] { o.Check(); }),
            "LkTrackerOptions: window_px: expected an odd window side >= 3 [px], got 8");
}

TEST(LkPyramid, RecordsItsWindowAndLevels) {
  const LkPyramid p = BuildLkPyramid(cv::Mat(240, 320, CV_8U, cv::Scalar(9)), {.window_px = 7, .levels = 2});
  EXPECT_EQ(p.window_px(), 7);
  EXPECT_EQ(p.levels(), 2);
  EXPECT_EQ(p.image_size(), cv::Size(320, 240));
  EXPECT_TRUE(LkPyramid().empty());
}

}  // namespace
}  // namespace traverse
