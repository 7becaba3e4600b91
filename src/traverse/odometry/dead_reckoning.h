// Wheel + gyro dead reckoning: the rover's motion from its wheel encoders and
// IMU angular rates, as onboard navigation does between visual updates.
//
// Attitude is integrated from the gyro (rotated into the rover frame through
// rover_from_imu); without an IMU, heading comes from the wheel differential
// (skid steer: dψ = (Δs_right − Δs_left) / track width) on a level plane.
// Translation is the mean wheel travel along the body x axis at the current
// attitude. Wheel slip is not observable here: with slip ratio s the distance
// is overestimated by 1/(1 − s) — which is why visual odometry exists.
//
// Standstills (both wheels still for at least 0.2 s, with an IMU) aid the
// attitude, as a rover's navigation does at every stop: the attitude holds
// still there (zero rate); the gyro's mean there is its bias (a running mean
// over the standstills so far, subtracted from then on); and the mean
// specific force is gravity, so the attitude is tilted back onto the first
// standstill's gravity direction (the heading is untouched: only vision or
// a sun sensor observes it). A rover that never stops is integrated from the
// gyro alone, as before.
//
//   DeadReckoning dr(dataset);                   // needs wheels (+ imu)
//   Rigid3d step = dr.RelativeMotion(t0, t1);   // rover_t0_from_rover_t1
//   Trajectory traj = dr.Integrate(frame_times); // world_from_rover, F0 at times[0]
#pragma once

#include <optional>
#include <vector>

#include "traverse/geometry/trajectory.h"
#include "traverse/io/dataset.h"

namespace traverse {

class DeadReckoning {
 public:
  // Throws Error if the dataset has no wheel data (or too little of it).
  explicit DeadReckoning(const Dataset& dataset, bool use_gyro = true);
  DeadReckoning(const WheelConfig& wheels, const std::vector<WheelSample>& wheel_samples,
                const std::optional<ImuConfig>& imu, const std::vector<ImuSample>& imu_samples, bool use_gyro = true);

  // odom_from_rover at time t (odom = the rover at the first wheel sample),
  // interpolated; std::nullopt outside the data span.
  std::optional<Rigid3d> Pose(double t) const;
  // rover_t0_from_rover_t1; std::nullopt if either time is outside the data.
  std::optional<Rigid3d> RelativeMotion(double t0, double t1) const;
  // world_from_rover at every time (F0 = the rover at times.front()); times
  // outside the data span are clamped to its ends.
  Trajectory Integrate(const std::vector<double>& times) const;

  bool uses_gyro() const { return uses_gyro_; }
  double start_time() const { return odom_.front().t; }
  double end_time() const { return odom_.back().t; }

 private:
  void Build(const WheelConfig& wheels, const std::vector<WheelSample>& wheel_samples,
             const std::optional<ImuConfig>& imu, const std::vector<ImuSample>& imu_samples, bool use_gyro);

  Trajectory odom_;  // odom_from_rover at every wheel sample
  bool uses_gyro_ = false;
};

}  // namespace traverse
