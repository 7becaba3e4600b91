// Stereo VO from images: the simulator renders the polygon terrain through a
// Devon-like rectified rig at two known poses; the estimated motion must be
// the ground-truth one.
#include "traverse/odometry/stereo_vo.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "traverse/geometry/se3.h"
#include "traverse/sim/render.h"
#include "traverse/sim/terrain.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr int kWidth = 640, kHeight = 480;

PinholeCamera Camera() {
  const double f = (kWidth / 2.0) / std::tan(35.0 * kDeg);
  return PinholeCamera(f, f, (kWidth - 1) / 2.0, (kHeight - 1) / 2.0, kWidth, kHeight);
}

// A camera 1 m above the ground at (x, y) heading `yaw`, looking 20° down.
Rigid3d SiteFromCamera(const sim::Surface& s, double x, double y, double yaw) {
  const Eigen::Matrix3d rover(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                              Eigen::AngleAxisd(20.0 * kDeg, Eigen::Vector3d::UnitY()));
  return Rigid3d(Eigen::Matrix3d(rover * RoverFromForwardCameraRotation()),
                 Eigen::Vector3d(x, y, s.SmoothHeight(x, y) + 1.0));
}

struct StereoImages {
  cv::Mat left, right;
};

StereoImages RenderPair(const sim::BakedSurface& terrain, const Rigid3d& site_from_left, int frame) {
  sim::RenderOptions o;
  o.frame = frame;
  o.num_threads = 2;
  o.exposure_mode = sim::ExposureMode::kFixed;
  const Rigid3d left_from_right(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.24, 0.0, 0.0));
  StereoImages out;
  out.left = sim::Render(terrain, Camera(), site_from_left, sim::Lighting{}, o).image;
  o.frame = frame + 1000;  // independent sensor noise in the right camera
  out.right = sim::Render(terrain, Camera(), site_from_left * left_from_right, sim::Lighting{}, o).image;
  return out;
}

RectifiedGeometry Geometry() {
  const PinholeCamera c = Camera();
  return {c.fx(), c.fy(), c.cx(), c.cy(), 0.24};
}

class RenderedSteps : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    terrain_ = new sim::Terrain(sim::TerrainOptions{});
    // A 20 cm step forward with a 2° turn left, as a rover between frames.
    poses_ = new std::vector<Rigid3d>{SiteFromCamera(*terrain_, 10.0, 0.0, 0.0),
                                      SiteFromCamera(*terrain_, 10.2, 0.003, 2.0 * kDeg),
                                      SiteFromCamera(*terrain_, 10.4, 0.012, 4.0 * kDeg)};
    // Rendered once per build and shared by this suite's test processes.
    const std::filesystem::path dir =
        testing::SharedFixture("vo-rendered-steps", testing::SelfExecutable(), [](const std::filesystem::path& d) {
          const sim::BakedSurface baked(*terrain_);  // as `traverse simulate` renders
          for (size_t k = 0; k < poses_->size(); ++k) {
            const StereoImages pair = RenderPair(baked, (*poses_)[k], static_cast<int>(k));
            cv::imwrite((d / ("left" + std::to_string(k) + ".png")).string(), pair.left);
            cv::imwrite((d / ("right" + std::to_string(k) + ".png")).string(), pair.right);
          }
        });
    images_ = new std::vector<StereoImages>;
    for (size_t k = 0; k < poses_->size(); ++k) {
      images_->push_back({cv::imread((dir / ("left" + std::to_string(k) + ".png")).string(), cv::IMREAD_GRAYSCALE),
                          cv::imread((dir / ("right" + std::to_string(k) + ".png")).string(), cv::IMREAD_GRAYSCALE)});
    }
  }
  static void TearDownTestSuite() {
    delete images_;
    delete poses_;
    delete terrain_;
  }
  static Rigid3d TrueMotion(size_t a, size_t b) { return (*poses_)[a].Inverse() * (*poses_)[b]; }

  static sim::Terrain* terrain_;
  static std::vector<Rigid3d>* poses_;
  static std::vector<StereoImages>* images_;
};
sim::Terrain* RenderedSteps::terrain_ = nullptr;
std::vector<Rigid3d>* RenderedSteps::poses_ = nullptr;
std::vector<StereoImages>* RenderedSteps::images_ = nullptr;

void ExpectMotionNear(const Rigid3d& est, const Rigid3d& gt, double metres, double degrees) {
  EXPECT_LT((est.translation - gt.translation).norm(), metres)
      << "estimated " << est.translation.transpose() << " true " << gt.translation.transpose();
  EXPECT_LT(RotationAngle(est.rotation.conjugate() * gt.rotation), degrees * kDeg);
}

TEST_F(RenderedSteps, EveryDetectorRecoversTheRenderedMotion) {
  for (const auto& [name, detector] : kFeatureDetectorNames) {
    SCOPED_TRACE(name);
    StereoVoOptions options;
    options.detector = detector;
    StereoVisualOdometry vo(Geometry(), options);
    const StereoVoStep first = vo.Process(0, (*images_)[0].left, (*images_)[0].right);
    EXPECT_TRUE(first.first);
    EXPECT_FALSE(first.ok);
    EXPECT_TRUE(first.became_reference);
    EXPECT_GT(first.stereo_points, 50);
    for (size_t k = 1; k < images_->size(); ++k) {
      const StereoVoStep step = vo.Process(static_cast<int64_t>(k), (*images_)[k].left, (*images_)[k].right);
      ASSERT_TRUE(step.ok) << step.reason;
      EXPECT_EQ(step.reference_id, static_cast<int64_t>(k - 1));
      EXPECT_GT(step.inliers, 20);
      // 20 cm steps: within 2 mm (1 %) and 0.05° (observed at 640x480:
      // about 0.5 mm and 0.01° per step over a 60-frame transect).
      ExpectMotionNear(step.motion, TrueMotion(k - 1, k), 0.002, 0.05);
      // The reported 1σ is consistent with the error: the translation
      // error is within 4σ of each axis' standard deviation summed.
      const double sigma = std::sqrt(step.covariance.topLeftCorner<3, 3>().trace());
      EXPECT_GT(sigma, 1e-5);
      EXPECT_LT((step.motion.translation - TrueMotion(k - 1, k).translation).norm(), 4.0 * sigma + 1e-3);
    }
  }
}

TEST_F(RenderedSteps, DescriptorStereoMatchingAndAMotionPriorAgree) {
  StereoVoOptions options;
  options.stereo_matching = StereoMatching::kDescriptor;
  StereoVisualOdometry vo(Geometry(), options);
  vo.Process(0, (*images_)[0].left, (*images_)[0].right);
  // A prior 3 cm and 1° off the truth: the 40 px window still holds the match.
  const Rigid3d prior = TrueMotion(0, 1) * Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(1.0 * kDeg, Eigen::Vector3d::UnitY())),
                                                    Eigen::Vector3d(0.02, 0.0, 0.02));
  const StereoVoStep step = vo.Process(1, (*images_)[1].left, (*images_)[1].right, prior);
  ASSERT_TRUE(step.ok) << step.reason;
  ExpectMotionNear(step.motion, TrueMotion(0, 1), 0.003, 0.08);
}

// With a prior, the reference points no descriptor match found are tracked
// from their predicted positions (LK, forward-backward checked) and join the
// correspondences; without one nothing is tracked.
TEST_F(RenderedSteps, APriorAddsTrackedPoints) {
  const Rigid3d off(Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * kDeg, Eigen::Vector3d::UnitY())),
                    Eigen::Vector3d(0.0, 0.0, 0.02));
  const Rigid3d prior = TrueMotion(0, 1) * off;
  StereoVisualOdometry with(Geometry(), StereoVoOptions{}), without(Geometry(), StereoVoOptions{});
  with.Process(0, (*images_)[0].left, (*images_)[0].right);
  without.Process(0, (*images_)[0].left, (*images_)[0].right);
  const StereoVoStep a = with.Process(1, (*images_)[1].left, (*images_)[1].right, prior);
  const StereoVoStep b = without.Process(1, (*images_)[1].left, (*images_)[1].right);
  ASSERT_TRUE(a.ok) << a.reason;
  ASSERT_TRUE(b.ok) << b.reason;
  EXPECT_GT(a.tracked, 20);
  EXPECT_EQ(b.tracked, 0);
  EXPECT_GT(a.temporal_matches, b.temporal_matches);
  ExpectMotionNear(a.motion, TrueMotion(0, 1), 0.002, 0.05);
}

TEST_F(RenderedSteps, BlackAndDuplicatedFramesFailAndKeepTheReference) {
  StereoVisualOdometry vo(Geometry(), StereoVoOptions{});
  vo.Process(0, (*images_)[0].left, (*images_)[0].right);
  const cv::Mat black(kHeight, kWidth, CV_8UC1, cv::Scalar(3));
  const StereoVoStep b = vo.Process(1, black, black);
  EXPECT_FALSE(b.ok);
  EXPECT_NE(b.reason.find("black"), std::string::npos) << b.reason;
  EXPECT_FALSE(b.became_reference);
  const StereoVoStep d = vo.Process(2, (*images_)[0].left, (*images_)[0].right);
  EXPECT_FALSE(d.ok);
  EXPECT_NE(d.reason.find("duplicated"), std::string::npos) << d.reason;
  EXPECT_EQ(vo.reference_id(), 0);
  // The next good frame is measured against frame 0: two steps at once.
  const StereoVoStep step = vo.Process(3, (*images_)[2].left, (*images_)[2].right);
  ASSERT_TRUE(step.ok) << step.reason;
  EXPECT_EQ(step.reference_id, 0);
  ExpectMotionNear(step.motion, TrueMotion(0, 2), 0.003, 0.08);
  // Wrong sizes are a failed step, not a crash.
  const StereoVoStep bad = vo.Process(4, (*images_)[2].left, cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)));
  EXPECT_FALSE(bad.ok);
  EXPECT_FALSE(bad.reason.empty());
}

TEST(StereoVoOptions, BadOptionsAndCalibrationAreRefusedByName) {
  StereoVoOptions o;
  o.detector = static_cast<FeatureDetector>(7);
  EXPECT_EQ(testing::ErrorMessage([&] { o.Check(); }).rfind("StereoVoOptions: detector: expected", 0), 0u);
  o = {};
  o.stereo_matching = static_cast<StereoMatching>(7);
  EXPECT_EQ(testing::ErrorMessage([&] { o.Check(); }).rfind("StereoVoOptions: stereo_matching: expected", 0), 0u);
  o = {};
  o.track_max_fb_error_px = 0.0f;
  EXPECT_EQ(testing::ErrorMessage([&] { o.Check(); }).rfind("StereoVoOptions: track_max_fb_error_px: expected", 0), 0u);
  {
    // While a binder lives, the same errors name the flags.
    CLI::App app;
    OptionsBinder binder(&app);
    StereoVoOptions bound;
    bound.Bind(binder);
    const char* argv[] = {"traverse", "--features", "SIFT", "--stereo-matching", "descriptor", "--prior-radius", "0"};
    app.parse(static_cast<int>(std::size(argv)), argv);
    EXPECT_EQ(bound.detector, FeatureDetector::kSift);
    EXPECT_EQ(bound.stereo_matching, StereoMatching::kDescriptor);
    EXPECT_EQ(binder.Settings()["features"], "sift");
    EXPECT_EQ(binder.Settings()["stereo-matching"], "descriptor");
    EXPECT_EQ(testing::ErrorMessage([&] { bound.Check(); }).rfind("--prior-radius: expected", 0), 0u);
  }
  o = {};
  o.track_levels = -1;  // not a command-line option: named by the tracker's options
  EXPECT_NE(testing::ErrorMessage([&] { StereoVisualOdometry(Geometry(), o); }).find("levels"), std::string::npos);
  RectifiedGeometry zero_baseline = Geometry();
  zero_baseline.baseline_m = 0.0;
  EXPECT_NE(testing::ErrorMessage([&] { StereoVisualOdometry(zero_baseline, StereoVoOptions{}); }).find("baseline"),
            std::string::npos);
}

}  // namespace
}  // namespace traverse
