// The in-memory dataset: what a rover logged on a traverse, whatever folder
// layout it came from. ReadDataset() recognises the native folder
// (dataset.json + frames.csv + ...; docs/formats/dataset.md) and a KITTI
// odometry sequence; every subcommand accepts either.
//
//   Dataset ds = ReadDataset("runs/lake-orbiter-transect");
//   const DatasetCamera& left = ds.Camera(ds.stereo->left);
//   cv::Mat img = cv::imread(ds.ImagePath(ds.frames[0].left).string(), cv::IMREAD_GRAYSCALE);
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "traverse/camera/pinhole.h"
#include "traverse/geometry/trajectory.h"

namespace traverse {

// A pan/tilt mast head (mast cameras). At azimuth az (about the rover's z
// axis, positive to the left) and elevation el (positive up) the head frame —
// x along the boresight, y left, z up at zero angles — is
//   rover_from_head = rover_from_mast · Rz(az) · Ry(−el),
// where rover_from_mast places the head's rotation centre in the rover frame.
struct MastConfig {
  Rigid3d rover_from_mast;
  Rigid3d RoverFromHead(double azimuth_rad, double elevation_rad) const;
  // The (azimuth, elevation) [rad] that put `p_in_rover` on the head's
  // boresight (its x axis), seen from the rotation centre: how a rover
  // points its mast at a target.
  std::pair<double, double> AnglesToward(const Eigen::Vector3d& p_in_rover) const;
};

struct DatasetCamera {
  std::string name;
  PinholeCamera intrinsics{1.0, 1.0, 0.0, 0.0, 1, 1};  // replaced by every reader
  // Body-fixed cameras: the camera in the rover frame. Mast cameras: the
  // pose at zero azimuth and elevation (kept consistent by readers).
  Rigid3d rover_from_camera;
  bool rectified = false;  // images already undistorted and rectified
  // Mast cameras move with the head; head_from_camera is fixed.
  bool on_mast = false;
  Rigid3d head_from_camera;
};

struct StereoPairing {
  std::string left;   // camera names
  std::string right;
};

struct Frame {
  int64_t index = 0;
  double t = 0.0;     // seconds since the dataset epoch
  std::string left;   // image path relative to the dataset root
  std::string right;  // empty for monocular data
  // Mast head angles when the frame's cameras are on the mast [rad]
  // (frames.csv columns mast_azimuth_rad, mast_elevation_rad); 0 otherwise.
  double mast_azimuth_rad = 0.0;
  double mast_elevation_rad = 0.0;
};

struct ImuConfig {
  double rate_hz = 0.0;
  Rigid3d rover_from_imu;
  // Continuous-time noise densities and bias random walks (simulator truth or
  // datasheet values); 0 when unknown.
  double accel_noise_density = 0.0;  // m/s²/√Hz
  double gyro_noise_density = 0.0;   // rad/s/√Hz
  double accel_bias_walk = 0.0;      // m/s³/√Hz
  double gyro_bias_walk = 0.0;       // rad/s²/√Hz
};

struct ImuSample {
  double t = 0.0;
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  // specific force in the IMU frame [m/s²]
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   // angular rate in the IMU frame [rad/s]
};

struct WheelConfig {
  double rate_hz = 0.0;
  double wheel_radius_m = 0.0;
  double track_width_m = 0.0;  // distance between left and right wheel contact lines
};

struct WheelSample {
  double t = 0.0;
  double left_rad = 0.0;   // cumulative wheel rotation
  double right_rad = 0.0;
};

struct GprConfig {
  std::string line;                    // file stem of gpr/LINE.DT1 + LINE.HD
  double antenna_frequency_mhz = 0.0;
  double sample_interval_ns = 0.0;
  int samples_per_trace = 0;
  Rigid3d rover_from_antenna;
};

struct GprTraceStamp {
  int64_t trace = 0;
  double t = 0.0;
};

// A target an operator designated: the pixel (fractional, the centre of the
// top-left pixel at (0, 0)) in the image of `camera` at the frame whose
// index is `frame` (dataset.json "target").
struct TargetDesignation {
  std::string camera;
  int64_t frame = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
};

struct Dataset {
  std::filesystem::path root;
  std::string name;
  std::string source;  // "traverse-dataset", "kitti", ...

  std::vector<DatasetCamera> cameras;
  std::optional<StereoPairing> stereo;
  std::vector<Frame> frames;

  std::optional<ImuConfig> imu;
  std::vector<ImuSample> imu_samples;
  std::optional<WheelConfig> wheels;
  std::vector<WheelSample> wheel_samples;
  std::optional<GprConfig> gpr;
  std::vector<GprTraceStamp> gpr_traces;

  std::optional<MastConfig> mast;         // when any camera is on_mast
  std::optional<Trajectory> groundtruth;  // world_from_rover
  std::vector<std::string> orbital;       // raster paths relative to root
  std::optional<TargetDesignation> target;             // e.g. the rock a target approach drives to
  nlohmann::json metadata = nlohmann::json::object();  // free-form (scenario, seed, truth files)

  // The camera called `name`; throws Error if there is none.
  const DatasetCamera& Camera(const std::string& name) const;
  // The first camera of the stereo pair, or the only camera.
  const DatasetCamera& LeftCamera() const;
  std::filesystem::path ImagePath(const std::string& relative) const { return root / relative; }
  // right_from_left of the stereo pair from the two rover_from_camera (the
  // same for body-fixed and mast cameras: both move with the head).
  Rigid3d RightFromLeft() const;
  // The camera in the rover frame at `frame` (mast angles applied for mast cameras).
  Rigid3d RoverFromCamera(const DatasetCamera& camera, const Frame& frame) const;
};

// Reads a dataset folder of any supported layout; throws Error naming the
// file and field for anything malformed or inconsistent.
Dataset ReadDataset(const std::filesystem::path& dir);
// The native layout only.
Dataset ReadNativeDataset(const std::filesystem::path& dir);

// Writes dataset.json, frames.csv and, where present, imu.csv, wheels.csv,
// gpr/traces.csv and groundtruth.tum into `dir` (created if needed), each
// atomically. Images are written by whoever produced them.
void WriteDataset(const Dataset& dataset, const std::filesystem::path& dir);

// dataset.json field conversions, shared with readers of other layouts.
nlohmann::json CameraToJson(const DatasetCamera& camera);

}  // namespace traverse
