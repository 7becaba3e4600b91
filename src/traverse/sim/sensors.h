// Simulated IMU and wheel encoders from a Motion (motion.h).
//
//   ImuOptions imu;                                    // 200 Hz, ADIS16448-class noise
//   imu.rover_from_imu = Rigid3d(Eigen::Quaterniond::Identity(), {0.2, 0.0, 0.3});
//   ImuSimulation imu_data = SimulateImu(motion, imu);
//   dataset.imu = imu_data.config;  dataset.imu_samples = imu_data.samples;
//   WheelSimulation wheels = SimulateWheels(motion, WheelOptions{});
//   dataset.wheels = wheels.config;  dataset.wheel_samples = wheels.samples;
//
// IMU conventions:
// - The site frame (x east, y north, z up) is treated as inertial: planetary
//   rotation (Mars 7.09e-5 rad/s, Earth 7.29e-5 rad/s) is not simulated.
// - Gravity in the site frame is g_site = (0, 0, −gravity_mps2).
// - Specific force, what an accelerometer measures, in the IMU frame:
//     f = R_imu_from_site (a_imu − g_site),
//   so a level IMU at rest reads f = (0, 0, +g).
// - a_imu is the acceleration of the IMU's own origin, with the lever arm
//   r = rover_from_imu.translation handled exactly:
//     a_imu = a_rover + R_site_from_rover (ω̇ × r + ω × (ω × r)),
//   with ω, ω̇ the rover's angular velocity and its derivative (rover frame).
// - Angular rate in the IMU frame: ω_imu = R_imu_from_rover ω.
// - Sample k is at t = StartTime() + k / rate_hz (no jitter), up to EndTime().
// - Errors (per axis, independent, seeded): measured = ideal + b(t) + n_k,
//     n_k ~ N(0, σ_d² · rate_hz)            (white; σ_d the noise density),
//     b_0 = bias + N(0, bias_std²)           (turn-on bias),
//     b_{k+1} = b_k + N(0, σ_w² / rate_hz)   (random walk; σ_w the bias walk).
//   The densities are continuous-time (Kalibr / EuRoC convention), so they go
//   into ImuConfig unchanged.
//
// Wheel conventions (skid-steer / differential drive):
// - Wheel angles are cumulative rotations from 0 at the first sample [rad],
//   positive rolling forward, one value per side.
// - left/right rim travel = (forward ∓ (track_width / 2) · yaw) / (1 − s)
//   integrated along the motion, where forward is the ground distance of the
//   rover origin and yaw the rotation about rover z (Motion::WheelTravelBetween):
//   on a straight with slip s, angle = distance / ((1 − s) · radius) exactly;
//   in a point turn by Δψ on flat ground, left = −(W/2) Δψ / ((1 − s) r).
// - Errors: a per-sample white angle error, a random walk in rim travel
//   (uneven rolling; grows with √travel), then quantisation to
//   ticks_per_revolution (rounded to the nearest tick).
#pragma once

#include <cstdint>
#include <vector>

#include "traverse/io/dataset.h"
#include "traverse/sim/motion.h"

namespace traverse::sim {

inline constexpr double kMarsGravity = 3.721;     // [m/s²]
inline constexpr double kEarthGravity = 9.80665;  // [m/s²], standard gravity

struct ImuOptions {
  // Sample rate [Hz], [1, 2000]; 100–500 Hz are typical.
  double rate_hz = 200.0;
  // Pose of the IMU in the rover frame: mounting rotation and lever arm [m].
  Rigid3d rover_from_imu;
  // Magnitude of gravity [m/s²], (0, 30]: Mars 3.721; Earth 9.80665 for
  // Devon-like analogue sites.
  double gravity_mps2 = kMarsGravity;
  // Continuous-time noise densities and bias random walks, >= 0. Defaults:
  // an ADIS16448-class MEMS IMU (the EuRoC values).
  double accel_noise_density = 2.0e-3;  // [m/s²/√Hz]
  double gyro_noise_density = 1.7e-4;   // [rad/s/√Hz]
  double accel_bias_walk = 3.0e-3;      // [m/s³/√Hz]
  double gyro_bias_walk = 1.9e-5;       // [rad/s²/√Hz]
  // Turn-on bias: a fixed part plus a seeded draw per axis with this
  // standard deviation, >= 0.
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero();  // [m/s²]
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();   // [rad/s]
  double accel_bias_std = 0.02;   // [m/s²]
  double gyro_bias_std = 5.0e-4;  // [rad/s] (~0.03 °/s)
  uint64_t seed = 0;
  // Threads for the error-free samples (<= 0: all cores); the output is
  // identical for every count (noise is drawn in sample order afterwards).
  int num_threads = 1;

  // A perfect IMU: every noise and bias term zero (same rate and mounting).
  ImuOptions NoiseFree() const;
  // The dataset.json description: rate, mounting, the four densities.
  ImuConfig Config() const;
  void Check() const;  // throws Error("ImuOptions", "<field>", ...)
};

struct ImuSimulation {
  ImuConfig config;
  std::vector<ImuSample> samples;
  // Ground truth of the bias at every sample (IMU frame), for evaluating
  // estimators; written by the dataset writer as metadata if wanted.
  std::vector<Eigen::Vector3d> accel_bias;
  std::vector<Eigen::Vector3d> gyro_bias;
};

// The error-free measurement of an IMU at rover_from_imu in state `state`.
ImuSample IdealImuSample(const RoverState& state, const Rigid3d& rover_from_imu, double gravity_mps2);

// Samples the IMU over [motion.StartTime(), motion.EndTime()]; throws Error
// for invalid options.
ImuSimulation SimulateImu(const Motion& motion, const ImuOptions& options);

struct WheelOptions {
  // Sample rate [Hz], (0, 1000].
  double rate_hz = 20.0;
  // Wheel radius [m], (0, 5]; MER / MSL-class 0.125 / 0.25.
  double wheel_radius_m = 0.125;
  // Distance between the left and right wheel contact lines [m], (0, 20].
  double track_width_m = 1.0;
  // Encoder resolution [ticks per wheel revolution], >= 0; 0: no quantisation.
  int ticks_per_revolution = 4096;
  // Standard deviation of a white error on each sampled angle [rad], >= 0.
  double angle_noise_rad = 0.0;
  // Random walk of each wheel's angle per √(rad of rotation) [rad/√rad], >= 0.
  double angle_walk_rad_per_sqrt_rad = 0.0;
  uint64_t seed = 0;
  int num_threads = 1;  // as ImuOptions::num_threads

  WheelConfig Config() const;
  void Check() const;  // throws Error("WheelOptions", "<field>", ...)
};

struct WheelSimulation {
  WheelConfig config;
  std::vector<WheelSample> samples;
  std::vector<double> slip;  // ground truth slip ratio at every sample
};

// Samples the encoders over [motion.StartTime(), motion.EndTime()].
WheelSimulation SimulateWheels(const Motion& motion, const WheelOptions& options);

}  // namespace traverse::sim
