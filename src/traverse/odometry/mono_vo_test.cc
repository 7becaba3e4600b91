// Monocular direct VO: the observation matrix against numeric derivatives,
// and motions recovered on the simulator's flat ground rendered exactly at
// known poses; the ground plane from a chessboard rendered on it.

#include "traverse/odometry/mono_vo.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <random>

#include "test_support.h"
#include "traverse/geometry/se3.h"
#include "traverse/sim/render.h"
#include "traverse/sim/scenario.h"
#include "traverse/sim/terrain.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// The side-looking camera of the flat-ground scenarios.
struct Rig {
  PinholeCamera camera = sim::SideLookingCamera().intrinsics;
  Rigid3d rover_from_camera = sim::SideLookingCamera().rover_from_camera;
};

// The ground z = 0 seen by the camera at world_from_rover: every pixel's ray
// meets the plane; intensity = f(x, y) of the world point, times gain plus offset.
template <typename F>
cv::Mat RenderGround(const Rig& rig, const Rigid3d& world_from_rover, const F& f, double gain = 1.0,
                     double offset = 0.0, int supersample = 1, double psf_sigma_px = 0.0, double noise_dn = 0.0) {
  const Rigid3d world_from_cam = world_from_rover * rig.rover_from_camera;
  const Eigen::Matrix3d R = world_from_cam.RotationMatrix();
  const Eigen::Vector3d o = world_from_cam.translation;
  cv::Mat radiance(rig.camera.height(), rig.camera.width(), CV_32FC1);
  for (int v = 0; v < radiance.rows; ++v) {
    for (int u = 0; u < radiance.cols; ++u) {
      double sum = 0.0;
      for (int sy = 0; sy < supersample; ++sy) {
        for (int sx = 0; sx < supersample; ++sx) {
          const double du = (sx + 0.5) / supersample - 0.5, dv = (sy + 0.5) / supersample - 0.5;
          const Eigen::Vector3d d = R * rig.camera.Unproject(Eigen::Vector2d(u + du, v + dv));
          const double s = -o.z() / d.z();
          const Eigen::Vector3d p = o + s * d;
          sum += f(p.x(), p.y());
        }
      }
      radiance.at<float>(v, u) = static_cast<float>(sum / (supersample * supersample));
    }
  }
  if (psf_sigma_px > 0) cv::GaussianBlur(radiance, radiance, cv::Size(0, 0), psf_sigma_px);
  radiance = radiance * gain + offset;
  if (noise_dn > 0) {
    // Sensor read noise, seeded by the pose: it also dithers the 8-bit
    // quantisation, whose error on a noise-free smooth image would follow
    // the texture's contours.
    cv::Mat noise(radiance.size(), CV_32FC1);
    cv::RNG rng(static_cast<uint64_t>(std::llround(1e6 * (world_from_rover.translation.norm() + 1.0))));
    rng.fill(noise, cv::RNG::NORMAL, 0.0, noise_dn);
    radiance += noise;
  }
  cv::Mat img;
  radiance.convertTo(img, CV_8UC1);
  return img;
}

Rigid3d RoverAt(double x, double y = 0.0, double yaw = 0.0) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(x, y, 0.0));
}

GroundPatch SeedPatch(const Rig& rig) {
  return MakeGroundPatch(PlaneFromRover(rig.rover_from_camera, 0.0), rig.camera, GroundPatchOptions{});
}

// The camera motion ref_from_cur between two rover poses.
Rigid3d TrueMotion(const Rig& rig, const Rigid3d& world_from_rover_ref, const Rigid3d& world_from_rover_cur) {
  return (world_from_rover_ref * rig.rover_from_camera).Inverse() * world_from_rover_cur * rig.rover_from_camera;
}

TEST(MonoObservationMatrix, MatchesNumericDerivativesOfTheIntensityModel) {
  // A smooth analytic image I(u, v) with an analytic gradient, and points in
  // front of a camera at an arbitrary pose: the row must be the derivative
  // of I(π(Exp(δ)·T·X)) with respect to δ.
  const double fx = 812.4, fy = 790.0, cx = 319.5, cy = 239.5;
  auto I = [](double u, double v) { return 100.0 + 30.0 * std::sin(0.05 * u + 0.3) * std::cos(0.037 * v - 0.2); };
  auto grad = [](double u, double v) {
    return Eigen::Vector2d(30.0 * 0.05 * std::cos(0.05 * u + 0.3) * std::cos(0.037 * v - 0.2),
                           -30.0 * 0.037 * std::sin(0.05 * u + 0.3) * std::sin(0.037 * v - 0.2));
  };
  auto project = [&](const Eigen::Vector3d& X) {
    return Eigen::Vector2d(fx * X.x() / X.z() + cx, fy * X.y() / X.z() + cy);
  };
  Vector6d xi;
  xi << 0.05, -0.02, 0.1, 0.02, -0.04, 0.03;
  const Rigid3d T = ExpSE3(xi);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> lateral(-0.5, 0.5), depth(0.8, 3.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d X(lateral(rng), lateral(rng), depth(rng));
    const Eigen::Vector3d Xc = T * X;
    const Eigen::Vector2d px = project(Xc);
    const Eigen::Vector2d g = grad(px.x(), px.y());
    double row[6];
    MotionObservationRow(fx, fy, Xc.x(), Xc.y(), Xc.z(), g.x(), g.y(), row);
    for (int k = 0; k < 6; ++k) {
      const double h = 1e-6;
      Vector6d d = Vector6d::Zero();
      d(k) = h;
      const Eigen::Vector2d p_plus = project(ExpSE3(d) * Xc), p_minus = project(ExpSE3(-d) * Xc);
      const double numeric = (I(p_plus.x(), p_plus.y()) - I(p_minus.x(), p_minus.y())) / (2 * h);
      EXPECT_NEAR(row[k], numeric, 1e-5 * (1.0 + std::abs(numeric))) << "trial " << trial << " parameter " << k;
    }
  }
}

TEST(MonoObservationMatrix, PlaneTiltColumnsMatchNumericDerivatives) {
  // Points on the plane n·X = d of the reference camera, kept on their rays
  // while the normal tilts to normalize(n + τ₁b₁ + τ₂b₂): the two columns
  // must be the derivatives of I(π(T·X(τ))) at τ = 0.
  const double fx = 640.0, fy = 655.0, cx = 320.0, cy = 240.0, d = 0.9;
  auto I = [](double u, double v) { return 90.0 + 40.0 * std::sin(0.043 * u - 0.1) * std::cos(0.051 * v + 0.4); };
  auto grad = [](double u, double v) {
    return Eigen::Vector2d(40.0 * 0.043 * std::cos(0.043 * u - 0.1) * std::cos(0.051 * v + 0.4),
                           -40.0 * 0.051 * std::sin(0.043 * u - 0.1) * std::sin(0.051 * v + 0.4));
  };
  auto project = [&](const Eigen::Vector3d& X) {
    return Eigen::Vector2d(fx * X.x() / X.z() + cx, fy * X.y() / X.z() + cy);
  };
  const Eigen::Vector3d n = Eigen::Vector3d(0.1, 0.8, 0.6).normalized();
  const Eigen::Vector3d b1 = n.cross(Eigen::Vector3d::UnitX()).normalized(), b2 = n.cross(b1);
  Vector6d xi;
  xi << 0.03, -0.01, 0.08, 0.015, -0.02, 0.01;
  const Rigid3d T = ExpSE3(xi);
  auto on_plane = [&](const Eigen::Vector3d& ray, const Eigen::Vector2d& tau) {
    const Eigen::Vector3d m = (n + tau.x() * b1 + tau.y() * b2).normalized();
    return Eigen::Vector3d(ray * (d / m.dot(ray)));
  };
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> image_x(-0.3, 0.3), image_y(0.1, 0.4);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d ray(image_x(rng), image_y(rng), 1.0);
    const Eigen::Vector3d X = on_plane(ray, Eigen::Vector2d::Zero());
    const Eigen::Vector3d RX = T.rotation * X, Xc = RX + T.translation;
    const Eigen::Vector2d g = grad(project(Xc).x(), project(Xc).y());
    double motion[6], tilt[2];
    MotionObservationRow(fx, fy, Xc.x(), Xc.y(), Xc.z(), g.x(), g.y(), motion);
    PlaneTiltObservationRow(motion, RX.x(), RX.y(), RX.z(), X.dot(b1), X.dot(b2), d, tilt);
    for (int k = 0; k < 2; ++k) {
      const double h = 1e-6;
      const Eigen::Vector2d step = k == 0 ? Eigen::Vector2d(h, 0.0) : Eigen::Vector2d(0.0, h);
      const Eigen::Vector2d p_plus = project(T * on_plane(ray, step)), p_minus = project(T * on_plane(ray, -step));
      const double numeric = (I(p_plus.x(), p_plus.y()) - I(p_minus.x(), p_minus.y())) / (2 * h);
      EXPECT_NEAR(tilt[k], numeric, 1e-5 * (1.0 + std::abs(numeric))) << "trial " << trial << " tilt " << k;
    }
  }
}

TEST(MonoPlane, FlatGroundBelowTheSideCamera) {
  const Rig rig;
  const CameraPlane plane = PlaneFromRover(rig.rover_from_camera, 0.0);
  EXPECT_NEAR(plane.distance, 0.77, 1e-12);
  // The normal points down in the rover frame.
  const Eigen::Vector3d n_rover = rig.rover_from_camera.rotation * plane.normal;
  EXPECT_NEAR(n_rover.z(), -1.0, 1e-12);
  // Every model vertex lies on the plane and in the image; the model is
  // 40 × 30 cm.
  const GroundPatch patch = SeedPatch(rig);
  for (const Eigen::Vector3d& v : patch.vertices) {
    EXPECT_NEAR(plane.normal.dot(v), plane.distance, 1e-12);
    EXPECT_TRUE(rig.camera.InImage(rig.camera.ProjectUnchecked(v)));
  }
  EXPECT_NEAR((patch.vertices[1] - patch.vertices[0]).norm(), 0.4, 1e-12);
  EXPECT_NEAR((patch.vertices[3] - patch.vertices[0]).norm(), 0.3, 1e-12);
  // Its centre is where the optical axis meets the ground: 0.77 / sin 37° away.
  const Eigen::Vector3d centre = 0.25 * (patch.vertices[0] + patch.vertices[1] + patch.vertices[2] + patch.vertices[3]);
  EXPECT_NEAR(centre.norm(), 0.77 / std::sin(37.0 * kDeg), 1e-9);
  EXPECT_NEAR(centre.x(), 0.0, 1e-9);
  EXPECT_NEAR(centre.y(), 0.0, 1e-9);
}

TEST(MonoPlane, BadCalibrationIsAClearError) {
  const Rig rig;
  // A camera below the ground: the plane is behind it.
  Rigid3d below = rig.rover_from_camera;
  below.translation.z() = -0.3;
  const std::string msg = testing::ErrorMessage([&] { PlaneFromRover(below, 0.0, "dataset.json: cameras.side"); });
  EXPECT_NE(msg.find("rover_from_camera"), std::string::npos) << msg;
  EXPECT_NE(msg.find("not in front of the camera"), std::string::npos) << msg;
  // A camera looking up: the model would be behind the camera.
  const Rigid3d up(Eigen::Matrix3d(RoverFromForwardCameraRotation() *
                                   Eigen::AngleAxisd(40.0 * kDeg, Eigen::Vector3d::UnitX()).toRotationMatrix()),
                   Eigen::Vector3d(0.0, 0.0, 1.0));
  const CameraPlane plane_up = PlaneFromRover(up, 0.0);
  EXPECT_NE(testing::ErrorMessage([&] {
              MakeGroundPatch(plane_up, rig.camera, GroundPatchOptions{});
            }).find("GroundPatchOptions: distance_m: expected"),
            std::string::npos);
  GroundPatchOptions far;
  far.distance_m = 3.0;
  const std::string outside = testing::ErrorMessage([&] { MakeGroundPatch(plane_up, rig.camera, far); });
  EXPECT_NE(outside.find("GroundPatchOptions: width_m/depth_m/distance_m: expected"), std::string::npos) << outside;
  EXPECT_NE(outside.find("inside the 640x480 image"), std::string::npos) << outside;
  {  // At the command line the same errors name the flags.
    CLI::App app;
    OptionsBinder binder(&app);
    GroundPatchOptions bound = far;
    bound.Bind(binder);
    const std::string flags = testing::ErrorMessage([&] { MakeGroundPatch(plane_up, rig.camera, bound); });
    EXPECT_EQ(flags.rfind("--patch-width/--patch-depth/--patch-distance: expected", 0), 0u) << flags;
  }
  // A model too large for the view.
  GroundPatchOptions huge;
  huge.width_m = 5.0;
  EXPECT_NE(testing::ErrorMessage([&] { MakeGroundPatch(PlaneFromRover(rig.rover_from_camera, 0.0), rig.camera, huge); })
                .find("inside the 640x480 image"),
            std::string::npos);
}

// The simulator's flat paved ground (sim/terrain.h, TerrainKind::kFlat),
// rendered as `traverse simulate` does (the baked height-field pyramid,
// sim/baked_surface.h) through the side camera with its PSF, read and shot
// noise, at a fixed exposure; gain and offset scale the exposed image as
// passing clouds do.
class MonoRendered : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    sim::TerrainOptions t;
    t.kind = sim::TerrainKind::kFlat;
    t.bounds = sim::Bounds2d{-5.0, 5.0, -5.0, 5.0};
    t.margin_m = 5.0;
    terrain_ = new sim::Terrain(t);
    baked_ = new sim::BakedSurface(*terrain_);
  }
  static void TearDownTestSuite() {
    delete baked_;
    delete terrain_;
  }
  // `exact`: ray cast the terrain model itself (sim/render.h) instead.
  cv::Mat Render(const Rigid3d& world_from_rover, double gain = 1.0, double offset = 0.0, bool exact = false) {
    sim::RenderOptions o;
    o.num_threads = 2;
    o.shadows = false;  // nothing on flat ground casts one
    o.exposure_mode = sim::ExposureMode::kFixed;
    o.exposure_dn = 600.0;
    o.illumination_gain = gain;
    o.illumination_offset_dn = offset;
    o.frame = frame_++;
    sim::Lighting light;
    light.sun_direction = sim::Lighting::SunDirection(120.0 * kDeg, 50.0 * kDeg);
    const Rigid3d site_from_camera = world_from_rover * rig.rover_from_camera;
    return exact ? sim::Render(*terrain_, rig.camera, site_from_camera, light, o).image
                 : sim::Render(*baked_, rig.camera, site_from_camera, light, o).image;
  }
  Rig rig;
  int64_t frame_ = 0;
  static sim::Terrain* terrain_;
  static sim::BakedSurface* baked_;
};
sim::Terrain* MonoRendered::terrain_ = nullptr;
sim::BakedSurface* MonoRendered::baked_ = nullptr;

// Sensor noise (read + shot, ~3 DN per image) over ~15 000 points on a
// 40 × 30 cm model bounds the precision of one step: a few hundredths of a
// pixel, which the small field of the model turns into ~0.1 mm in the
// motion. The tests assert 0.3-0.5 mm per 1.5-6 cm step; what accumulates
// over a traverse is one such error per re-seeding (~0.3 m), well under
// 0.5 % of the distance.
TEST_F(MonoRendered, RecoversAPureTranslation) {
  // 1.5 cm forward between frames: ~10 px of image motion.
  MonoVisualOdometry vo(rig.camera, SeedPatch(rig), MonoVoOptions{});
  const MonoVoStep first = vo.Process(0, Render(RoverAt(0.0)));
  ASSERT_TRUE(first.first);
  EXPECT_GT(first.points, 10000);
  const MonoVoStep step = vo.Process(1, Render(RoverAt(0.015)));
  ASSERT_TRUE(step.ok) << step.reason;
  EXPECT_EQ(step.reference_id, 0);
  const Rigid3d truth = TrueMotion(rig, RoverAt(0.0), RoverAt(0.015));
  const Rigid3d error = truth.Inverse() * step.motion;
  EXPECT_LT(error.translation.norm(), 3e-4) << step.motion.translation.transpose() << " vs "
                                            << truth.translation.transpose();
  EXPECT_LT(RotationAngle(error.rotation), 0.02 * kDeg);
  EXPECT_NEAR(step.gain, 1.0, 0.02);
  EXPECT_GT(step.iterations, 1);
}

TEST_F(MonoRendered, IlluminationChangeDoesNotBiasTheMotion) {
  // ±30 % global gain with an offset between frames.
  const Rigid3d truth = TrueMotion(rig, RoverAt(0.0), RoverAt(0.012, 0.002, 0.3 * kDeg));
  for (const double gain : {0.7, 1.3}) {
    MonoVisualOdometry vo(rig.camera, SeedPatch(rig), MonoVoOptions{});
    vo.Process(0, Render(RoverAt(0.0)));
    const MonoVoStep step = vo.Process(1, Render(RoverAt(0.012, 0.002, 0.3 * kDeg), gain, 6.0));
    ASSERT_TRUE(step.ok) << step.reason;
    const Rigid3d error = truth.Inverse() * step.motion;
    // At gain 0.7 the signal drops against the read noise: 1.5× the bound.
    EXPECT_LT(error.translation.norm(), 4.5e-4) << "gain " << gain;
    EXPECT_LT(RotationAngle(error.rotation), 0.02 * kDeg) << "gain " << gain;
    // I0 = a·I1 + b with I1 ≈ g·I0 + 6 (up to saturation of the brightest pixels).
    EXPECT_NEAR(step.gain, 1.0 / gain, 0.1 / gain) << "gain " << gain;
  }
  // Without the gain and offset terms the same change is not absorbed.
  MonoVoOptions fixed;
  fixed.estimate_gain = false;
  MonoVisualOdometry vo(rig.camera, SeedPatch(rig), fixed);
  vo.Process(0, Render(RoverAt(0.0)));
  const MonoVoStep step = vo.Process(1, Render(RoverAt(0.012, 0.002, 0.3 * kDeg), 1.3, 6.0));
  EXPECT_GT(step.residual_rms_dn, 10.0);
}

TEST_F(MonoRendered, CoarseToFineConvergesOverLargeMotions) {
  // 6 cm in one step (~40 px): beyond a single-level linearisation.
  const Rigid3d truth = TrueMotion(rig, RoverAt(0.0), RoverAt(0.06));
  MonoVisualOdometry vo(rig.camera, SeedPatch(rig), MonoVoOptions{});
  const cv::Mat a = Render(RoverAt(0.0)), b = Render(RoverAt(0.06));
  vo.Process(0, a);
  const MonoVoStep step = vo.Process(1, b);
  ASSERT_TRUE(step.ok) << step.reason;
  EXPECT_LT((truth.Inverse() * step.motion).translation.norm(), 5e-4);
  EXPECT_GE(step.level_iterations.size(), 3u);
  // The same step at full resolution only does not reach the truth.
  MonoVoOptions single;
  single.pyramid_levels = 1;
  MonoVisualOdometry flat(rig.camera, SeedPatch(rig), single);
  flat.Process(0, a);
  const MonoVoStep s1 = flat.Process(1, b);
  EXPECT_TRUE(!s1.ok || (truth.Inverse() * s1.motion).translation.norm() > 5e-3);
}

TEST_F(MonoRendered, StartSearchAlongTheTravelDirectionReachesLargerSteps) {
  // 12 cm in one step (~80 px) without a prior: from rest the estimate
  // does not reach it; searching the start along the rover's x axis does.
  const Rigid3d truth = TrueMotion(rig, RoverAt(0.0), RoverAt(0.12));
  const cv::Mat a = Render(RoverAt(0.0)), b = Render(RoverAt(0.12));
  MonoVoOptions no_search;
  no_search.search_range = 0.0;
  MonoVisualOdometry rest(rig.camera, SeedPatch(rig), no_search);
  rest.set_rover_from_camera(rig.rover_from_camera);
  rest.Process(0, a);
  const MonoVoStep s0 = rest.Process(1, b);
  EXPECT_FALSE(s0.searched);
  EXPECT_TRUE(!s0.ok || (truth.Inverse() * s0.motion).translation.norm() > 5e-3);
  MonoVisualOdometry vo(rig.camera, SeedPatch(rig), MonoVoOptions{});
  vo.set_rover_from_camera(rig.rover_from_camera);
  vo.Process(0, a);
  const MonoVoStep s1 = vo.Process(1, b);
  EXPECT_TRUE(s1.searched);
  ASSERT_TRUE(s1.ok) << s1.reason;
  EXPECT_LT((truth.Inverse() * s1.motion).translation.norm(), 5e-4);
}

TEST_F(MonoRendered, EstimatedPlaneTiltRemovesTheBiasOfAMisknownGrade) {
  // The seed plane at the right distance but 2° off in grade (a camera
  // pitch known to 2°): with the plane fixed a 3 cm step is biased by about
  // 2 % (0.7 mm); estimating the tilt with the motion finds the plane and
  // removes most of the bias. On the exact renderer's images (on the baked
  // renderer's, this draw of the sensor noise leaves about half of it).
  const GroundPatch exact = SeedPatch(rig);
  const Eigen::Vector3d across = (exact.vertices[1] - exact.vertices[0]).normalized();
  CameraPlane misknown = exact.plane;
  misknown.normal = Eigen::AngleAxisd(2.0 * kDeg, across) * exact.plane.normal;
  const GroundPatch seed = MakeGroundPatch(misknown, rig.camera, GroundPatchOptions{});
  const Rigid3d truth = TrueMotion(rig, RoverAt(0.0), RoverAt(0.03));
  const cv::Mat a = Render(RoverAt(0.0), 1.0, 0.0, true), b = Render(RoverAt(0.03), 1.0, 0.0, true);

  MonoVisualOdometry fixed(rig.camera, seed, MonoVoOptions{});
  fixed.Process(0, a);
  const MonoVoStep s0 = fixed.Process(1, b);
  ASSERT_TRUE(s0.ok) << s0.reason;
  EXPECT_FALSE(s0.plane_tilt_deg);
  const double e0 = (truth.Inverse() * s0.motion).translation.norm();

  MonoVoOptions tilt;
  tilt.plane_tilt_sigma_deg = 5.0;
  MonoVisualOdometry vo(rig.camera, seed, tilt);
  vo.Process(0, a);
  const MonoVoStep s1 = vo.Process(1, b);
  ASSERT_TRUE(s1.ok) << s1.reason;
  ASSERT_TRUE(s1.plane_tilt_deg);
  const double e1 = (truth.Inverse() * s1.motion).translation.norm();
  EXPECT_GT(e0, 4e-4) << "a 2 degree grade error biases the fixed-plane step";
  EXPECT_LT(e1, 3e-4) << "fixed plane: " << e0;
  EXPECT_LT(e1, 0.4 * e0);
  // The estimate relative to the seed plane: the true plane is the seed's
  // turned back by 2° about the across axis, a grade of +2° (no bank).
  EXPECT_NEAR(s1.plane_tilt_deg->y(), 2.0, 0.4);
  EXPECT_NEAR(s1.plane_tilt_deg->x(), 0.0, 0.4);
}

TEST_F(MonoRendered, ReseedsWhenTheModelLeavesTheView) {
  // 22 frames 2 cm apart along a gentle arc: the model leaves the view
  // after about 14 frames; the new reference continues the trajectory.
  MonoVisualOdometry vo(rig.camera, SeedPatch(rig), MonoVoOptions{});
  Rigid3d world_from_cam0 = rig.rover_from_camera;
  std::vector<Rigid3d> world_from_cam{world_from_cam0};
  int reseeds = 0;
  const int n = 22;
  auto pose = [](int k) {
    const double r = 2.5, s = 0.02 * k;
    return RoverAt(r * std::sin(s / r), r * (1 - std::cos(s / r)), s / r);
  };
  vo.Process(0, Render(pose(0)));
  for (int k = 1; k < n; ++k) {
    const MonoVoStep step = vo.Process(k, Render(pose(k)));
    ASSERT_TRUE(step.ok) << "frame " << k << ": " << step.reason;
    world_from_cam.push_back(world_from_cam[static_cast<size_t>(step.reference_id)] * step.motion);
    if (step.reseeded) {
      ++reseeds;
      EXPECT_EQ(vo.reference_id(), k);
    }
  }
  EXPECT_GE(reseeds, 1);
  const Rigid3d truth = (pose(0) * rig.rover_from_camera).Inverse() * pose(n - 1) * rig.rover_from_camera;
  const Rigid3d est = world_from_cam0.Inverse() * world_from_cam.back();
  // 0.42 m travelled: within 0.5 % of the distance.
  EXPECT_LT((truth.translation - est.translation).norm(), 0.5e-2 * 0.02 * (n - 1));
  EXPECT_LT(RotationAngle((truth.Inverse() * est).rotation), 0.1 * kDeg);
}

TEST_F(MonoRendered, TexturelessAndBlackFramesAreFlagged) {
  MonoVisualOdometry vo(rig.camera, SeedPatch(rig), MonoVoOptions{});
  // A smooth ramp: grey-level spread, but no gradient above 12 DN/px.
  cv::Mat ramp(rig.camera.height(), rig.camera.width(), CV_8UC1);
  for (int v = 0; v < ramp.rows; ++v) {
    for (int u = 0; u < ramp.cols; ++u) ramp.at<uint8_t>(v, u) = static_cast<uint8_t>(60 + u / 8 + v / 8);
  }
  const MonoVoStep a = vo.Process(0, ramp);
  EXPECT_FALSE(a.ok);
  EXPECT_FALSE(a.first);
  EXPECT_NE(a.reason.find("textureless"), std::string::npos) << a.reason;
  EXPECT_EQ(vo.reference_id(), -1);
  // A textured frame seeds the model, a black one is flagged and skipped,
  // and the next textured frame is measured against the first.
  EXPECT_TRUE(vo.Process(1, Render(RoverAt(0.0))).first);
  const MonoVoStep black = vo.Process(2, cv::Mat(rig.camera.height(), rig.camera.width(), CV_8UC1, cv::Scalar(0)));
  EXPECT_FALSE(black.ok);
  EXPECT_NE(black.reason.find("black"), std::string::npos);
  EXPECT_EQ(vo.reference_id(), 1);
  const MonoVoStep next = vo.Process(3, Render(RoverAt(0.02)));
  ASSERT_TRUE(next.ok) << next.reason;
  EXPECT_EQ(next.reference_id, 1);
  EXPECT_LT((TrueMotion(rig, RoverAt(0.0), RoverAt(0.02)).Inverse() * next.motion).translation.norm(), 3e-4);
  // A textureless frame mid-sequence fails instead of returning a motion.
  const MonoVoStep flat = vo.Process(4, ramp);
  EXPECT_FALSE(flat.ok);
  EXPECT_FALSE(flat.reason.empty());
}

TEST(MonoPlane, ChessboardOnTheGroundGivesThePlane) {
  const Rig rig;
  // A 10 × 7 board of 5 cm squares (9 × 6 inner corners) on the ground at
  // the centre of the view.
  const Rigid3d world_from_rover = RoverAt(0.0);
  const Eigen::Vector3d centre_w = (world_from_rover * rig.rover_from_camera) *
                                   (SeedPatch(rig).vertices[0] + SeedPatch(rig).vertices[2]) * 0.5;
  const double sq = 0.05;
  auto board = [&](double x, double y) {
    const double bx = (x - centre_w.x()) / sq + 5.0, by = (y - centre_w.y()) / sq + 3.5;
    if (bx < -1 || bx > 11 || by < -1 || by > 8) return 150.0;  // white margin
    if (bx < 0 || bx > 10 || by < 0 || by > 7) return 230.0;
    return ((static_cast<int>(std::floor(bx)) + static_cast<int>(std::floor(by))) % 2 == 0) ? 30.0 : 230.0;
  };
  const cv::Mat img = RenderGround(rig, world_from_rover, board, 1.0, 0.0, 4);
  const CameraPlane plane = PlaneFromChessboard(img, rig.camera, 9, 6, sq, "board.png");

  const CameraPlane truth = PlaneFromRover(rig.rover_from_camera, 0.0);
  EXPECT_LT(std::acos(std::min(1.0, plane.normal.dot(truth.normal))), 1.0 * kDeg);
  EXPECT_NEAR(plane.distance, truth.distance, 0.01);
  // No board in view: a clear error naming the image.
  const std::string msg = testing::ErrorMessage([&] {
    PlaneFromChessboard(RenderGround(rig, world_from_rover, [](double x, double y) { return 100 + 40 * std::sin(50 * x) * std::cos(70 * y); }),
                        rig.camera, 9, 6, sq, "plain.png");
  });
  EXPECT_NE(msg.find("plain.png"), std::string::npos) << msg;
  EXPECT_NE(msg.find("chessboard"), std::string::npos) << msg;
}

}  // namespace
}  // namespace traverse
