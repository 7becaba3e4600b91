#include "traverse/tracking/visual_servo.h"

#include <cmath>
#include <memory>
#include <numbers>

#include <gtest/gtest.h>

#include "test_support.h"
#include "traverse/sim/baked_surface.h"
#include "traverse/sim/motion.h"
#include "traverse/sim/render.h"
#include "traverse/sim/scenario.h"
#include "traverse/sim/simulate.h"
#include "traverse/tracking/landmark_tracker.h"

namespace traverse {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(SteeringController, GainAndSignFollowTheFormula) {
  const double fx = 500.0, cx = 320.0;
  const SteeringController steer(fx, cx, {.gain = 0.5, .max_steer_rad = 0.35});
  EXPECT_DOUBLE_EQ(steer.angle_per_px(), 1.0 / fx);
  // α = k₁ · k₂ · mean(u − cx): (40 + 60) / 2 = 50 px right of centre.
  EXPECT_DOUBLE_EQ(*steer.Steer(std::vector<double>{360.0, 380.0}), 0.5 * 50.0 / fx);
  // Left of centre: a negative angle (a turn toward −u).
  EXPECT_LT(*steer.Steer(std::vector<double>{300.0}), 0.0);
  EXPECT_DOUBLE_EQ(*steer.Steer(std::vector<double>{cx, cx}), 0.0);
  // Clamped to the largest turn.
  EXPECT_DOUBLE_EQ(*steer.Steer(std::vector<double>{cx + 1000.0}), 0.35);
  EXPECT_DOUBLE_EQ(*steer.Steer(std::vector<double>{cx - 1000.0}), -0.35);
  // Only tracked landmarks count; none tracked: no command.
  std::vector<LandmarkState> lm(2);
  lm[0].pixel = {cx + 20.0, 100.0};
  lm[1].pixel = {cx + 400.0, 100.0};
  lm[1].status = LandmarkStatus::kLost;
  EXPECT_DOUBLE_EQ(*steer.Steer(lm), 0.5 * 20.0 / fx);
  lm[0].status = LandmarkStatus::kLost;
  EXPECT_FALSE(steer.Steer(lm).has_value());
  EXPECT_FALSE(steer.Steer(std::vector<double>{}).has_value());
  EXPECT_NE(testing::ErrorMessage([] { SteeringController s(500.0, 320.0, {.gain = 0.0}); }).find("gain"),
            std::string::npos);
  EXPECT_NE(testing::ErrorMessage([] { SteeringController s(-1.0, 320.0); }).find("fx_px"), std::string::npos);
}

// Two points at one depth Z, projected through a pinhole: D* = C / (x₂ − x₁)
// recovers Z exactly at every later depth; at different depths it is off by
// the amount visual_servo.h states.
TEST(MonocularRange, RecoversTheDepthOfTwoPointsAtOneDepth) {
  const double fx = 700.0, cx = 320.0;
  const auto u = [&](double x, double z) { return cx + fx * x / z; };
  const MonocularRange range(u(-0.3, 8.0), u(0.25, 8.0), 8.0);
  EXPECT_DOUBLE_EQ(range.constant(), 8.0 * (u(0.25, 8.0) - u(-0.3, 8.0)));
  for (const double z : {7.0, 4.0, 2.0, 1.0, 0.6}) {
    EXPECT_NEAR(*range.Range(u(-0.3, z), u(0.25, z)), z, 1e-12 * z);
    EXPECT_NEAR(range.Scale(z), 8.0 / z, 1e-12);
  }
  // The landmarks δ = 0.1 m apart in depth at Z = 2 m (X = -0.3 at Z − δ/2,
  // X = 0.25 at Z + δ/2): off by about δ/2 · (X₁ + X₂) / (X₂ − X₁).
  const double biased = *range.Range(u(-0.3, 1.95), u(0.25, 2.05));
  EXPECT_NEAR(biased - 2.0, 0.05 * (-0.05) / 0.55, 0.003);
  // A collapsed or reversed spread is no range.
  EXPECT_FALSE(range.Range(400.0, 400.0).has_value());
  EXPECT_FALSE(range.Range(u(0.25, 2.0), u(-0.3, 2.0)).has_value());
  LandmarkState a, b;
  a.pixel = {u(-0.3, 2.0), 0.0};
  b.pixel = {u(0.25, 2.0), 0.0};
  EXPECT_NEAR(*range.Range(a, b), 2.0, 1e-12);
  b.status = LandmarkStatus::kLost;
  EXPECT_FALSE(range.Range(a, b).has_value());
  // Too close together at designation: one line naming what was expected.
  const std::string close = testing::ErrorMessage([] { MonocularRange r(300.0, 304.0, 8.0); });
  EXPECT_NE(close.find("--landmarks: expected two landmarks at least 10 px apart"), std::string::npos) << close;
  EXPECT_NE(testing::ErrorMessage([] { MonocularRange r(300.0, 400.0, 0.0); }).find("initial_range_m"),
            std::string::npos);
}

TEST(ApproachSteps, StopAtTheStandoffAndShrinkTowardIt) {
  const ApproachOptions o{.standoff_m = 1.0, .max_step_m = 0.1, .min_step_m = 0.005, .fraction = 0.5};
  EXPECT_TRUE(StandoffReached(1.0, 1.0));
  EXPECT_TRUE(StandoffReached(0.99, 1.0));
  EXPECT_FALSE(StandoffReached(1.001, 1.0));
  EXPECT_DOUBLE_EQ(NextStep(5.0, o), 0.1);
  EXPECT_NEAR(NextStep(1.1, o), 0.05, 1e-12);
  EXPECT_DOUBLE_EQ(NextStep(1.002, o), 0.005);
  EXPECT_DOUBLE_EQ(NextStep(1.0, o), 0.0);
  EXPECT_DOUBLE_EQ(NextStep(0.9, o), 0.0);
  ApproachOptions bad = o;
  bad.min_step_m = 0.2;
  EXPECT_NE(testing::ErrorMessage([&] { NextStep(2.0, bad); }).find("min_step_m/max_step_m"), std::string::npos);
}

// The low-cost rover of the closed-loop test: one forward camera fixed on
// the body (no mast), 0.5 m above the ground the body rides on, 0.3 m ahead
// of the rover origin, tilted 8° down, 640×480 with a 60° field of view
// (the rocks stay in view from 7 m to 1 m while the body pitches by up to
// ±9° on the terrain's hummocks).
sim::CameraSpec BodyCamera() {
  sim::CameraSpec c;
  c.name = "front";
  const double f = 320.0 / std::tan(30.0 * kDeg);
  c.intrinsics = PinholeCamera(f, f, 319.5, 239.5, 640, 480);
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(8.0 * kDeg, Eigen::Vector3d::UnitY()).toRotationMatrix() * RoverFromForwardCameraRotation();
  c.rover_from_camera = Rigid3d(r, Eigen::Vector3d(0.3, 0.0, 0.5));
  return c;
}

// The target-approach world (its terrain, lighting and sensor model) with,
// instead of its target, one wide rock 7.5 m ahead of the start: 1.2 m
// across the start's line of sight, 0.5 m deep, 0.36 m above the ground.
// The two landmarks sit on its face 0.3 m either side of its middle, at one
// depth (its face is symmetric) on a line square to the start's line of
// sight; a wide face curves gently (1.4 m radius across), so a template on
// it changes little as the view turns by 17° on the way in.
class ServoWorld {
 public:
  static constexpr double kRockX = 7.5;
  static constexpr double kRockDepth = 0.25;  // semi-axis along x [m]
  static constexpr double kRockWidth = 0.6;   // semi-axis along y [m]
  static constexpr double kLandmarkY = 0.3;

  ServoWorld() {
    scenario_ = sim::MakeScenario("target-approach");
    scenario_.placed_rocks = {sim::PlacedRock{{kRockX, 0.0}, kRockDepth, kRockWidth, 0.45, 0.0, 0.35, 0.2}};
    scenario_.mast_target_rock.reset();
    scenario_.mast.reset();
    scenario_.stereo.reset();
    scenario_.cameras = {BodyCamera()};
    // The world needs a path of its own; the test drives the rover itself.
    scenario_.path = sim::StraightTransect({0.0, 0.0}, 0.0, 1.0);
    scenario_.frame_spacing_m = 0.5;
    world_ = std::make_unique<sim::SimulatedWorld>(scenario_);
    baked_ = std::make_unique<sim::BakedSurface>(world_->surface());
  }

  const sim::CameraSpec& camera() const { return scenario_.cameras[0]; }
  const PinholeCamera& intrinsics() const { return camera().intrinsics; }
  const sim::SimulatedWorld& world() const { return *world_; }

  // The rover at ground position `position` facing `heading` (site frame,
  // counter-clockwise from east): height and attitude from the terrain, as
  // the simulator's rocker-bogie rides it.
  Rigid3d SiteFromRover(const Eigen::Vector2d& position, double heading) const {
    const sim::Motion m(world_->surface(), sim::Path(position, heading).Straight(1e-3), scenario_.motion);
    return m.SiteFromRover(m.StartTime());
  }
  Rigid3d SiteFromCamera(const Rigid3d& site_from_rover) const {
    return world_->SiteFromCamera(camera(), site_from_rover, 0.0, 0.0);
  }

  // The camera image at `site_from_camera`, rendered only inside `windows`
  // (each through a camera with the same focal length and its principal
  // point shifted: the same pixels as the full image); the rest stays 0.
  cv::Mat Image(const Rigid3d& site_from_camera, const std::vector<cv::Rect>& windows, int64_t frame,
                cv::Mat* depth = nullptr) const {
    const PinholeCamera& k = intrinsics();
    cv::Mat image(k.height(), k.width(), CV_8UC1, cv::Scalar(0));
    if (depth) *depth = cv::Mat(k.height(), k.width(), CV_32FC1, cv::Scalar(std::nanf("")));
    const sim::RenderOptions ro = sim::FrameRenderOptions(scenario_, 600.0, frame, 0, 2);
    for (const cv::Rect& w : windows) {
      if (w.area() == 0) continue;
      const PinholeCamera crop(k.fx(), k.fy(), k.cx() - w.x, k.cy() - w.y, w.width, w.height);
      const sim::RenderedImage r = sim::Render(*baked_, crop, site_from_camera, scenario_.lighting, ro);
      r.image.copyTo(image(w));
      if (depth) r.depth.copyTo((*depth)(w));
    }
    return image;
  }

 private:
  sim::Scenario scenario_;
  std::unique_ptr<sim::SimulatedWorld> world_;
  std::unique_ptr<sim::BakedSurface> baked_;
};

// The servo check, closed loop in simulation: the rover starts 7 m
// from two rocks with its heading 6° off their centroid, designates one
// landmark on each rock's face (the known initial range from the truth),
// and then, image by image, tracks them, steers with α = k₁·k₂·mean(xᵢ),
// estimates D* = C / (x₂ − x₁) and steps along its new heading on the
// terrain until D* reaches the 1 m stand-off. Judged against the truth.
TEST(VisualServo, StopsWithinTwoCentimetresOfTheStandoff) {
  const ServoWorld w;
  const PinholeCamera& k = w.intrinsics();
  Eigen::Vector2d position(0.0, 0.0);
  // The centroid lies due east (heading 0): start 6° to the left of it.
  double heading = 6.0 * kDeg;
  Rigid3d cam = w.SiteFromCamera(w.SiteFromRover(position, heading));

  // The designation: the pixel that shows each rock's face half-way up,
  // and, for the truth, the surface point it shows (its rendered depth
  // back-projected).
  std::vector<Eigen::Vector2d> designated;
  std::vector<cv::Rect> around;
  for (const double y : {-ServoWorld::kLandmarkY, ServoWorld::kLandmarkY}) {
    const double ground = w.world().terrain().Height(ServoWorld::kRockX, y);
    const double r = y / ServoWorld::kRockWidth;
    const Eigen::Vector3d face(ServoWorld::kRockX - ServoWorld::kRockDepth * std::sqrt(1.0 - r * r), y, ground + 0.18);
    const Eigen::Vector2d px = k.Project(cam.Inverse() * face)->array().round();
    designated.push_back(px);
    around.emplace_back(static_cast<int>(px.x()) - 16, static_cast<int>(px.y()) - 16, 33, 33);
  }
  cv::Mat depth;
  const cv::Mat image0 = w.Image(cam, around, 0, &depth);
  std::vector<Eigen::Vector3d> truth;  // site frame
  for (const Eigen::Vector2d& px : designated) {
    const double z = depth.at<float>(static_cast<int>(px.y()), static_cast<int>(px.x()));
    ASSERT_TRUE(std::isfinite(z));
    const Eigen::Vector3d ray = k.Unproject(px);
    truth.push_back(cam * (ray / ray.z() * z));
  }
  // D: the landmarks' depth along the optical axis (their midpoint's z).
  const auto true_range = [&](const Rigid3d& site_from_camera) {
    return (site_from_camera.Inverse() * (0.5 * (truth[0] + truth[1]))).z();
  };
  const double d0 = true_range(cam);
  // Each designated pixel shows the rock's face, not the ground before it.
  for (size_t i = 0; i < 2; ++i) {
    const Eigen::Vector2d q = (truth[i].head<2>() - Eigen::Vector2d(ServoWorld::kRockX, 0.0))
                                  .cwiseQuotient(Eigen::Vector2d(ServoWorld::kRockDepth, ServoWorld::kRockWidth));
    ASSERT_LT(q.norm(), 1.02) << "landmark " << i;
  }

  // The prediction leaves a landmark within ~2 reduced px of where it is
  // found (what it misses: the range estimate's error in the expansion and
  // the landmark's own height in the scene); a narrow window keeps the
  // search off the look-alike streaks of the rock's face seen close up.
  LandmarkTrackerOptions lo;
  lo.search_radius_px = 4;
  LandmarkTracker tracker(lo);
  tracker.Designate(image0, designated);
  const MonocularRange range(designated[0].x(), designated[1].x(), d0);
  const SteeringController steer(k.fx(), k.cx(), {.gain = 0.5});
  const ApproachOptions approach{.standoff_m = 1.0, .max_step_m = 0.1, .min_step_m = 0.005, .fraction = 0.5};

  double estimate = d0;
  double last_scale = 1.0;       // the scale of the last update (the designation's: 1)
  double max_range_error = 0.0;  // |D* − D| over the approach
  double max_near_error = 0.0;   // ... over its last metre (D < 2 m)
  int steps = 0;
  for (; steps < 150; ++steps) {
    const double step = NextStep(estimate, approach);
    if (step == 0.0) break;
    const double alpha = steer.Steer(tracker.landmarks()).value();
    heading -= alpha;  // + α turns toward +u: to the right, clockwise from above
    position += step * Eigen::Vector2d(std::cos(heading), std::sin(heading));
    const Rigid3d previous = cam;
    cam = w.SiteFromCamera(w.SiteFromRover(position, heading));
    // Where the rover expects the landmarks, from its own motion: each last
    // position carried through the camera's rotation between the two
    // images (the turn and the terrain's pitch and roll, as its gyro
    // measures them), then moved away from the focus of expansion (the
    // image of the direction it drove in) by the growth the range estimate
    // predicts for the step.
    const Rigid3d cur_from_prev = cam.Inverse() * previous;
    const double scale = range.Scale(estimate - step);
    const Eigen::Vector2d expansion = k.ProjectUnchecked(-cur_from_prev.translation);
    std::vector<Eigen::Vector2d> predicted;
    for (const LandmarkState& s : tracker.landmarks()) {
      const Eigen::Vector2d turned = k.ProjectUnchecked(cur_from_prev.rotation * k.Unproject(s.pixel));
      predicted.push_back(expansion + scale / last_scale * (turned - expansion));
    }
    last_scale = scale;
    const cv::Mat image = w.Image(cam, tracker.SearchWindowsAt(scale, predicted), steps + 1);
    const std::vector<LandmarkState>& lm = tracker.UpdateAt(image, scale, predicted);
    ASSERT_EQ(tracker.num_tracked(), 2) << "step " << steps << " at " << true_range(cam) << " m";
    estimate = range.Range(lm[0], lm[1]).value();
    max_range_error = std::max(max_range_error, std::abs(estimate - true_range(cam)));
    if (true_range(cam) < 2.0) max_near_error = std::max(max_near_error, std::abs(estimate - true_range(cam)));
  }
  ASSERT_LT(steps, 150);
  const double stop_error = true_range(cam) - approach.standoff_m;
  // The heading error: the landmarks' centroid seen from the rover origin,
  // horizontally, against the rover's heading (its body x axis, through
  // the origin on the body's centreline).
  const Eigen::Vector3d centroid = 0.5 * (truth[0] + truth[1]);
  const Rigid3d site_from_rover = w.SiteFromRover(position, heading);
  const Eigen::Vector3d to_centroid = centroid - site_from_rover.translation;
  const double bearing_error =
      std::remainder(std::atan2(to_centroid.y(), to_centroid.x()) - heading, 2 * std::numbers::pi);
  // And as the camera sees it: the true centroid's column against cx.
  const double column_error = k.ProjectUnchecked(cam.Inverse() * centroid).x() - k.cx();
  std::printf(
      "servo: %d steps, stop error %+.4f m, bearing error %+.3f deg, centroid %+.2f px off cx, max |D* - D| %.4f m "
      "(%.4f m below 2 m)\n",
      steps, stop_error, bearing_error / kDeg, column_error, max_range_error, max_near_error);
  EXPECT_LT(std::abs(stop_error), 0.02);
  // The controller centres the TRACKED centroid in the image (to a small
  // fraction of a pixel: the last steps halve the offset each time), so
  // the true centroid is off cx by the landmarks' mean tracking error at
  // the stop, where a designation-image pixel has grown to 6.7: on a plane
  // the tracker errs by under 0.08 designation px (landmark_tracker_test),
  // on the rock's curved face seen 17° further round by up to ~0.3 (2 px
  // here, measured along this approach), so 4 px.
  EXPECT_LT(std::abs(column_error), 4.0);
  // The image's central column is the body's vertical plane through the
  // camera, the body's centreline (camera on it, not yawed); it is vertical
  // only when the body does not roll. Rolled by φ, it meets the centroid's
  // height z (above the origin) at z · tan φ to the side: with the
  // terrain's roll up to 5° and z < 0.35 m at the 1.3 m from the origin to
  // the landmarks, up to 0.9°, plus the 4 px column error (0.4°).
  EXPECT_LT(std::abs(bearing_error), 1.3 * kDeg);
}

}  // namespace
}  // namespace traverse
