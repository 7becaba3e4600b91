#include <gtest/gtest.h>

#include <numbers>

#include "test_support.h"
#include "traverse/geometry/se3.h"
#include "traverse/io/dataset.h"
#include "traverse/io/json_file.h"
#include "traverse/util/error.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

Dataset MakeDataset() {
  Dataset ds;
  ds.name = "unit";
  DatasetCamera left;
  left.name = "left";
  left.intrinsics = PinholeCamera(400.5, 401.25, 319.5, 239.25, 640, 480, {-0.1, 0.02, 1e-4, -2e-4, 0.001});
  left.rover_from_camera = Rigid3d(RoverFromForwardCameraRotation(), Eigen::Vector3d(0.5, 0.12, 1.0));
  DatasetCamera right = left;
  right.name = "right";
  right.rover_from_camera = left.rover_from_camera * Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.24, 0, 0));
  ds.cameras = {left, right};
  ds.stereo = StereoPairing{"left", "right"};
  for (int i = 0; i < 5; ++i) ds.frames.push_back({i, 0.1 * i + 1e-9, "left/" + std::to_string(i) + ".png", "right/" + std::to_string(i) + ".png"});
  ds.imu = ImuConfig{200.0, Rigid3d(), 1e-3, 1e-4, 1e-5, 1e-6};
  for (int i = 0; i < 20; ++i) ds.imu_samples.push_back({0.005 * i, Eigen::Vector3d(0.1, -0.2, 9.81 + 1e-7 * i), Eigen::Vector3d(1e-3, 0, -1e-3)});
  ds.wheels = WheelConfig{50.0, 0.125, 0.6};
  for (int i = 0; i < 5; ++i) ds.wheel_samples.push_back({0.02 * i, 0.1 * i, 0.1 * i + 1e-6});
  ds.gpr = GprConfig{"LINE00", 250.0, 0.4, 512, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.6, 0, 0.2))};
  for (int i = 0; i < 4; ++i) ds.gpr_traces.push_back({i, 0.2 * i});
  Trajectory gt;
  for (int i = 0; i < 5; ++i) gt.Add(0.1 * i, ExpSE3((Vector6d() << 0.1 * i, 0, 0, 0, 0, 0.01 * i).finished()));
  ds.groundtruth = gt;
  ds.orbital = {"orbital/ori.tif"};
  ds.metadata = {{"scenario", "unit"}, {"seed", 7}};
  ds.target = TargetDesignation{"left", 3, Eigen::Vector2d(412.0625, 87.3)};
  return ds;
}

TEST(Dataset, WriteReadRoundTrip) {
  testing::TempDir dir;
  const Dataset ds = MakeDataset();
  WriteDataset(ds, dir.path());
  const Dataset back = ReadDataset(dir.path());
  EXPECT_EQ(back.name, ds.name);
  ASSERT_EQ(back.cameras.size(), 2u);
  const PinholeCamera& k = back.cameras[0].intrinsics;
  EXPECT_EQ(k.fx(), 400.5);
  EXPECT_EQ(k.fy(), 401.25);
  EXPECT_EQ(k.cy(), 239.25);
  EXPECT_EQ(k.width(), 640);
  EXPECT_EQ(k.distortion().p2, -2e-4);
  EXPECT_LT((back.cameras[1].rover_from_camera.ToMatrix() - ds.cameras[1].rover_from_camera.ToMatrix()).norm(), 1e-15);
  EXPECT_NEAR(back.RightFromLeft().translation.norm(), 0.24, 1e-12);
  ASSERT_EQ(back.frames.size(), 5u);
  EXPECT_EQ(back.frames[3].right, "right/3.png");
  EXPECT_NEAR(back.frames[3].t, ds.frames[3].t, 1e-12);
  ASSERT_EQ(back.imu_samples.size(), 20u);
  EXPECT_NEAR(back.imu_samples[19].accel.z(), ds.imu_samples[19].accel.z(), 1e-8);
  EXPECT_EQ(back.imu->rate_hz, 200.0);
  EXPECT_EQ(back.wheels->track_width_m, 0.6);
  EXPECT_NEAR(back.wheel_samples[4].right_rad, 0.4 + 1e-6, 1e-12);
  EXPECT_EQ(back.gpr->samples_per_trace, 512);
  EXPECT_EQ(back.gpr->line, "LINE00");
  EXPECT_EQ(back.gpr_traces.size(), 4u);
  ASSERT_TRUE(back.groundtruth.has_value());
  EXPECT_EQ(back.groundtruth->size(), 5u);
  EXPECT_EQ(back.orbital, ds.orbital);
  ASSERT_TRUE(back.target.has_value());
  EXPECT_EQ(back.target->camera, "left");
  EXPECT_EQ(back.target->frame, 3);
  EXPECT_EQ(back.target->pixel, ds.target->pixel);  // written to the last bit
  EXPECT_EQ(back.metadata, ds.metadata);
  // No temporary files are left behind.
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir.path())) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }
}

// Mast cameras: head_from_camera is stored, frames carry the head angles, and
// RoverFromCamera points the boresight where the angles say.
TEST(Dataset, MastCamerasFollowTheHeadAngles) {
  testing::TempDir dir;
  Dataset ds = MakeDataset();
  ds.mast = MastConfig{Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.4, 0.0, 1.3))};
  // Camera looking along the head's x axis: camera z = head x, camera x = -head y, camera y = -head z.
  for (DatasetCamera& c : ds.cameras) {
    c.on_mast = true;
    c.head_from_camera = Rigid3d(RoverFromForwardCameraRotation(), Eigen::Vector3d(0, c.name == "left" ? 0.1 : -0.1, 0));
  }
  ds.frames[2].mast_azimuth_rad = std::numbers::pi / 2;
  ds.frames[3].mast_elevation_rad = -std::numbers::pi / 6;
  WriteDataset(ds, dir.path());
  const Dataset back = ReadDataset(dir.path());
  ASSERT_TRUE(back.mast.has_value());
  EXPECT_TRUE(back.cameras[0].on_mast);
  EXPECT_NEAR(back.frames[2].mast_azimuth_rad, std::numbers::pi / 2, 1e-12);
  EXPECT_NEAR(back.RightFromLeft().translation.norm(), 0.2, 1e-12);
  const DatasetCamera& left = back.Camera("left");
  auto boresight = [&](const Frame& f) { return back.RoverFromCamera(left, f).RotationMatrix().col(2).eval(); };
  EXPECT_LT((boresight(back.frames[0]) - Eigen::Vector3d::UnitX()).norm(), 1e-12);   // straight ahead
  EXPECT_LT((boresight(back.frames[2]) - Eigen::Vector3d::UnitY()).norm(), 1e-12);   // 90° left
  const Eigen::Vector3d thirty_down(std::cos(std::numbers::pi / 6), 0, -0.5);
  EXPECT_LT((boresight(back.frames[3]) - thirty_down).norm(), 1e-12);
  // The head's rotation centre stays put: the left camera is 0.1 m left of it.
  EXPECT_LT((back.RoverFromCamera(left, back.frames[2]).translation - Eigen::Vector3d(0.3, 0.0, 1.3)).norm(), 1e-12);
}

class DatasetErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    WriteDataset(MakeDataset(), dir_.path());
    manifest_ = ReadJsonFile(dir_ / "dataset.json");
  }
  // The manifest as written, before any test edit.
  nlohmann::json Manifest() const { return manifest_; }
  void Write(const nlohmann::json& j) { testing::WriteText(dir_ / "dataset.json", j.dump(2)); }
  std::string ErrorOf() const {
    return testing::ErrorMessage([&] { ReadDataset(dir_.path()); });
  }
  testing::TempDir dir_;
  nlohmann::json manifest_;
};

TEST_F(DatasetErrors, MissingOrWrongManifestFields) {
  nlohmann::json j = Manifest();
  j["cameras"][0].erase("fx");
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: cameras[0].fx: expected a value (missing)"), std::string::npos) << ErrorOf();
  j = Manifest();
  j["cameras"][1]["fy"] = -3;
  Write(j);
  EXPECT_NE(ErrorOf().find("cameras[1].fy: expected a positive number"), std::string::npos) << ErrorOf();
  j = Manifest();
  j["version"] = 99;
  Write(j);
  EXPECT_NE(ErrorOf().find("version: expected 1, got 99"), std::string::npos) << ErrorOf();
  j = Manifest();
  j["stereo"]["right"] = "nope";
  Write(j);
  EXPECT_NE(ErrorOf().find("stereo.left/right"), std::string::npos) << ErrorOf();
}

// A designated target names an existing camera and frame and a pixel
// inside that camera's image, edges included.
TEST_F(DatasetErrors, BadTargetDesignation) {
  nlohmann::json j = Manifest();
  j["target"]["pixel"] = {-0.5, 479.5};  // the image's outer corner is inside
  Write(j);
  EXPECT_EQ(ReadDataset(dir_.path()).target->pixel, Eigen::Vector2d(-0.5, 479.5));
  j["target"]["pixel"] = {639.5001, 10.0};
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.pixel: expected a pixel [u, v] inside the 640x480 image of left, "
                           "[-0.5, 639.5] x [-0.5, 479.5], got [639.5001, 10]"),
            std::string::npos)
      << ErrorOf();
  j["target"]["pixel"] = {10.0, -0.75};
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.pixel: expected a pixel [u, v] inside"), std::string::npos)
      << ErrorOf();
  j["target"]["pixel"] = {10.0};
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.pixel: expected two finite numbers [u, v] [px], got [10.0]"),
            std::string::npos)
      << ErrorOf();
  j["target"]["pixel"] = {10.0, nullptr};  // what a NaN becomes in JSON
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.pixel: expected two finite numbers"), std::string::npos) << ErrorOf();
  j = Manifest();
  j["target"]["camera"] = "mast_left";
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.camera: expected the name of a camera in 'cameras', got 'mast_left'"),
            std::string::npos)
      << ErrorOf();
  j = Manifest();
  j["target"]["frame"] = 5;
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.frame: expected the index of a frame in frames.csv, got 5"),
            std::string::npos)
      << ErrorOf();
  j["target"]["frame"] = 1.5;
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.frame: expected an integer"), std::string::npos) << ErrorOf();
  j = Manifest();
  j["target"].erase("camera");
  Write(j);
  EXPECT_NE(ErrorOf().find("dataset.json: target.camera: expected"), std::string::npos) << ErrorOf();
  // No target: none read.
  j = Manifest();
  j.erase("target");
  Write(j);
  EXPECT_FALSE(ReadDataset(dir_.path()).target.has_value());
}

TEST_F(DatasetErrors, ZeroBaselineIsRejected) {
  nlohmann::json j = Manifest();
  j["cameras"][1]["rover_from_camera"] = j["cameras"][0]["rover_from_camera"];
  Write(j);
  EXPECT_NE(ErrorOf().find("non-zero baseline"), std::string::npos) << ErrorOf();
}

TEST_F(DatasetErrors, BadFramesNameLineAndField) {
  testing::WriteText(dir_ / "frames.csv", "index,t,left,right\n0,0.0,a.png,b.png\n1,0.0,c.png,d.png\n");
  EXPECT_NE(ErrorOf().find("frames.csv:3: t: expected times strictly increasing"), std::string::npos) << ErrorOf();
  testing::WriteText(dir_ / "frames.csv", "index,t,left,right\n0,0.0,../../etc/passwd,b.png\n");
  EXPECT_NE(ErrorOf().find("frames.csv:2: left/right: expected an image path inside the dataset folder"),
            std::string::npos) << ErrorOf();
  testing::WriteText(dir_ / "frames.csv", "index,t,left,right\n0,0.0,a.png,\n");
  EXPECT_NE(ErrorOf().find("frames.csv:2: right: expected an image path (stereo dataset)"), std::string::npos) << ErrorOf();
  testing::WriteText(dir_ / "frames.csv", "index,t,left\n0,0.0,a.png\n");
  EXPECT_NE(ErrorOf().find("frames.csv:1: header: expected columns right"), std::string::npos) << ErrorOf();
}

TEST_F(DatasetErrors, BadSensorFiles) {
  testing::WriteText(dir_ / "imu.csv", "t,ax,ay,az,gx,gy,gz\n0,1,2,3,4,5,nan\n");
  EXPECT_NE(ErrorOf().find("imu.csv:2: gz: expected a finite number"), std::string::npos) << ErrorOf();
  WriteDataset(MakeDataset(), dir_.path());
  std::filesystem::remove(dir_ / "groundtruth.tum");
  EXPECT_NE(ErrorOf().find("groundtruth.tum: expected a readable file"), std::string::npos) << ErrorOf();
}

TEST(Dataset, MastAnglesTowardAPointPutItOnTheBoresight) {
  MastConfig mast{Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.3, 0.0, 1.4))};
  const Eigen::Vector3d p(4.0, 1.0, 0.2);
  const auto [az, el] = mast.AnglesToward(p);
  const Rigid3d rover_from_head = mast.RoverFromHead(az, el);
  const Eigen::Vector3d in_head = rover_from_head.Inverse() * p;
  EXPECT_NEAR(in_head.y(), 0.0, 1e-12);
  EXPECT_NEAR(in_head.z(), 0.0, 1e-12);
  EXPECT_GT(in_head.x(), 0.0);
}


TEST(Dataset, UnknownFolderIsAClearError) {
  testing::TempDir dir;
  try {
    ReadDataset(dir.path());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expected a dataset folder"), std::string::npos);
  }
  EXPECT_THROW(ReadDataset(dir / "missing"), Error);
}

}  // namespace
}  // namespace traverse
