// The simulator end to end: a scenario becomes a dataset folder that reads
// back through the io reader, whose images are exactly what the ground-truth
// poses see, and whose bytes depend only on the seed.
#include "traverse/sim/simulate.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "traverse/io/csv.h"
#include "traverse/io/dataset.h"
#include "traverse/io/gpr_dt1.h"
#include "traverse/io/json_file.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/text.h"

namespace traverse::sim {
namespace {

SimulateOptions Quiet(int threads = 1) {
  SimulateOptions o;
  o.num_threads = threads;
  o.progress = false;
  return o;
}

// Every file of a folder, by relative path, with its bytes.
std::map<std::string, std::string> Files(const std::filesystem::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().filename() != ".complete") out[std::filesystem::relative(e.path(), dir).string()] = ReadFileBytes(e.path());
  }
  return out;
}

class TinySimulation : public ::testing::Test {
 protected:
  // One simulation shared by this suite's test processes (SharedFixture).
  static void SetUpTestSuite() {
    scenario_ = new Scenario(MakeScenario("tiny", {}));
    dir_ = new std::filesystem::path(testing::SharedFixture(
        "sim-tiny", testing::SelfExecutable(), [](const std::filesystem::path& d) { Simulate(*scenario_, d, Quiet(2)); }));
  }
  static void TearDownTestSuite() {
    delete scenario_;
    delete dir_;
  }
  static std::filesystem::path* dir_;
  static Scenario* scenario_;
};
std::filesystem::path* TinySimulation::dir_ = nullptr;
Scenario* TinySimulation::scenario_ = nullptr;

TEST_F(TinySimulation, DatasetReadsBackWithEverySensor) {
  const Dataset ds = ReadDataset((*dir_));
  EXPECT_EQ(ds.source, "traverse-dataset");
  ASSERT_EQ(ParseJson(ReadFileBytes(*dir_ / "truth" / "simulation.json"), "simulation.json")["frames"].get<size_t>(),
            ds.frames.size());
  EXPECT_EQ(ds.frames.size(), 13u);  // 3 m at a pair every 0.25 m, both ends included
  ASSERT_TRUE(ds.stereo.has_value());
  EXPECT_NEAR(ds.RightFromLeft().translation.norm(), 0.24, 1e-12);
  for (const Frame& f : ds.frames) {
    const cv::Mat left = cv::imread(ds.ImagePath(f.left).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(left.empty()) << f.left;
    EXPECT_EQ(left.cols, 320);
    EXPECT_EQ(left.type(), CV_8UC1);
    EXPECT_TRUE(std::filesystem::exists(ds.ImagePath(f.right))) << f.right;
  }
  ASSERT_TRUE(ds.groundtruth.has_value());
  EXPECT_LT(ds.groundtruth->front().pose.translation.norm(), 1e-12);  // F0: the rover at the first frame
  // Frames are spaced by odometer distance (3-D travel over the ground), so
  // the ground-truth path up to the last frame is 12 x 0.25 m long.
  Trajectory to_last;
  for (const StampedPose& p : *ds.groundtruth) {
    if (p.t <= ds.frames.back().t + 1e-9) to_last.Add(p.t, p.pose);
  }
  EXPECT_NEAR(to_last.PathLength(), 3.0, 0.01);
  ASSERT_TRUE(ds.imu.has_value());
  EXPECT_GT(ds.imu_samples.size(), 100u);
  ASSERT_TRUE(ds.wheels.has_value());
  EXPECT_GT(ds.wheel_samples.size(), 10u);
  ASSERT_TRUE(ds.gpr.has_value());
  // A trace every 5 cm of antenna travel: consecutive antenna positions at
  // the trace times (from the exact motion) are 5 cm apart.
  ASSERT_GT(ds.gpr_traces.size(), 50u);
  const SimulatedWorld world(*scenario_);
  for (size_t i = 1; i < ds.gpr_traces.size(); ++i) {
    const Eigen::Vector3d a = (world.motion().SiteFromRover(ds.gpr_traces[i - 1].t) * ds.gpr->rover_from_antenna).translation;
    const Eigen::Vector3d b = (world.motion().SiteFromRover(ds.gpr_traces[i].t) * ds.gpr->rover_from_antenna).translation;
    ASSERT_NEAR((b - a).norm(), 0.05, 1e-3) << "trace " << i;
  }
  const GprLine line = ReadGprLine((*dir_) / "gpr" / "LINE00.HD");
  EXPECT_EQ(line.traces.size(), ds.gpr_traces.size());
  EXPECT_EQ(ds.orbital.size(), 2u);
  for (const std::string& raster : ds.orbital) EXPECT_TRUE(std::filesystem::exists(ds.ImagePath(raster))) << raster;
  EXPECT_TRUE(std::filesystem::exists((*dir_) / "orbital" / "misregistration.json"));
  EXPECT_EQ(ds.metadata["scenario"], "tiny");
  const nlohmann::json summary = nlohmann::json::parse(std::ifstream((*dir_) / "truth" / "simulation.json"));
  EXPECT_EQ(summary.at("renderer"), "baked");
  // The attitude range it reports holds every frame's ground-truth attitude,
  // and the largest step is one of the steps.
  const nlohmann::json& att = summary.at("attitude");
  double largest_step = 0.0, largest_tilt = 0.0;
  for (size_t i = 0; i < ds.frames.size(); ++i) {
    const Rigid3d site_from_rover = world.motion().SiteFromRover(ds.frames[i].t);
    const Eigen::Matrix3d r = site_from_rover.RotationMatrix();
    const double pitch = std::asin(r(2, 0)) * 180.0 / std::numbers::pi;
    const double roll = std::atan2(r(2, 1), r(2, 2)) * 180.0 / std::numbers::pi;
    EXPECT_GE(pitch, att.at("pitch_deg")[0].get<double>() - 1e-9);
    EXPECT_LE(pitch, att.at("pitch_deg")[1].get<double>() + 1e-9);
    EXPECT_GE(roll, att.at("roll_deg")[0].get<double>() - 1e-9);
    EXPECT_LE(roll, att.at("roll_deg")[1].get<double>() + 1e-9);
    if (i > 0) {
      const Rigid3d before = world.motion().SiteFromRover(ds.frames[i - 1].t);
      largest_step = std::max(largest_step, RotationAngle(before.rotation.conjugate() * site_from_rover.rotation));
      const double cos_tilt = before.RotationMatrix().col(2).dot(r.col(2));
      largest_tilt = std::max(largest_tilt, std::acos(std::clamp(cos_tilt, -1.0, 1.0)));
    }
  }
  EXPECT_NEAR(att.at("max_step_change_deg").get<double>(), largest_step * 180.0 / std::numbers::pi, 1e-6);
  EXPECT_NEAR(att.at("max_step_tilt_change_deg").get<double>(), largest_tilt * 180.0 / std::numbers::pi, 1e-4);
  EXPECT_LE(att.at("max_step_tilt_change_deg").get<double>(), att.at("max_step_change_deg").get<double>() + 1e-9);
  for (const auto& [name, bytes] : Files((*dir_))) {
    EXPECT_EQ(name.find(".tmp"), std::string::npos) << name;
  }
}

// The written images are exactly what a camera at the ground-truth pose
// sees: groundtruth.tum agrees with the motion at the frame times, and
// re-rendering a frame from that pose with the dataset's own calibration
// (through a fresh baked pyramid, whose tiles do not depend on what the
// simulator's pyramid had seen before) reproduces the written pixels exactly.
TEST_F(TinySimulation, ImagesAreRenderedFromTheGroundTruthPoses) {
  const Dataset ds = ReadDataset((*dir_));
  const SimulatedWorld world(*scenario_);
  const Rigid3d site_from_world = ds.metadata.contains("site_from_world")
                                      ? JsonReader(&ds.metadata, "dataset.json", "metadata").Pose("site_from_world")
                                      : Rigid3d();
  const double exposure_dn = ds.metadata["exposure_dn"].get<double>();
  const BakedSurface baked(world.surface());
  for (size_t k : {size_t{7}, size_t{0}}) {
    const Frame& frame = ds.frames[k];
    // The GT file (F0) at the frame time, taken back to the site frame.
    const Rigid3d site_from_rover = site_from_world * *ds.groundtruth->Interpolate(frame.t);
    const Rigid3d exact = world.motion().SiteFromRover(frame.t);
    EXPECT_LT((site_from_rover.translation - exact.translation).norm(), 1e-8);
    EXPECT_LT(RotationAngle(site_from_rover.rotation.conjugate() * exact.rotation), 1e-10);
    for (size_t c = 0; c < ds.cameras.size(); ++c) {
      const DatasetCamera& cam = ds.cameras[c];
      // Rendered from the exact pose (the file's agrees to 1e-8 m above).
      const RenderedImage img = Render(baked, cam.intrinsics, exact * cam.rover_from_camera,
                                       scenario_->lighting, FrameRenderOptions(*scenario_, exposure_dn, frame.index, c));
      const cv::Mat back = cv::imread(ds.ImagePath(c == 0 ? frame.left : frame.right).string(), cv::IMREAD_UNCHANGED);
      EXPECT_EQ(cv::norm(back, img.image, cv::NORM_INF), 0.0) << "frame " << k << " camera " << cam.name;
    }
  }
}

// Back-projecting the left image's ground-truth depth and projecting into the
// right camera (both from dataset.json) lands on the point the right
// camera's own ground-truth depth sees there.
TEST_F(TinySimulation, StereoGeometryIsExact) {
  const Dataset ds = ReadDataset((*dir_));
  const SimulatedWorld world(*scenario_);
  const Frame& frame = ds.frames[4];
  const Rigid3d site_from_rover = world.motion().SiteFromRover(frame.t);
  const DatasetCamera& left = ds.Camera("left");
  const DatasetCamera& right = ds.Camera("right");
  RenderOptions options = scenario_->render;
  options.samples_per_pixel = 1;
  const RenderedImage l = Render(world.surface(), left.intrinsics, site_from_rover * left.rover_from_camera,
                                 scenario_->lighting, options);
  const RenderedImage r = Render(world.surface(), right.intrinsics, site_from_rover * right.rover_from_camera,
                                 scenario_->lighting, options);
  const Rigid3d right_from_left = ds.RightFromLeft();
  int checked = 0;
  double worst_m = 0.0;
  for (int v = 140; v < 240; v += 7) {
    for (int u = 20; u < 300; u += 11) {
      const float z = l.depth.at<float>(v, u);
      if (!std::isfinite(z)) continue;
      const Eigen::Vector3d p_left = z * left.intrinsics.Unproject(Eigen::Vector2d(u, v));
      const Eigen::Vector3d p_right = right_from_left * p_left;
      const auto px = right.intrinsics.Project(p_right);
      if (!px || !right.intrinsics.InImage(*px, 2.0)) continue;
      // The right GT depth at px: inverse depth interpolated bilinearly
      // between the four pixel centres around it (exact on a plane, where
      // 1/z is affine in the pixel coordinates), on smooth ground only (no
      // depth edge among the four).
      const int u0 = static_cast<int>(std::floor(px->x())), v0 = static_cast<int>(std::floor(px->y()));
      if (u0 < 0 || v0 < 0 || u0 + 1 >= r.depth.cols || v0 + 1 >= r.depth.rows) continue;
      const float z00 = r.depth.at<float>(v0, u0), z01 = r.depth.at<float>(v0, u0 + 1);
      const float z10 = r.depth.at<float>(v0 + 1, u0), z11 = r.depth.at<float>(v0 + 1, u0 + 1);
      if (!(std::isfinite(z00) && std::isfinite(z01) && std::isfinite(z10) && std::isfinite(z11))) continue;
      const float lo = std::min({z00, z01, z10, z11}), hi = std::max({z00, z01, z10, z11});
      if (hi - lo > 0.01f * lo) continue;
      const double fu = px->x() - u0, fv = px->y() - v0;
      const double inverse = (1 - fv) * ((1 - fu) / z00 + fu / z01) + fv * ((1 - fu) / z10 + fu / z11);
      const Eigen::Vector3d q_right = (1.0 / inverse) * right.intrinsics.Unproject(*px);
      const double pixel_footprint = p_right.z() / right.intrinsics.fx();  // metres per pixel at that depth
      worst_m = std::max(worst_m, (q_right - p_right).norm() / pixel_footprint);
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
  // Within half a pixel footprint (0.12 measured; the two views take their
  // level of detail at slightly different ranges), i.e. the two GT depth
  // maps describe the same surface from the calibrated rig.
  std::printf("worst %.3f pixel footprints over %d points\n", worst_m, checked);
  EXPECT_LT(worst_m, 0.5);
}

// The first two frames of `tiny` (its path truncated to them, so IMU,
// wheels, GPR and orbital products too) on one thread and on three: the
// same bytes; another seed: other images.
TEST(SimulateDeterminism, SameSeedSameBytesAtAnyThreadCount) {
  ScenarioOverrides first;
  first.max_frames = 2;
  const Scenario scenario = MakeScenario("tiny", first);
  testing::TempDir one, three;
  Simulate(scenario, one.path(), Quiet(1));
  Simulate(scenario, three.path(), Quiet(3));
  const auto a = Files(one.path()), b = Files(three.path());
  ASSERT_EQ(a.size(), b.size());
  EXPECT_GT(a.size(), 10u);
  for (const auto& [name, bytes] : a) {
    if (name == "truth/simulation.json") continue;  // timings
    ASSERT_TRUE(b.count(name)) << name;
    EXPECT_TRUE(bytes == b.at(name)) << name << " differs";
  }
  testing::TempDir other;
  ScenarioOverrides o = first;
  o.seed = 2;
  Simulate(MakeScenario("tiny", o), other.path(), Quiet(2));
  EXPECT_NE(ReadFileBytes(other / "left" / "000001.png"), a.at("left/000001.png"));
}

TEST(Scenarios, EveryPresetIsValidAndStaysOnItsTerrain) {
  for (const std::string& name : ScenarioNames()) {
    const Scenario s = MakeScenario(name, {});
    EXPECT_FALSE(s.description.empty()) << name;
    const Bounds2d b = s.terrain.bounds;
    for (double d = 0.0; d <= s.path.Length(); d += 0.5) {
      const Eigen::Vector2d p = s.path.At(d).position;
      EXPECT_TRUE(b.Contains(p.x(), p.y())) << name << " at " << d << " m: " << p.transpose();
    }
  }
  EXPECT_NEAR(MakeScenario("mock-rover", {}).path.Length(), 357.0, 1e-6);
  EXPECT_NEAR(MakeScenario("lake-orbiter-transect", {}).path.Length(), 60.0, 1e-9);
  EXPECT_NEAR(MakeScenario("flat-arc", {}).path.Length(), 2.5 * std::numbers::pi / 2, 1e-9);
  ScenarioOverrides arc;
  arc.arc_deg = 280;
  EXPECT_NEAR(MakeScenario("flat-arc", arc).path.Length(), 2.5 * 280 * std::numbers::pi / 180, 1e-9);
  // --frames N drives only as far as the N frames reach.
  ScenarioOverrides first;
  first.max_frames = 40;
  EXPECT_NEAR(MakeScenario("lake-orbiter-transect", first).path.Length(), 39.5 * 0.18, 1e-9);
  EXPECT_NEAR(MakeScenario("mock-rover", first).path.Length(), 39.5 * 0.25, 0.6);  // may keep a transition whole
}

// The rover's attitude over the first 120 frames of a scenario (poses
// only, nothing rendered).
AttitudeRange FirstFramesAttitude(const std::string& name, uint64_t seed) {
  ScenarioOverrides o;
  o.seed = seed;
  o.max_frames = 120;
  const SimulatedWorld world(MakeScenario(name, o));
  return MeasureAttitude(world.geometry().site_from_rover);
}

TEST(Scenarios, LakeTransectAttitudeIsWhatARoverOnSuchGroundSees) {
  // Shallow, wide troughs under a rocker-bogie: a steady platform, as on the
  // real transect (|pitch|, |roll| <= 20°, <= 5° between frames 0.18 m apart).
  for (uint64_t seed : {1, 2, 3, 4, 5}) {
    const AttitudeRange a = FirstFramesAttitude("lake-orbiter-transect", seed);
    std::printf("lake-orbiter-transect seed %d: pitch [%.1f, %.1f] roll [%.1f, %.1f] step %.2f deg\n",
                static_cast<int>(seed), a.pitch_min_deg, a.pitch_max_deg, a.roll_min_deg, a.roll_max_deg,
                a.max_step_change_deg);
    EXPECT_LE(std::max(-a.pitch_min_deg, a.pitch_max_deg), 20.0) << "seed " << seed;
    EXPECT_LE(std::max(-a.roll_min_deg, a.roll_max_deg), 20.0) << "seed " << seed;
    EXPECT_LE(a.max_step_change_deg, 5.0) << "seed " << seed;
  }
  // The stress case keeps the harsh relief: far larger swings.
  const AttitudeRange rough = FirstFramesAttitude("lake-orbiter-rough", 1);
  std::printf("lake-orbiter-rough seed 1: pitch [%.1f, %.1f] roll [%.1f, %.1f] step %.2f deg\n", rough.pitch_min_deg,
              rough.pitch_max_deg, rough.roll_min_deg, rough.roll_max_deg, rough.max_step_change_deg);
  EXPECT_GT(rough.max_step_change_deg, 5.0);
}

TEST(Scenarios, TerrainPresetsAndTheirOverrides) {
  const Scenario lake = MakeScenario("lake-orbiter-transect", {});
  EXPECT_EQ(lake.terrain.trough_max_side_slope_deg, 20.0);
  EXPECT_EQ(lake.motion.suspension.kind, SuspensionKind::kRockerBogie);
  const Scenario rough = MakeScenario("lake-orbiter-rough", {});
  EXPECT_EQ(rough.terrain.trough_max_side_slope_deg, 90.0);
  EXPECT_EQ(rough.terrain.trough_depth_max_m, 0.6);
  EXPECT_EQ(rough.terrain.rock_diameter_max_m, lake.terrain.rock_diameter_max_m);
  const Scenario boulders = MakeScenario("lake-orbiter-boulders", {});
  EXPECT_EQ(boulders.terrain.rock_diameter_max_m, 1.2);
  EXPECT_EQ(boulders.terrain.trough_max_side_slope_deg, 20.0);
  // The overrides apply the same presets to any polygon scenario.
  ScenarioOverrides o;
  o.relief = "rough";
  o.rocks = "boulders";
  const Scenario mock = MakeScenario("mock-rover", o);
  EXPECT_EQ(mock.terrain.trough_depth_max_m, rough.terrain.trough_depth_max_m);
  EXPECT_EQ(mock.terrain.rock_plateau_fraction, boulders.terrain.rock_plateau_fraction);
  // Boulders are many in the near field: the realised cover of rocks over
  // 0.3 m across is far above the pebble field's.
  const auto large_cover = [](const Scenario& s) {
    const Terrain t(s.terrain);
    double area = 0.0;
    for (const Rock& r : t.RocksNear(10.0, 0.0, 5.0)) {
      if (2.0 * r.radius_m > 0.3) area += std::numbers::pi * r.semi_major_m * r.semi_minor_m;
    }
    return area / (std::numbers::pi * 25.0);
  };
  EXPECT_GT(large_cover(boulders), 0.03);
  EXPECT_GT(large_cover(boulders), 5.0 * large_cover(lake));
}

TEST(Scenarios, CamerasAreMountedAsSpecified) {
  const std::vector<CameraSpec> rig = DevonStereoRig(640, 480);
  const Eigen::Vector3d axis = rig[0].rover_from_camera.RotationMatrix().col(2);
  EXPECT_NEAR(std::asin(-axis.z()) * 180 / std::numbers::pi, 20.0, 1e-9);  // 20° down
  EXPECT_NEAR(2 * std::atan(320.0 / rig[0].intrinsics.fx()) * 180 / std::numbers::pi, 70.0, 1e-9);
  EXPECT_NEAR((rig[1].rover_from_camera.translation - rig[0].rover_from_camera.translation).norm(), 0.24, 1e-12);
  const CameraSpec side = SideLookingCamera();
  const Eigen::Vector3d side_axis = side.rover_from_camera.RotationMatrix().col(2);
  EXPECT_NEAR(side_axis.y(), -std::cos(37 * std::numbers::pi / 180), 1e-12);  // to the rover's right
  EXPECT_NEAR(side_axis.z(), -std::sin(37 * std::numbers::pi / 180), 1e-12);  // 37° down
  EXPECT_NEAR(side.rover_from_camera.translation.z(), 0.77, 1e-12);
  EXPECT_NEAR(2 * std::atan(320.0 / side.intrinsics.fx()) * 180 / std::numbers::pi, 43.0, 1e-9);
}

// The pose the rover believes it has: the truth at designation, then each
// step's true motion with its travel over-estimated as the slipping wheels
// see it and a heading error; pitch and roll stay the truth's.
TEST(Scenarios, TargetApproachAimsTheMastFromTheOnboardEstimate) {
  const Scenario s = MakeScenario("target-approach", {});
  const SimulatedWorld world(s);
  const ScenarioGeometry& g = world.geometry();
  const size_t n = g.frame_times.size();
  ASSERT_GT(n, 20u);
  ASSERT_TRUE(g.target_in_site.has_value());
  // The aimed point: on the rock's upper face, a quarter of its height below the top.
  const Eigen::Vector3d target =
      world.placed_rock_surface().RockTop(0) - Eigen::Vector3d(0, 0, 0.25 * s.placed_rocks[0].height_m);
  EXPECT_EQ(*g.target_in_site, target);
  // The first frame is about 10 m from the target, the last within the standoff.
  EXPECT_NEAR((g.site_from_rover.front().pose.translation - target).head<2>().norm(), 10.0, 0.5);
  EXPECT_LT((g.site_from_rover.back().pose.translation - target).head<2>().norm(), 1.3);
  ASSERT_EQ(g.onboard_site_from_rover.size(), n);
  ASSERT_EQ(g.true_mast_azimuth_rad.size(), n);
  // Designation: the estimate is the truth, the head points exactly at the target.
  EXPECT_EQ(g.onboard_site_from_rover[0].pose.translation, g.site_from_rover[0].pose.translation);
  EXPECT_EQ(g.mast_azimuth_rad[0], g.true_mast_azimuth_rad[0]);
  EXPECT_EQ(g.mast_elevation_rad[0], g.true_mast_elevation_rad[0]);
  const CameraSpec& narrow = s.cameras[2];
  const Eigen::Vector2d centre(319.5, 239.5);
  double largest_pointing_error = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const Rigid3d& truth = g.site_from_rover[i].pose;
    const Rigid3d& onboard = g.onboard_site_from_rover[i].pose;
    EXPECT_EQ(g.onboard_site_from_rover[i].t, g.frame_times[i]);
    // The true-pointing angles centre the target in the narrow camera (on the head's boresight).
    const auto exact = narrow.intrinsics.Project(
        world.SiteFromCamera(narrow, truth, g.true_mast_azimuth_rad[i], g.true_mast_elevation_rad[i]).Inverse() *
        target);
    ASSERT_TRUE(exact.has_value()) << i;
    EXPECT_LT((*exact - centre).norm(), 1e-6) << "frame " << i;
    // The commanded angles are those that centre it from the estimate.
    const auto [az, el] = world.PointMast(onboard, target);
    EXPECT_NEAR(g.mast_azimuth_rad[i], az, 1e-15);
    EXPECT_NEAR(g.mast_elevation_rad[i], el, 1e-15);
    // Pitch and roll of the estimate are the truth's (its body z row).
    EXPECT_LT((onboard.RotationMatrix().row(2) - truth.RotationMatrix().row(2)).norm(), 1e-12) << "frame " << i;
    const auto aimed = narrow.intrinsics.Project(world.TargetInCamera(narrow, i));
    ASSERT_TRUE(aimed.has_value()) << i;
    // The 45° left camera keeps it in view all the way (docs/simulate.md: every seed 1-20 does).
    const auto left = s.cameras[0].intrinsics.Project(world.TargetInCamera(s.cameras[0], i));
    EXPECT_TRUE(left && s.cameras[0].intrinsics.InImage(*left)) << "frame " << i;
    if (i >= 4) {
      EXPECT_GT((*aimed - centre).norm(), 0.1) << "frame " << i;  // never exactly centred again
    }
    largest_pointing_error =
        std::max(largest_pointing_error, std::hypot(g.mast_azimuth_rad[i] - g.true_mast_azimuth_rad[i],
                                                    g.mast_elevation_rad[i] - g.true_mast_elevation_rad[i]));
  }
  std::printf("seed 1: final onboard position error %.3f m, largest pointing error %.2f deg\n",
              (g.onboard_site_from_rover.back().pose.translation - g.site_from_rover.back().pose.translation).norm(),
              largest_pointing_error * 180 / std::numbers::pi);
  EXPECT_GT(largest_pointing_error, 0.5 * std::numbers::pi / 180);
}

// Without heading noise the estimate's error is the wheels' over-estimate of
// travel alone: the path excess equals the slip integrated over the drive,
// ∫ s / (1 − s) dd, and the rover believes itself nearer the target than it
// is, so the head looks too low and the target sits above the image centre.
TEST(Scenarios, TargetApproachPointingErrorIsTheSlip) {
  Scenario s = MakeScenario("target-approach", {});
  s.onboard.heading_noise_rad_per_step = 0.0;
  const SimulatedWorld world(s);
  const ScenarioGeometry& g = world.geometry();
  const Motion& motion = world.motion();
  const size_t n = g.frame_times.size();
  double excess = 0.0, slip_integral = 0.0;
  for (size_t i = 1; i < n; ++i) {
    const Eigen::Vector3d step = g.site_from_rover[i].pose.translation - g.site_from_rover[i - 1].pose.translation;
    const Eigen::Vector3d believed =
        g.onboard_site_from_rover[i].pose.translation - g.onboard_site_from_rover[i - 1].pose.translation;
    // Along the true step, never shorter: slip only adds wheel travel.
    EXPECT_LT((believed.normalized() - step.normalized()).norm() * step.norm(), 1e-9) << "step " << i;
    EXPECT_GE(believed.norm(), step.norm() - 1e-12) << "step " << i;
    excess += believed.norm() - step.norm();
    // The slip along the drive, sampled every 5 cm of travel.
    const double d0 = motion.DistanceTravelled(g.frame_times[i - 1]), d1 = motion.DistanceTravelled(g.frame_times[i]);
    const int samples = static_cast<int>(std::ceil((d1 - d0) / 0.05));
    for (int k = 0; k < samples; ++k) {
      const double slip = motion.Slip(motion.TimeAtDistance(d0 + (k + 0.5) * (d1 - d0) / samples));
      slip_integral += slip / (1.0 - slip) * (d1 - d0) / samples;
    }
  }
  const double error =
      (g.onboard_site_from_rover.back().pose.translation - g.site_from_rover.back().pose.translation).norm();
  std::printf("no heading noise: path excess %.4f m, slip integral %.4f m, final position error %.4f m\n", excess,
              slip_integral, error);
  EXPECT_GT(slip_integral, 0.02 * 9.0);                      // at least the 2 % base slip over ~9 m
  EXPECT_NEAR(excess, slip_integral, 0.02 * slip_integral);  // chord vs arc of the steps on rough ground
  EXPECT_GT(error, 0.8 * excess);                            // the steps head much the same way
  // Near the target the head looks too low: the target is above the centre of the narrow image.
  const CameraSpec& narrow = s.cameras[2];
  for (size_t i = n - 5; i < n; ++i) {
    const auto px = narrow.intrinsics.Project(world.TargetInCamera(narrow, i));
    ASSERT_TRUE(px.has_value());
    EXPECT_LT(px->y(), 239.5 - 5.0) << "frame " << i;
    EXPECT_GT(g.true_mast_elevation_rad[i], g.mast_elevation_rad[i]) << "frame " << i;
  }
  // The same seed gives the same estimate; another, another heading error.
  Scenario noisy = s;
  noisy.onboard.heading_noise_rad_per_step = 0.1 * std::numbers::pi / 180;
  const Trajectory a = OnboardEstimate(motion, g.site_from_rover, noisy.onboard);
  const Trajectory b = OnboardEstimate(motion, g.site_from_rover, noisy.onboard);
  EXPECT_EQ(a.back().pose.translation, b.back().pose.translation);
  noisy.onboard.seed += 1;
  const Trajectory c = OnboardEstimate(motion, g.site_from_rover, noisy.onboard);
  EXPECT_GT((a.back().pose.translation - c.back().pose.translation).norm(), 1e-4);
  noisy.onboard.heading_noise_rad_per_step = -1.0;
  EXPECT_EQ(testing::OptionErrorField([&] { noisy.Check(); }), "OnboardEstimateOptions.heading_noise_rad_per_step");
}

// The start of target-approach at 160x120, its path cut after the first
// step (so the sensors are simulated for seconds, not the whole approach):
// the frame at the start, one in the start dwell, one after the first turn
// and one after the first 25 cm step. truth/target.csv locates the
// designated point where the dataset's own geometry puts it, the rendered
// ground-truth depth sees it there, and the designation in dataset.json is
// its projection in the first left image.
TEST(TargetApproachSimulation, TruthFileLocatesTheDesignatedPoint) {
  ScenarioOverrides o;
  o.resolution = "160x120";
  Scenario scenario = MakeScenario("target-approach", o);
  scenario.path = scenario.path.Truncated(0.25);
  testing::TempDir dir;
  SimulateOptions options = Quiet(2);
  options.write_depth = true;
  Simulate(scenario, dir.path(), options);
  const Dataset ds = ReadDataset(dir.path());
  ASSERT_EQ(ds.frames.size(), 4u);
  ASSERT_TRUE(ds.target.has_value());
  EXPECT_EQ(ds.target->camera, "mast_left");
  EXPECT_EQ(ds.target->frame, 0);
  ASSERT_EQ(ds.metadata["truth"]["target"], "truth/target.csv");
  const JsonReader metadata(&ds.metadata, "dataset.json", "metadata");
  const Eigen::Vector3d target_in_world = metadata["target"].Vector3("world");
  const SimulatedWorld world(scenario);
  const CsvTable table = ReadCsv(dir / "truth" / "target.csv", {"index", "camera", "u", "v", "depth_m", "in_view",
                                                                "visible", "true_azimuth_rad", "true_elevation_rad"});
  ASSERT_EQ(table.num_rows(), 12u);  // every frame, every mast camera
  double largest_offset = 0.0;
  for (size_t r = 0; r < table.num_rows(); ++r) {
    const int64_t index = table.Int(r, "index");
    const Frame& frame = ds.frames[static_cast<size_t>(index)];
    const DatasetCamera& cam = ds.Camera(table.String(r, "camera"));
    const std::string where = cam.name + " frame " + std::to_string(index);
    const Rigid3d world_from_camera = *ds.groundtruth->Interpolate(frame.t) * ds.RoverFromCamera(cam, frame);
    const Eigen::Vector3d p = world_from_camera.Inverse() * target_in_world;
    const auto px = cam.intrinsics.Project(p);
    ASSERT_TRUE(px.has_value()) << where;
    const Eigen::Vector2d uv(table.Double(r, "u"), table.Double(r, "v"));
    EXPECT_LT((uv - *px).norm(), 1e-4) << where;
    EXPECT_NEAR(table.Double(r, "depth_m"), p.z(), 1e-5) << where;
    EXPECT_EQ(table.Int(r, "in_view"), 1) << where;
    EXPECT_EQ(table.Int(r, "visible"), 1) << where;
    EXPECT_EQ(table.Double(r, "true_azimuth_rad"), world.geometry().true_mast_azimuth_rad[index]) << where;
    EXPECT_EQ(table.Double(r, "true_elevation_rad"), world.geometry().true_mast_elevation_rad[index]) << where;
    // The head was commanded where the estimate said (frames.csv): exactly at
    // designation, off the truth once the rover has moved.
    const double pointing_error = std::hypot(frame.mast_azimuth_rad - table.Double(r, "true_azimuth_rad"),
                                             frame.mast_elevation_rad - table.Double(r, "true_elevation_rad"));
    if (index == 0) {
      EXPECT_LT(pointing_error, 1e-15) << where;
    }
    if (index >= 2) {
      EXPECT_GT(pointing_error, 1e-4) << where;
    }
    // Back-projecting the rendered depth around that pixel lands on the
    // designated point (within the depth tolerance and a pixel footprint).
    const cv::Mat depth = cv::imread((dir / "truth" / "depth" / cam.name / fmt::format("{:06d}.tiff", index)).string(),
                                     cv::IMREAD_UNCHANGED);
    ASSERT_EQ(depth.type(), CV_32FC1) << where;
    const int u0 = static_cast<int>(std::lround(uv.x())), v0 = static_cast<int>(std::lround(uv.y()));
    double nearest = std::numeric_limits<double>::infinity();
    for (int v = v0 - 1; v <= v0 + 1; ++v) {
      for (int u = u0 - 1; u <= u0 + 1; ++u) {
        const float z = depth.at<float>(v, u);
        if (std::isfinite(z))
          nearest = std::min(nearest, (z * cam.intrinsics.Unproject(Eigen::Vector2d(u, v)) - p).norm());
      }
    }
    const double footprint = p.z() / cam.intrinsics.fx();
    EXPECT_LT(nearest, 0.01 * p.z() + 0.005 + 1.5 * footprint) << where;
    if (cam.name == "mast_left") largest_offset = std::max(largest_offset, (uv - Eigen::Vector2d(79.5, 59.5)).norm());
    // The designation is the pixel whose depth gave the designated point: an
    // integer pixel, on which the point projects to within the renderer's
    // level of detail (the point has the surface's exact height; at 160x120
    // a pixel spans 5 cm of the rock 10 m away, and the level's surface
    // follows the rock's face to a few millimetres: under a pixel).
    if (index == 0 && cam.name == "mast_left") {
      EXPECT_EQ(ds.target->pixel, ds.target->pixel.array().round().matrix());
      EXPECT_LT((uv - ds.target->pixel).norm(), 1.0);
    }
  }
  const nlohmann::json summary = ParseJson(ReadFileBytes(dir / "truth" / "simulation.json"), "simulation.json");
  EXPECT_NEAR(summary.at("target").at("max_offset_from_centre_px").get<double>(), largest_offset, 1e-5);
  EXPECT_EQ(summary.at("target").at("frames_in_view").get<int>(), 4);
  EXPECT_NEAR(summary.at("target").at("onboard_final_position_error_m").get<double>(),
              (world.geometry().onboard_site_from_rover.back().pose.translation -
               world.geometry().site_from_rover.back().pose.translation)
                  .norm(),
              1e-12);
  // After the first step the rover believes it went further than it did.
  EXPECT_GT(summary.at("target").at("onboard_final_position_error_m").get<double>(), 0.25 * 0.02 * 0.9);
}

TEST(Scenarios, BadNamesAndOptionsAreErrors) {
  EXPECT_NE(testing::ErrorMessage([] { MakeScenario("moon", {}); }).find("--scenario"), std::string::npos);
  ScenarioOverrides o;
  o.resolution = "640by480";
  EXPECT_NE(testing::ErrorMessage([&] {
              MakeScenario("lake-orbiter-transect", o);
            }).find("ScenarioOverrides: resolution: expected WIDTHxHEIGHT"),
            std::string::npos);
  o = {};
  o.arc_deg = 300;
  EXPECT_NE(testing::ErrorMessage([&] { MakeScenario("flat-arc", o); }).find("ScenarioOverrides: arc_deg: expected"),
            std::string::npos);
  o = {};
  o.illumination_change = 2.0;
  EXPECT_NE(
      testing::ErrorMessage([&] { MakeScenario("tiny", o); }).find("ScenarioOverrides: illumination_change: expected"),
      std::string::npos);
  o = {};
  o.max_frames = -3;
  EXPECT_NE(testing::ErrorMessage([&] { MakeScenario("tiny", o); }).find("ScenarioOverrides: max_frames: expected"),
            std::string::npos);
  Scenario s = MakeScenario("tiny", {});
  s.max_frames = -1;
  EXPECT_NE(testing::ErrorMessage([&] { s.Check(); }).find("Scenario: max_frames: expected"), std::string::npos);
  // Each is an OptionError naming its struct and field.
  o = {};
  o.arc_radius_m = 0.1;
  EXPECT_EQ(testing::OptionErrorField([&] { MakeScenario("flat-arc", o); }), "ScenarioOverrides.arc_radius_m");
  o = {};
  o.resolution = "8x8";
  EXPECT_EQ(testing::OptionErrorField([&] { o.Check(); }), "ScenarioOverrides.resolution");
  OrbitalOptions orbital;
  orbital.ambient = 1.0;
  EXPECT_EQ(testing::OptionErrorField([&] { orbital.Check(); }), "OrbitalOptions.ambient");
}

TEST(Scenarios, BoundOptionErrorsNameTheFlags) {
  CLI::App app;
  ScenarioOverrides o;
  OptionsBinder binder(&app);
  o.Bind(binder);
  o.max_frames = -3;
  EXPECT_EQ(testing::ErrorMessage([&] { MakeScenario("tiny", o); }), "--frames: expected a non-negative frame limit");
  o = {};
  o.resolution = "640by480";
  EXPECT_NE(testing::ErrorMessage([&] { MakeScenario("tiny", o); }).find("--resolution: expected WIDTHxHEIGHT"),
            std::string::npos);
  o = {};
  o.resolution = "320x240";
  EXPECT_NE(testing::ErrorMessage([&] { MakeScenario("flat-straight", o); }).find("--resolution: expected no"),
            std::string::npos);
  o = {};
  o.arc_deg = 30;
  EXPECT_NE(testing::ErrorMessage([&] { MakeScenario("flat-arc", o); }).find("--arc-deg: expected"), std::string::npos);
  o = {};
  o.arc_radius_m = 20;
  EXPECT_NE(testing::ErrorMessage([&] { MakeScenario("flat-arc", o); }).find("--arc-radius: expected"),
            std::string::npos);
  o = {};
  o.illumination_change = 0.95;
  EXPECT_NE(testing::ErrorMessage([&] { MakeScenario("tiny", o); }).find("--illumination-change: expected"),
            std::string::npos);
}

}  // namespace
}  // namespace traverse::sim
