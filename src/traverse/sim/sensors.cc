#include "traverse/sim/sensors.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "traverse/util/error.h"
#include "traverse/util/random.h"
#include "traverse/util/thread_pool.h"

namespace traverse::sim {
namespace {

void CheckNonNegative(const char* owner, const char* field, double v, const char* unit) {
  if (!(std::isfinite(v) && v >= 0.0)) throw Error(owner, field, fmt::format("a finite value >= 0 {}, got {}", unit, v));
}

void CheckInterval(const char* owner, const char* field, double v, double lo, double hi, const char* unit) {
  if (!(std::isfinite(v) && v > lo && v <= hi)) {
    throw Error(owner, field, fmt::format("a value in ({}, {}] {}, got {}", lo, hi, unit, v));
  }
}

// Independent noise streams of one simulation (StreamSeed, util/random.h).
enum Stream : uint64_t {
  kGyroWhite = 1,
  kAccelWhite,
  kGyroWalk,
  kAccelWalk,
  kGyroTurnOn,
  kAccelTurnOn,
  kLeftWheel,
  kRightWheel,
};

Eigen::Vector3d Draw3(Rng& n) {
  const double x = n.Normal(), y = n.Normal(), z = n.Normal();
  return {x, y, z};
}

}  // namespace

ImuOptions ImuOptions::NoiseFree() const {
  ImuOptions o = *this;
  o.accel_noise_density = o.gyro_noise_density = 0.0;
  o.accel_bias_walk = o.gyro_bias_walk = 0.0;
  o.accel_bias_std = o.gyro_bias_std = 0.0;
  o.accel_bias.setZero();
  o.gyro_bias.setZero();
  return o;
}

ImuConfig ImuOptions::Config() const {
  ImuConfig c;
  c.rate_hz = rate_hz;
  c.rover_from_imu = rover_from_imu;
  c.accel_noise_density = accel_noise_density;
  c.gyro_noise_density = gyro_noise_density;
  c.accel_bias_walk = accel_bias_walk;
  c.gyro_bias_walk = gyro_bias_walk;
  return c;
}

void ImuOptions::Check() const {
  if (!(std::isfinite(rate_hz) && rate_hz >= 1.0 && rate_hz <= 2000.0)) {
    throw Error("ImuOptions", "rate_hz", fmt::format("a rate in [1, 2000] Hz, got {}", rate_hz));
  }
  if (!rover_from_imu.translation.allFinite() || !rover_from_imu.rotation.coeffs().allFinite() ||
      std::abs(rover_from_imu.rotation.norm() - 1.0) > 1e-9) {
    throw Error("ImuOptions", "rover_from_imu", "a finite translation and a unit quaternion");
  }
  CheckInterval("ImuOptions", "gravity_mps2", gravity_mps2, 0.0, 30.0, "m/s²");
  CheckNonNegative("ImuOptions", "accel_noise_density", accel_noise_density, "m/s²/√Hz");
  CheckNonNegative("ImuOptions", "gyro_noise_density", gyro_noise_density, "rad/s/√Hz");
  CheckNonNegative("ImuOptions", "accel_bias_walk", accel_bias_walk, "m/s³/√Hz");
  CheckNonNegative("ImuOptions", "gyro_bias_walk", gyro_bias_walk, "rad/s²/√Hz");
  CheckNonNegative("ImuOptions", "accel_bias_std", accel_bias_std, "m/s²");
  CheckNonNegative("ImuOptions", "gyro_bias_std", gyro_bias_std, "rad/s");
  if (!accel_bias.allFinite()) throw Error("ImuOptions", "accel_bias", "three finite numbers [m/s²]");
  if (!gyro_bias.allFinite()) throw Error("ImuOptions", "gyro_bias", "three finite numbers [rad/s]");
}

ImuSample IdealImuSample(const RoverState& state, const Rigid3d& rover_from_imu, double gravity_mps2) {
  const Eigen::Matrix3d site_from_rover = state.site_from_rover.RotationMatrix();
  const Eigen::Matrix3d rover_from_imu_r = rover_from_imu.RotationMatrix();
  const Eigen::Vector3d& r = rover_from_imu.translation;
  const Eigen::Vector3d& w = state.angular_velocity_in_rover;
  const Eigen::Vector3d& dw = state.angular_acceleration_in_rover;
  const Eigen::Vector3d a_imu_in_site =
      state.acceleration_in_site + site_from_rover * (dw.cross(r) + w.cross(w.cross(r)));
  const Eigen::Vector3d f_in_site = a_imu_in_site + Eigen::Vector3d(0.0, 0.0, gravity_mps2);  // a − g_site
  ImuSample s;
  s.t = state.t;
  s.accel = rover_from_imu_r.transpose() * (site_from_rover.transpose() * f_in_site);
  s.gyro = rover_from_imu_r.transpose() * w;
  return s;
}

ImuSimulation SimulateImu(const Motion& motion, const ImuOptions& options) {
  options.Check();
  ImuSimulation out;
  out.config = options.Config();
  const double dt = 1.0 / options.rate_hz;
  const double sqrt_rate = std::sqrt(options.rate_hz), sqrt_dt = std::sqrt(dt);
  Rng gyro_white(StreamSeed(options.seed, kGyroWhite));
  Rng accel_white(StreamSeed(options.seed, kAccelWhite));
  Rng gyro_walk(StreamSeed(options.seed, kGyroWalk));
  Rng accel_walk(StreamSeed(options.seed, kAccelWalk));
  Rng gyro_turn_on(StreamSeed(options.seed, kGyroTurnOn));
  Rng accel_turn_on(StreamSeed(options.seed, kAccelTurnOn));
  Eigen::Vector3d bg = options.gyro_bias + options.gyro_bias_std * Draw3(gyro_turn_on);
  Eigen::Vector3d ba = options.accel_bias + options.accel_bias_std * Draw3(accel_turn_on);

  const std::vector<double> times = motion.TimesAtRate(options.rate_hz);
  std::vector<ImuSample> ideal(times.size());
  ParallelFor(0, static_cast<int64_t>(times.size()), options.num_threads, [&](int64_t k) {
    ideal[k] = IdealImuSample(motion.State(times[k]), options.rover_from_imu, options.gravity_mps2);
  });
  out.samples.reserve(times.size());
  out.gyro_bias.reserve(times.size());
  out.accel_bias.reserve(times.size());
  for (size_t k = 0; k < times.size(); ++k) {
    if (k > 0) {
      // Draw every stream even when its density is 0, so each stream's
      // sequence depends only on the seed.
      bg += options.gyro_bias_walk * sqrt_dt * Draw3(gyro_walk);
      ba += options.accel_bias_walk * sqrt_dt * Draw3(accel_walk);
    }
    ImuSample s = ideal[k];
    s.gyro += bg + options.gyro_noise_density * sqrt_rate * Draw3(gyro_white);
    s.accel += ba + options.accel_noise_density * sqrt_rate * Draw3(accel_white);
    out.samples.push_back(s);
    out.gyro_bias.push_back(bg);
    out.accel_bias.push_back(ba);
  }
  return out;
}

WheelConfig WheelOptions::Config() const {
  WheelConfig c;
  c.rate_hz = rate_hz;
  c.wheel_radius_m = wheel_radius_m;
  c.track_width_m = track_width_m;
  return c;
}

void WheelOptions::Check() const {
  CheckInterval("WheelOptions", "rate_hz", rate_hz, 0.0, 1000.0, "Hz");
  CheckInterval("WheelOptions", "wheel_radius_m", wheel_radius_m, 0.0, 5.0, "m");
  CheckInterval("WheelOptions", "track_width_m", track_width_m, 0.0, 20.0, "m");
  if (ticks_per_revolution < 0) {
    throw Error("WheelOptions", "ticks_per_revolution", fmt::format(">= 0 (0: no quantisation), got {}", ticks_per_revolution));
  }
  CheckNonNegative("WheelOptions", "angle_noise_rad", angle_noise_rad, "rad");
  CheckNonNegative("WheelOptions", "angle_walk_rad_per_sqrt_rad", angle_walk_rad_per_sqrt_rad, "rad/√rad");
}

WheelSimulation SimulateWheels(const Motion& motion, const WheelOptions& options) {
  options.Check();
  WheelSimulation out;
  out.config = options.Config();
  Rng left_noise(StreamSeed(options.seed, kLeftWheel));
  Rng right_noise(StreamSeed(options.seed, kRightWheel));
  const double half_track = 0.5 * options.track_width_m;
  const double tick = options.ticks_per_revolution > 0 ? 2.0 * std::numbers::pi / options.ticks_per_revolution : 0.0;
  auto read = [&](double angle) { return tick > 0.0 ? std::round(angle / tick) * tick : angle; };

  const std::vector<double> times = motion.TimesAtRate(options.rate_hz);
  std::vector<WheelTravel> travel(times.size());
  out.slip.resize(times.size());
  ParallelFor(0, static_cast<int64_t>(times.size()), options.num_threads, [&](int64_t k) {
    if (k > 0) travel[k] = motion.WheelTravelBetween(times[k - 1], times[k], /*with_slip=*/true);
    out.slip[k] = motion.Slip(times[k]);
  });
  out.samples.reserve(times.size());
  double left = 0.0, right = 0.0;  // true wheel angles (with the random walk)
  for (size_t k = 0; k < times.size(); ++k) {
    if (k > 0) {
      const WheelTravel& w = travel[k];
      const double dl = (w.forward_m - half_track * w.yaw_rad) / options.wheel_radius_m;
      const double dr = (w.forward_m + half_track * w.yaw_rad) / options.wheel_radius_m;
      const double q = options.angle_walk_rad_per_sqrt_rad;
      const double nl = left_noise.Normal(), nr = right_noise.Normal();
      left += dl + q * std::sqrt(std::abs(dl)) * nl;
      right += dr + q * std::sqrt(std::abs(dr)) * nr;
    }
    WheelSample s;
    s.t = times[k];
    const double el = left_noise.Normal(), er = right_noise.Normal();
    s.left_rad = read(left + options.angle_noise_rad * el);
    s.right_rad = read(right + options.angle_noise_rad * er);
    out.samples.push_back(s);
  }
  return out;
}

}  // namespace traverse::sim
