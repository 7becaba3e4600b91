#include "traverse/tracking/target_tracker.h"

#include <cmath>
#include <memory>

#include <gtest/gtest.h>

#include "test_support.h"
#include "traverse/sim/baked_surface.h"
#include "traverse/sim/render.h"
#include "traverse/sim/scenario.h"
#include "traverse/sim/simulate.h"

namespace traverse {
namespace {

using sim::BakedSurface;
using sim::CameraSpec;
using sim::Scenario;
using sim::ScenarioGeometry;
using sim::SimulatedWorld;

// A simulated targeted approach rendered frame by frame: the mast stereo
// pair (already rectified: ideal pinholes side by side) and the true camera
// poses, so every tracked pixel and point can be compared with the exact
// projection of the designated surface point.
class Approach {
 public:
  // With `crop` (x0, y0, width, height), only that window of each image is
  // rendered (a camera with the same focal length, its principal point
  // shifted): the same pixels, at a fraction of the cost.
  explicit Approach(const std::string& resolution, int frames, const cv::Rect& crop = {}) {
    sim::ScenarioOverrides o;
    o.resolution = resolution;
    o.max_frames = frames;
    scenario_ = sim::MakeScenario("target-approach", o);
    world_ = std::make_unique<SimulatedWorld>(scenario_);
    baked_ = std::make_unique<BakedSurface>(world_->surface());
    if (crop.area() > 0) {
      for (size_t c = 0; c < 2; ++c) {
        const PinholeCamera& k = scenario_.cameras[c].intrinsics;
        scenario_.cameras[c].intrinsics =
            PinholeCamera(k.fx(), k.fy(), k.cx() - crop.x, k.cy() - crop.y, crop.width, crop.height);
      }
    }
    left_ = &scenario_.cameras[0];
    right_ = &scenario_.cameras[1];
    // The designation: the pixel where the first left image shows the
    // middle of the rock's face (inside the rock's image, not on its
    // silhouette). The designated surface point is what that pixel shows:
    // its ground-truth depth back-projected gives the ground position, and
    // the surface there (exact, not the renderer's level of detail, whose
    // heights differ by millimetres) the point.
    const Rigid3d cam0 = SiteFromCamera(*left_, 0);
    const Eigen::Vector3d top = world_->placed_rock_surface().RockTop(0);
    const Eigen::Vector3d aim = cam0.Inverse() * Eigen::Vector3d(top.x(), top.y(), top.z() - 0.03);
    const std::optional<Eigen::Vector2d> px = left_->intrinsics.Project(aim);
    designation_ = px->array().round();
    const sim::RenderOptions ro = sim::FrameRenderOptions(scenario_, 600.0, 0, 0, 2);
    const cv::Mat depth = sim::Render(*baked_, left_->intrinsics, cam0, scenario_.lighting, ro).depth;
    const double z = depth.at<float>(static_cast<int>(designation_.y()), static_cast<int>(designation_.x()));
    const Eigen::Vector3d ray = left_->intrinsics.Unproject(designation_);
    const Eigen::Vector3d q = cam0 * (ray / ray.z() * z);
    target_ = Eigen::Vector3d(q.x(), q.y(), world_->surface().Height(q.x(), q.y()));
  }
  const Eigen::Vector2d& designation() const { return designation_; }
  size_t size() const { return world_->geometry().frame_times.size(); }
  Rigid3d SiteFromCamera(const CameraSpec& c, size_t i) const {
    const ScenarioGeometry& g = world_->geometry();
    return world_->SiteFromCamera(c, g.site_from_rover[i].pose, g.mast_azimuth_rad[i], g.mast_elevation_rad[i]);
  }
  cv::Mat Image(const CameraSpec& c, size_t camera_index, size_t i) const {
    const sim::RenderOptions ro = sim::FrameRenderOptions(scenario_, 600.0, static_cast<int64_t>(i), camera_index, 2);
    return sim::Render(*baked_, c.intrinsics, SiteFromCamera(c, i), scenario_.lighting, ro).image;
  }
  cv::Mat Left(size_t i) const { return Image(*left_, 0, i); }
  cv::Mat Right(size_t i) const { return Image(*right_, 1, i); }
  // The designated point in the left camera at frame i.
  Eigen::Vector3d TruePoint(size_t i) const { return SiteFromCamera(*left_, i).Inverse() * target_; }
  // Left camera motion from frame i-1 to frame i, from the truth.
  Rigid3d CurFromPrev(size_t i) const { return SiteFromCamera(*left_, i).Inverse() * SiteFromCamera(*left_, i - 1); }
  RectifiedGeometry Geometry() const {
    const PinholeCamera& k = left_->intrinsics;
    const double b = (right_->head_from_camera.translation - left_->head_from_camera.translation).norm();
    return {k.fx(), k.fy(), k.cx(), k.cy(), b};
  }
  const Scenario& scenario() const { return scenario_; }
  const SimulatedWorld& world() const { return *world_; }

 private:
  Scenario scenario_;
  std::unique_ptr<SimulatedWorld> world_;
  std::unique_ptr<BakedSurface> baked_;
  const CameraSpec* left_ = nullptr;
  const CameraSpec* right_ = nullptr;
  Eigen::Vector3d target_ = Eigen::Vector3d::Zero();
  Eigen::Vector2d designation_ = Eigen::Vector2d::Zero();
};

TEST(TargetTracker, DesignationTriangulatesTheSurfacePoint) {
  const Approach a("320x240", 2);
  TargetTracker tracker(a.Geometry());
  const Eigen::Vector3d truth = a.TruePoint(0);
  // (The renderer's level of detail puts the surface a millimetre or so off
  // the exact one at 10 m: a tenth of a pixel.)
  EXPECT_LT((tracker.Project(truth) - a.designation()).norm(), 0.25);
  const TargetState s = tracker.Designate(a.Left(0), a.Right(0), a.designation());
  EXPECT_EQ(s.status, TargetStatus::kTracked);
  // ~10 m away with a 0.2 m baseline: depth to a few percent.
  EXPECT_NEAR(truth.z(), 10.0, 0.6);
  EXPECT_LT((s.point - truth).norm(), 0.05 * truth.z());
}

TEST(TargetTracker, BadDesignationsAreRefused) {
  const Approach a("320x240", 2);
  const cv::Mat left = a.Left(0), right = a.Right(0);
  TargetTracker tracker(a.Geometry());
  EXPECT_NE(testing::ErrorMessage([&] { tracker.Designate(left, right, {400.0, 100.0}); }).find("inside the 320x240 image"),
            std::string::npos);
  EXPECT_NE(testing::ErrorMessage([&] { tracker.Designate(left, right, {3.0, 100.0}); }).find("inside the image border"),
            std::string::npos);
  // The sky: no texture.
  // The sky: haze and noise, but nothing the two cameras both see.
  const std::string sky = testing::ErrorMessage([&] { tracker.Designate(left, right, {160.0, 25.0}); });
  EXPECT_NE(sky.find("a point with a stereo match"), std::string::npos) << sky;
  // A flat grey patch.
  cv::Mat flat(240, 320, CV_8UC1, cv::Scalar(90));
  EXPECT_NE(testing::ErrorMessage([&] { tracker.Designate(flat, flat, {160.0, 120.0}); }).find("a textured point"),
            std::string::npos);
  EXPECT_FALSE(tracker.designated());
  TargetTrackerOptions bad;
  bad.template_sizes_px = {15, 25};
  EXPECT_NE(testing::ErrorMessage([&] { TargetTracker t(a.Geometry(), bad); }).find("strictly decreasing"),
            std::string::npos);
}

// The first 30 frames of the approach (10 m to 6.3 m from the rock) at
// 640x480, with the true camera motion corrupted as dead reckoning would
// (5 % of each step's translation, as from wheel slip, and 0.3° of heading
// per step): the tracker stays locked on the designated point, well inside
// the motion prediction's error. (The whole approach: docs/tracking.md.)
TEST(TargetTracker, FollowsTheDesignatedPointOnTheApproach) {
  const Approach a("640x480", 30, cv::Rect(200, 150, 256, 192));
  ASSERT_EQ(a.size(), 30u);
  TargetTracker tracker(a.Geometry());
  tracker.Designate(a.Left(0), a.Right(0), a.designation());
  double max_px = 0.0;
  TargetState s;
  for (size_t i = 1; i < a.size(); ++i) {
    Rigid3d motion = a.CurFromPrev(i);
    motion.translation *= 1.05;
    motion = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * M_PI / 180, Eigen::Vector3d::UnitY())),
                     Eigen::Vector3d::Zero()) *
             motion;
    s = tracker.Update(a.Left(i), a.Right(i), motion);
    ASSERT_EQ(s.status, TargetStatus::kTracked) << "frame " << i;
    max_px = std::max(max_px, (s.pixel - tracker.Project(a.TruePoint(i))).norm());
  }
  const Eigen::Vector3d truth = a.TruePoint(a.size() - 1);
  const double final_px = (s.pixel - tracker.Project(truth)).norm();
  const double predicted_px = (s.predicted - tracker.Project(truth)).norm();
  EXPECT_LT(final_px, 2.0);
  EXPECT_LT(final_px, 0.5 * predicted_px);  // the image, not the motion estimate, holds the target
  EXPECT_LT(max_px, 3.0);
  EXPECT_LT((s.point - truth).norm(), 0.05 * truth.z());
}

}  // namespace
}  // namespace traverse
