#include "traverse/odometry/dead_reckoning.h"

#include <fmt/format.h>

#include <algorithm>

#include "traverse/geometry/se3.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

// Rover-frame angular velocity integrated over [t0, t1] from the gyro
// samples by the trapezoid rule on linearly interpolated rates.
class GyroIntegrator {
 public:
  GyroIntegrator(const ImuConfig& config, const std::vector<ImuSample>& samples)
      : rover_from_imu_(config.rover_from_imu.RotationMatrix()) {
    times_.reserve(samples.size());
    rates_.reserve(samples.size());
    for (const ImuSample& s : samples) {
      times_.push_back(s.t);
      rates_.push_back(rover_from_imu_ * s.gyro);
    }
  }

  // Rotation rover_t0_from_rover_t1, composed over every gyro interval inside.
  Eigen::Quaterniond Rotation(double t0, double t1) const {
    Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
    double t = t0;
    auto it = std::upper_bound(times_.begin(), times_.end(), t0);
    while (t < t1) {
      const double next = (it == times_.end()) ? t1 : std::min(t1, *it);
      if (next > t) {
        const Eigen::Vector3d w = 0.5 * (Rate(t) + Rate(next));
        q = q * ExpSO3(w * (next - t));
      }
      t = next;
      if (it != times_.end()) ++it;
    }
    return q.normalized();
  }

 private:
  Eigen::Vector3d Rate(double t) const {
    if (t <= times_.front()) return rates_.front();
    if (t >= times_.back()) return rates_.back();
    const size_t i = static_cast<size_t>(std::upper_bound(times_.begin(), times_.end(), t) - times_.begin());
    const double a = (t - times_[i - 1]) / (times_[i] - times_[i - 1]);
    return (1.0 - a) * rates_[i - 1] + a * rates_[i];
  }

  Eigen::Matrix3d rover_from_imu_;
  std::vector<double> times_;
  std::vector<Eigen::Vector3d> rates_;
};

}  // namespace

DeadReckoning::DeadReckoning(const Dataset& dataset, bool use_gyro) {
  if (!dataset.wheels || dataset.wheel_samples.size() < 2) {
    throw Error((dataset.root / "dataset.json").string(), "wheels", "wheel encoder data for dead reckoning");
  }
  Build(*dataset.wheels, dataset.wheel_samples, dataset.imu, dataset.imu_samples, use_gyro);
}

DeadReckoning::DeadReckoning(const WheelConfig& wheels, const std::vector<WheelSample>& wheel_samples,
                             const std::optional<ImuConfig>& imu, const std::vector<ImuSample>& imu_samples,
                             bool use_gyro) {
  Build(wheels, wheel_samples, imu, imu_samples, use_gyro);
}

void DeadReckoning::Build(const WheelConfig& wheels, const std::vector<WheelSample>& wheel_samples,
                          const std::optional<ImuConfig>& imu, const std::vector<ImuSample>& imu_samples,
                          bool use_gyro) {
  if (wheel_samples.size() < 2) throw Error("wheels.csv", "rows", "at least two wheel samples");
  if (!(wheels.wheel_radius_m > 0) || !(wheels.track_width_m > 0)) {
    throw Error("dataset.json", "wheels", "a positive wheel radius and track width");
  }
  uses_gyro_ = use_gyro && imu.has_value() && imu_samples.size() >= 2;
  std::optional<GyroIntegrator> gyro;
  if (uses_gyro_) gyro.emplace(*imu, imu_samples);

  Rigid3d pose;
  odom_.Add(wheel_samples.front().t, pose);
  for (size_t i = 1; i < wheel_samples.size(); ++i) {
    const WheelSample& a = wheel_samples[i - 1];
    const WheelSample& b = wheel_samples[i];
    const double ds_left = (b.left_rad - a.left_rad) * wheels.wheel_radius_m;
    const double ds_right = (b.right_rad - a.right_rad) * wheels.wheel_radius_m;
    const double ds = 0.5 * (ds_left + ds_right);
    Eigen::Quaterniond dq;
    if (uses_gyro_) {
      dq = gyro->Rotation(a.t, b.t);
    } else {
      dq = ExpSO3(Eigen::Vector3d(0, 0, (ds_right - ds_left) / wheels.track_width_m));
    }
    // Midpoint rule: travel along the body x axis at half the step's rotation.
    const Eigen::Quaterniond half = Eigen::Quaterniond::Identity().slerp(0.5, dq);
    pose = Rigid3d(pose.rotation * dq, pose.translation + pose.rotation * (half * Eigen::Vector3d(ds, 0, 0)));
    odom_.Add(b.t, pose);
  }
}

std::optional<Rigid3d> DeadReckoning::Pose(double t) const { return odom_.Interpolate(t); }

std::optional<Rigid3d> DeadReckoning::RelativeMotion(double t0, double t1) const {
  const std::optional<Rigid3d> a = Pose(t0), b = Pose(t1);
  if (!a || !b) return std::nullopt;
  return a->Inverse() * *b;
}

Trajectory DeadReckoning::Integrate(const std::vector<double>& times) const {
  Trajectory out;
  if (times.empty()) return out;
  const auto clamped = [&](double t) { return *odom_.Interpolate(std::clamp(t, start_time(), end_time())); };
  const Rigid3d world_from_odom = clamped(times.front()).Inverse();
  for (double t : times) out.Add(t, world_from_odom * clamped(t));
  return out;
}

}  // namespace traverse
