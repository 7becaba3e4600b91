#include "traverse/tracking/target_tracker.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

#include "test_support.h"
#include "traverse/sim/baked_surface.h"
#include "traverse/sim/render.h"
#include "traverse/sim/scenario.h"
#include "traverse/sim/simulate.h"
#include "traverse/util/check.h"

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
    // The designation as the simulator makes it: the pixel deepest inside
    // the rock's image in the first left image, and the surface point it
    // shows.
    const Rigid3d cam0 = SiteFromCamera(*left_, 0);
    const sim::RenderOptions ro = sim::FrameRenderOptions(scenario_, 600.0, 0, 0, 2);
    const cv::Mat depth = sim::Render(*baked_, left_->intrinsics, cam0, scenario_.lighting, ro).depth;
    const std::optional<SimulatedWorld::Designation> d = world_->DesignateTarget(left_->intrinsics, cam0, depth);
    TRV_CHECK(d.has_value()) << "the target rock in the first image";
    designation_ = d->pixel;
    target_ = d->point_in_site;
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
  Rigid3d CurFromPrev(size_t i) const { return CurFromPrev(i - 1, i); }
  // From frame i to frame j.
  Rigid3d CurFromPrev(size_t i, size_t j) const {
    return SiteFromCamera(*left_, j).Inverse() * SiteFromCamera(*left_, i);
  }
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
  // The designated point is where the pixel's texture lies, at the exact
  // surface's height; the renderer's level of detail at 10 m (cells of
  // ~2.6 cm at 320x240) puts the rendered face up to a centimetre off it:
  // under half a pixel.
  EXPECT_LT((tracker.Project(truth) - a.designation()).norm(), 0.5);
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

// Closer in (10 m to 2.7 m), where the rock's face turns from side-on to
// seen from above: views 15 stops apart, the motion between them corrupted
// as dead reckoning would (5 % long, 0.3° of heading). The 3D refinement
// holds the designated point where the affine templates alone, fitting a
// plane to a curved, tilting face, drift.
TEST(TargetTracker, The3dRefinementFollowsTheTiltingFace) {
  const Approach a("640x480", 61, cv::Rect(190, 100, 320, 256));
  const std::vector<size_t> frames = {0, 15, 30, 45, 55, 60};
  std::vector<cv::Mat> left, right;
  for (const size_t i : frames) {
    left.push_back(a.Left(i));
    right.push_back(a.Right(i));
  }
  const auto run = [&](bool refine) {
    TargetTrackerOptions o;
    o.refine_3d = refine;
    TargetTracker tracker(a.Geometry(), o);
    tracker.Designate(left[0], right[0], a.designation());
    std::vector<double> errors;
    for (size_t k = 1; k < frames.size(); ++k) {
      Rigid3d motion = a.CurFromPrev(frames[k - 1], frames[k]);
      motion.translation *= 1.05;
      motion = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * M_PI / 180, Eigen::Vector3d::UnitY())),
                       Eigen::Vector3d::Zero()) *
               motion;
      const TargetState s = tracker.Update(left[k], right[k], motion);
      EXPECT_EQ(s.status, TargetStatus::kTracked) << "frame " << frames[k];
      errors.push_back((s.pixel - tracker.Project(a.TruePoint(frames[k]))).norm());
    }
    return errors;
  };
  const std::vector<double> refined = run(true), affine = run(false);
  // Measured: 0.5, 0.4, 1.4, 1.5, 2.0 px refined; 0.6, 1.1, 1.3, 2.7, 4.7 px
  // with the affine templates alone (at 2.7 m a pixel is 3.5 mm).
  EXPECT_LT(*std::max_element(refined.begin(), refined.end()), 2.5);
  EXPECT_LT(refined.back(), 0.6 * affine.back());
}

}  // namespace
}  // namespace traverse
