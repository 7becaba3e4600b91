#include "traverse/tracking/landmark_tracker.h"

#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "test_support.h"

namespace traverse {
namespace {

// A fronto-parallel textured plane seen by a camera that approaches it
// along its optical axis and pans: the image at scale s and shift t maps a
// plane point seen at pixel p in the first image to c + s·(p − c) + t
// (c the image centre), exactly. The texture is seeded noise low-passed at
// a few texture pixels and sampled from a 4× finer master with the blur of
// a camera (the designation image is as sharp as every later one).
class Plane {
 public:
  static constexpr int kWidth = 320, kHeight = 240;
  static constexpr double kMasterPerPx = 4.0;  // master pixels per image pixel at scale 1

  Plane() {
    cv::RNG rng(12345);
    master_.create(2048, 2048, CV_32F);
    rng.fill(master_, cv::RNG::NORMAL, 0.0, 1.0);
    cv::GaussianBlur(master_, master_, cv::Size(0, 0), 6.0);
    cv::normalize(master_, master_, 40.0, 200.0, cv::NORM_MINMAX);
  }
  Eigen::Vector2d centre() const { return {0.5 * (kWidth - 1), 0.5 * (kHeight - 1)}; }
  // Where a point seen at `p0` in the first image is at scale s, shift t.
  Eigen::Vector2d Truth(const Eigen::Vector2d& p0, double s, const Eigen::Vector2d& t) const {
    return centre() + s * (p0 - centre()) + t;
  }
  cv::Mat Image(double s, const Eigen::Vector2d& t) const {
    // Image pixel q shows master pixel m0 + k / s · (q − c − t), k = kMasterPerPx.
    const double k = kMasterPerPx / s;
    cv::Mat blurred;
    cv::GaussianBlur(master_, blurred, cv::Size(0, 0), 0.58 * k);  // the camera's blur at this scale
    const Eigen::Vector2d m0(1024.0, 1024.0);
    const cv::Matx23d to_master(k, 0.0, m0.x() - k * (centre().x() + t.x()), 0.0, k,
                                m0.y() - k * (centre().y() + t.y()));
    cv::Mat image;
    cv::warpAffine(blurred, image, to_master, cv::Size(kWidth, kHeight), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                   cv::BORDER_REFLECT);
    cv::RNG noise(static_cast<uint64_t>(1000.0 * s + 7.0 * t.x()));
    cv::Mat n(image.size(), CV_32F);
    noise.fill(n, cv::RNG::NORMAL, 0.0, 1.0);  // 1 DN read noise
    image += n;
    cv::Mat out;
    image.convertTo(out, CV_8U);
    return out;
  }

 private:
  cv::Mat master_;
};

const std::vector<Eigen::Vector2d> kLandmarks = {{130.0, 100.0}, {190.3, 110.7}, {160.0, 130.0}};

// An approach from scale 1 to 3 with a pan: every landmark follows its true
// position to a small fraction of a designation-image pixel, with the
// original templates only.
TEST(LandmarkTracker, FollowsLandmarksThroughAGrowingScaleAndAPan) {
  const Plane plane;
  LandmarkTracker tracker;
  tracker.Designate(plane.Image(1.0, {0.0, 0.0}), kLandmarks);
  double max_error = 0.0;
  for (int i = 1; i <= 20; ++i) {
    const double s = 1.0 + 0.1 * i;
    const Eigen::Vector2d t(-1.5 * i, 0.5 * i);
    const std::vector<LandmarkState>& lm = tracker.Update(plane.Image(s, t), s);
    for (size_t k = 0; k < kLandmarks.size(); ++k) {
      ASSERT_EQ(lm[k].status, LandmarkStatus::kTracked) << "landmark " << k << " at scale " << s;
      EXPECT_GT(lm[k].ncc, 0.9);
      // In designation-image pixels (image px / s): what the range estimate sees.
      max_error = std::max(max_error, (lm[k].pixel - plane.Truth(kLandmarks[k], s, t)).norm() / s);
    }
  }
  EXPECT_LT(max_error, 0.08);  // measured 0.057
  EXPECT_EQ(tracker.updates(), 20);
}

TEST(LandmarkTracker, BadDesignationsNameTheLandmark) {
  const Plane plane;
  const cv::Mat image = plane.Image(1.0, {0.0, 0.0});
  LandmarkTracker tracker;
  const std::string outside = testing::ErrorMessage([&] {
    tracker.Designate(image, {{100.0, 100.0}, {400.0, 100.0}});
  });
  EXPECT_NE(outside.find("--landmarks: landmark 2: expected a pixel inside the 320x240 image, got (400, 100)"),
            std::string::npos)
      << outside;
  const std::string border = testing::ErrorMessage([&] { tracker.Designate(image, {{5.0, 100.0}}); });
  EXPECT_NE(border.find("landmark 1: expected a pixel at least 9 px inside the image border (the 17 px template)"),
            std::string::npos)
      << border;
  cv::Mat flat = image.clone();
  flat(cv::Rect(200, 20, 60, 60)).setTo(90);
  const std::string textureless = testing::ErrorMessage([&] {
    tracker.Designate(flat, {{100.0, 100.0}, {150.0, 120.0}, {230.0, 50.0}});
  });
  EXPECT_NE(textureless.find("landmark 3: expected a textured point"), std::string::npos) << textureless;
  EXPECT_NE(testing::ErrorMessage([&] { tracker.Designate(image, {}); }).find("at least one landmark"),
            std::string::npos);
  // A failed designation leaves nothing designated.
  EXPECT_TRUE(tracker.landmarks().empty());
  EXPECT_NE(testing::ErrorMessage([&] { tracker.Update(image, 1.0); }).find("call Designate first"), std::string::npos);
  LandmarkTrackerOptions bad;
  bad.template_px = 16;
  EXPECT_NE(testing::ErrorMessage([&] { LandmarkTracker t(bad); }).find("LandmarkTrackerOptions: template_px"),
            std::string::npos);
  bad = {};
  bad.min_ncc = 1.0;
  EXPECT_NE(testing::ErrorMessage([&] { LandmarkTracker t(bad); }).find("min_ncc"), std::string::npos);
  // Updates with the wrong number of predictions or an impossible scale.
  tracker.Designate(image, kLandmarks);
  const std::string count = testing::ErrorMessage([&] { tracker.UpdateAt(image, 1.0, {{1.0, 1.0}}); });
  EXPECT_NE(count.find("one predicted pixel per landmark (3), got 1"), std::string::npos) << count;
  EXPECT_NE(testing::ErrorMessage([&] { tracker.Update(image, 0.0); }).find("scale"), std::string::npos);
}

// A landmark covered by something else (a shadow, another object) drops
// below min_ncc and is lost; when the cover goes away it stays lost (never
// re-acquired or invented), while the others keep tracking. A landmark
// that leaves the image is lost too.
TEST(LandmarkTracker, LostLandmarksStayLost) {
  const Plane plane;
  LandmarkTracker tracker;
  tracker.Designate(plane.Image(1.0, {0.0, 0.0}), kLandmarks);
  cv::Mat covered = plane.Image(1.1, {0.0, 0.0});
  const Eigen::Vector2d p0 = plane.Truth(kLandmarks[0], 1.1, {0.0, 0.0});
  cv::Mat other = plane.Image(3.0, {40.0, -30.0});  // the same texture elsewhere: not the landmark
  other(cv::Rect(static_cast<int>(p0.x()) - 20, static_cast<int>(p0.y()) - 20, 41, 41))
      .copyTo(covered(cv::Rect(static_cast<int>(p0.x()) - 20, static_cast<int>(p0.y()) - 20, 41, 41)));
  const std::vector<LandmarkState>& lm = tracker.Update(covered, 1.1);
  EXPECT_EQ(lm[0].status, LandmarkStatus::kLost);
  EXPECT_LT(lm[0].ncc, 0.6);
  EXPECT_EQ(lm[0].lost_at_update, 1);
  EXPECT_EQ(lm[1].status, LandmarkStatus::kTracked);
  EXPECT_EQ(lm[2].status, LandmarkStatus::kTracked);
  const Eigen::Vector2d last = lm[0].pixel;
  tracker.Update(plane.Image(1.2, {0.0, 0.0}), 1.2);  // uncovered again
  EXPECT_EQ(tracker.landmarks()[0].status, LandmarkStatus::kLost);
  EXPECT_EQ(tracker.landmarks()[0].pixel, last);
  EXPECT_EQ(tracker.landmarks()[0].lost_at_update, 1);
  EXPECT_TRUE(tracker.SearchWindows(1.2)[0].empty());
  EXPECT_EQ(tracker.num_tracked(), 2);
  // A pan of 130 px to the right carries landmark 2 (to u ≈ 327) out of
  // the 320 px image and leaves landmark 3 (u ≈ 290) in; the caller
  // predicts the pan.
  const Eigen::Vector2d pan(130.0, 0.0);
  tracker.Update(plane.Image(1.2, pan), 1.2, pan);
  EXPECT_EQ(tracker.landmarks()[1].status, LandmarkStatus::kLost);
  EXPECT_TRUE(std::isnan(tracker.landmarks()[1].ncc));
  EXPECT_EQ(tracker.landmarks()[2].status, LandmarkStatus::kTracked);
  EXPECT_LT((tracker.landmarks()[2].pixel - plane.Truth(kLandmarks[2], 1.2, pan)).norm(), 0.3);
}

// One task per landmark on 1, 2 or 4 threads: bit-identical results.
TEST(LandmarkTracker, ThreadCountDoesNotChangeResults) {
  const Plane plane;
  std::vector<Eigen::Vector2d> many;
  for (int k = 0; k < 6; ++k) many.emplace_back(80.0 + 30.0 * k, 80.0 + 13.7 * (k % 3));
  std::vector<cv::Mat> images;
  for (int i = 1; i <= 4; ++i) images.push_back(plane.Image(1.0 + 0.15 * i, {2.0 * i, -1.0 * i}));
  std::vector<std::vector<LandmarkState>> results;
  for (const int threads : {1, 2, 4}) {
    LandmarkTrackerOptions o;
    o.num_threads = threads;
    LandmarkTracker tracker(o);
    tracker.Designate(plane.Image(1.0, {0.0, 0.0}), many);
    for (int i = 1; i <= 4; ++i) tracker.Update(images[static_cast<size_t>(i - 1)], 1.0 + 0.15 * i);
    results.push_back(tracker.landmarks());
  }
  for (size_t r = 1; r < results.size(); ++r) {
    for (size_t k = 0; k < many.size(); ++k) {
      EXPECT_EQ(results[r][k].status, results[0][k].status);
      EXPECT_EQ(results[r][k].pixel, results[0][k].pixel);  // exactly
      EXPECT_EQ(results[r][k].ncc, results[0][k].ncc);
    }
  }
  for (const LandmarkState& s : results[0]) EXPECT_EQ(s.status, LandmarkStatus::kTracked);
}

}  // namespace
}  // namespace traverse
