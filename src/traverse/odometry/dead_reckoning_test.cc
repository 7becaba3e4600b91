#include "traverse/odometry/dead_reckoning.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test_support.h"
#include "traverse/geometry/se3.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

constexpr double kRadius = 2.5;     // arc radius [m]
constexpr double kSpeed = 0.2;      // [m/s]
constexpr double kTrack = 0.6;      // [m]
constexpr double kWheel = 0.125;    // wheel radius [m]

// Exact wheel and gyro data of a left arc driven at constant speed; wheels
// spin 1/(1 - slip) times what the ground motion needs.
struct ArcData {
  WheelConfig wheels{50.0, kWheel, kTrack};
  std::vector<WheelSample> wheel_samples;
  ImuConfig imu;
  std::vector<ImuSample> imu_samples;
};

ArcData MakeArc(double duration, double slip, const Rigid3d& rover_from_imu) {
  ArcData d;
  d.imu.rate_hz = 200.0;
  d.imu.rover_from_imu = rover_from_imu;
  const double yaw_rate = kSpeed / kRadius;
  for (int i = 0; i <= static_cast<int>(duration * 50); ++i) {
    const double t = i / 50.0;
    const double s = kSpeed * t / (1.0 - slip);
    d.wheel_samples.push_back({t, s * (1.0 - kTrack / (2 * kRadius)) / kWheel, s * (1.0 + kTrack / (2 * kRadius)) / kWheel});
  }
  const Eigen::Vector3d w_imu = rover_from_imu.rotation.conjugate() * Eigen::Vector3d(0, 0, yaw_rate);
  for (int i = 0; i <= static_cast<int>(duration * 200); ++i) d.imu_samples.push_back({i / 200.0, Eigen::Vector3d::Zero(), w_imu});
  return d;
}

Eigen::Vector3d ArcPosition(double t) {
  const double theta = kSpeed * t / kRadius;
  return {kRadius * std::sin(theta), kRadius * (1.0 - std::cos(theta)), 0.0};
}

TEST(DeadReckoning, ReproducesAnArcFromWheelsAndGyro) {
  const Rigid3d rover_from_imu(ExpSO3(Eigen::Vector3d(0.3, -0.2, 1.0)), Eigen::Vector3d(0.1, 0, 0.3));
  const ArcData d = MakeArc(30.0, 0.0, rover_from_imu);
  for (bool use_gyro : {true, false}) {
    const DeadReckoning dr(d.wheels, d.wheel_samples, d.imu, d.imu_samples, use_gyro);
    EXPECT_EQ(dr.uses_gyro(), use_gyro);
    for (double t : {1.0, 7.3, 19.9, 30.0}) {
      const Rigid3d pose = *dr.Pose(t);
      EXPECT_LT((pose.translation - ArcPosition(t)).norm(), 1e-6) << "t " << t << " gyro " << use_gyro;
      EXPECT_NEAR(LogSO3(pose.rotation).z(), kSpeed * t / kRadius, 1e-9);
    }
  }
}

// Stop and go on level ground, straight ahead, with a biased gyro: 2 s
// stops, then 5 s of driving. The gyro reads only its bias, the
// accelerometer gravity.
TEST(DeadReckoning, StandstillsLevelTheAttitudeAndMeasureTheGyroBias) {
  const Eigen::Vector3d bias(4e-4, -3e-4, 5e-4);  // [rad/s]
  const Rigid3d rover_from_imu(ExpSO3(Eigen::Vector3d(0.1, 0.2, -0.3)), Eigen::Vector3d(0, 0, 0.5));
  WheelConfig wheels{50.0, kWheel, kTrack};
  ImuConfig imu;
  imu.rate_hz = 200.0;
  imu.rover_from_imu = rover_from_imu;
  std::vector<WheelSample> wheel_samples;
  std::vector<ImuSample> imu_samples;
  const auto driving = [](double t) { return std::fmod(t, 7.0) >= 2.0; };
  double travelled = 0.0;  // [m]
  for (int i = 0; i <= 70 * 50; ++i) {
    const double t = i / 50.0;
    if (i > 0 && driving(t - 0.01)) travelled += kSpeed / 50.0;
    wheel_samples.push_back({t, travelled / kWheel, travelled / kWheel});
  }
  const Eigen::Vector3d up_imu = rover_from_imu.rotation.conjugate() * Eigen::Vector3d(0, 0, 9.80665);
  for (int i = 0; i <= 70 * 200; ++i) imu_samples.push_back({i / 200.0, up_imu, bias});
  const DeadReckoning aided(wheels, wheel_samples, imu, imu_samples);
  // The drive starts with a stop, which measures the bias (noise-free
  // here: exactly), so nothing drifts: not the heading, which only the
  // bias estimate protects, nor roll and pitch, which every stop levels.
  for (double t : {8.0, 29.5, 63.5}) {
    const Eigen::Vector3d rot = LogSO3(aided.Pose(t)->rotation);
    EXPECT_LT(rot.norm(), 1e-9) << "t " << t;
  }
  // Without standstills (the wheels never quite still) the bias integrates
  // over all 50 s of driving and 20 s of stops.
  std::vector<WheelSample> creeping = wheel_samples;
  for (size_t i = 0; i < creeping.size(); ++i) creeping[i].left_rad += 1e-9 * static_cast<double>(i);
  const DeadReckoning unaided(wheels, creeping, imu, imu_samples);
  const Eigen::Vector3d drift = LogSO3(unaided.Pose(63.5)->rotation);
  EXPECT_NEAR(drift.norm(), bias.norm() * 63.5, 1e-3 * bias.norm() * 63.5);
}

TEST(DeadReckoning, SlipMakesTheDistanceLongByOneOverOneMinusSlip) {
  const ArcData d = MakeArc(20.0, 0.3, Rigid3d());
  const DeadReckoning dr(d.wheels, d.wheel_samples, d.imu, d.imu_samples, /*use_gyro=*/true);
  const Trajectory traj = dr.Integrate({0.0, 5.0, 10.0, 20.0});
  // The gyro turns at the true rate while the wheels report 1/0.7 of the
  // travel: the estimate follows an arc of radius R/0.7.
  const double r = kRadius / 0.7;
  const double theta = kSpeed * 20.0 / kRadius;
  const Eigen::Vector3d expected(r * std::sin(theta), r * (1.0 - std::cos(theta)), 0.0);
  EXPECT_LT((traj.back().pose.translation - expected).norm(), 1e-6);
  // The sampled path is the chords of that arc between the four times.
  double chords = 0.0;
  for (double dt : {5.0, 5.0, 10.0}) chords += 2 * r * std::sin(0.5 * kSpeed * dt / kRadius);
  EXPECT_NEAR(traj.PathLength(), chords, 1e-6);
}

TEST(DeadReckoning, RelativeMotionAndErrors) {
  const ArcData d = MakeArc(10.0, 0.0, Rigid3d());
  const DeadReckoning dr(d.wheels, d.wheel_samples, d.imu, d.imu_samples);
  const Rigid3d step = *dr.RelativeMotion(2.0, 3.0);
  const Rigid3d expected = dr.Pose(2.0)->Inverse() * *dr.Pose(3.0);
  EXPECT_LT((step.ToMatrix() - expected.ToMatrix()).norm(), 1e-12);
  EXPECT_NEAR(step.translation.norm(), 2 * kRadius * std::sin(0.5 * kSpeed / kRadius), 1e-6);
  EXPECT_FALSE(dr.RelativeMotion(2.0, 11.0).has_value());
  EXPECT_THROW(DeadReckoning(d.wheels, {d.wheel_samples[0]}, d.imu, d.imu_samples), Error);
  Dataset no_wheels;
  EXPECT_THROW(DeadReckoning{no_wheels}, Error);
}

}  // namespace
}  // namespace traverse
