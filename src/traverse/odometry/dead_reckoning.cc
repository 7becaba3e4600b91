#include "traverse/odometry/dead_reckoning.h"

#include <fmt/format.h>

#include <algorithm>
#include <limits>

#include "traverse/geometry/se3.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

// The IMU in the rover frame: angular velocity integrated over [t0, t1] by
// the trapezoid rule on linearly interpolated rates, less a bias; and the
// sums of the rates and specific forces over an interval.
class GyroIntegrator {
 public:
  GyroIntegrator(const ImuConfig& config, const std::vector<ImuSample>& samples)
      : rover_from_imu_(config.rover_from_imu.RotationMatrix()) {
    times_.reserve(samples.size());
    rates_.reserve(samples.size());
    forces_.reserve(samples.size());
    for (const ImuSample& s : samples) {
      times_.push_back(s.t);
      rates_.push_back(rover_from_imu_ * s.gyro);
      forces_.push_back(rover_from_imu_ * s.accel);
    }
  }

  // Rotation rover_t0_from_rover_t1, composed over every gyro interval inside.
  Eigen::Quaterniond Rotation(double t0, double t1, const Eigen::Vector3d& bias) const {
    Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
    double t = t0;
    auto it = std::upper_bound(times_.begin(), times_.end(), t0);
    while (t < t1) {
      const double next = (it == times_.end()) ? t1 : std::min(t1, *it);
      if (next > t) {
        const Eigen::Vector3d w = 0.5 * (Rate(t) + Rate(next)) - bias;
        q = q * ExpSO3(w * (next - t));
      }
      t = next;
      if (it != times_.end()) ++it;
    }
    return q.normalized();
  }

  // Sums of the rates and specific forces of the samples in [t0, t1], and
  // their number.
  size_t Sums(double t0, double t1, Eigen::Vector3d* rates, Eigen::Vector3d* forces) const {
    rates->setZero();
    forces->setZero();
    size_t n = 0;
    for (auto it = std::lower_bound(times_.begin(), times_.end(), t0); it != times_.end() && *it <= t1; ++it) {
      const size_t i = static_cast<size_t>(it - times_.begin());
      *rates += rates_[i];
      *forces += forces_[i];
      ++n;
    }
    return n;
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
  std::vector<Eigen::Vector3d> rates_, forces_;
};

// Standstills shorter than this do not aid the attitude [s].
constexpr double kMinStandstillS = 0.2;
// Standard gravity [m/s²]; a standstill's mean specific force farther from
// it than kGravityTolerance (a vibrating or accelerating platform) gives no
// tilt.
constexpr double kGravity = 9.80665;
constexpr double kGravityTolerance = 0.3;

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

  // Standstills (both wheels still) aid the attitude, as a rover's
  // navigation does at every stop: the attitude does not change there (zero
  // rate), the gyro reads its own bias (a running mean over the standstills
  // so far, taken off the rates from then on), and the mean specific force
  // is gravity: the attitude is rotated about the horizontal until it agrees
  // with the first standstill's, which fixes the tilt the gyro drifted by
  // and keeps the heading.
  std::vector<Rigid3d> poses{Rigid3d()};
  Eigen::Vector3d rate_sum = Eigen::Vector3d::Zero(), bias = Eigen::Vector3d::Zero();
  size_t rate_count = 0;
  std::optional<Eigen::Vector3d> up_in_odom;  // the first standstill's gravity direction
  const auto end_standstill = [&](size_t first, size_t last) {
    const double t0 = wheel_samples[first].t, t1 = wheel_samples[last].t;
    if (t1 - t0 < kMinStandstillS) return;
    Eigen::Vector3d rates, forces;
    const size_t n = gyro->Sums(t0, t1, &rates, &forces);
    if (n == 0) return;
    rate_sum += rates;
    rate_count += n;
    bias = rate_sum / static_cast<double>(rate_count);
    const Eigen::Vector3d f = forces / static_cast<double>(n);
    if (std::abs(f.norm() - kGravity) > kGravityTolerance) return;
    const Eigen::Vector3d up = poses[last].rotation * f.normalized();
    if (!up_in_odom) {
      up_in_odom = up;
      return;
    }
    const Eigen::Quaterniond level = Eigen::Quaterniond::FromTwoVectors(up, *up_in_odom);
    for (size_t k = first; k <= last; ++k) poses[k] = Rigid3d(level * poses[k].rotation, poses[k].translation);
  };
  constexpr size_t kMoving = std::numeric_limits<size_t>::max();
  size_t standstill = kMoving;  // first sample of the current standstill
  for (size_t i = 1; i < wheel_samples.size(); ++i) {
    const WheelSample& a = wheel_samples[i - 1];
    const WheelSample& b = wheel_samples[i];
    const double ds_left = (b.left_rad - a.left_rad) * wheels.wheel_radius_m;
    const double ds_right = (b.right_rad - a.right_rad) * wheels.wheel_radius_m;
    const double ds = 0.5 * (ds_left + ds_right);
    const bool still = uses_gyro_ && ds_left == 0.0 && ds_right == 0.0;
    if (still && standstill == kMoving) standstill = i - 1;
    if (!still && standstill != kMoving) {
      end_standstill(standstill, i - 1);
      standstill = kMoving;
    }
    const Rigid3d pose = poses.back();
    Eigen::Quaterniond dq = Eigen::Quaterniond::Identity();
    if (still) {
      // Zero rate.
    } else if (uses_gyro_) {
      dq = gyro->Rotation(a.t, b.t, bias);
    } else {
      dq = ExpSO3(Eigen::Vector3d(0, 0, (ds_right - ds_left) / wheels.track_width_m));
    }
    // Midpoint rule: travel along the body x axis at half the step's rotation.
    const Eigen::Quaterniond half = Eigen::Quaterniond::Identity().slerp(0.5, dq);
    poses.emplace_back(pose.rotation * dq, pose.translation + pose.rotation * (half * Eigen::Vector3d(ds, 0, 0)));
  }
  if (standstill != kMoving) end_standstill(standstill, wheel_samples.size() - 1);
  for (size_t i = 0; i < wheel_samples.size(); ++i) odom_.Add(wheel_samples[i].t, poses[i]);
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
