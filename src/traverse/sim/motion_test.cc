// Tests of rover motion (motion.h) and the IMU / wheel simulation
// (sensors.h) against answers known in closed form, plus the two integration
// checks: strapdown integration of the noise-free IMU reproduces the ground
// truth, and wheel + gyro dead reckoning reproduces the 2-D path.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <vector>

#include "test_support.h"
#include "traverse/geometry/se3.h"
#include "traverse/sim/motion.h"
#include "traverse/sim/sensors.h"

namespace traverse::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

const Bounds2d kBigBounds{-500.0, 500.0, -500.0, 500.0};

// Rolling hills in closed form: two crossed sinusoids, an oblique one and a
// regional tilt. Slopes up to ~25°, wavelengths 4.5–9 m, C∞.
class SinusoidalHills : public Surface {
 public:
  Bounds2d bounds() const override { return kBigBounds; }
  double Height(double x, double y) const override { return SmoothHeight(x, y); }
  double SmoothHeight(double x, double y) const override {
    return a1_ * std::sin(k1_ * x + 0.3) * std::cos(k2_ * y) + a2_ * std::sin(k3_ * (0.6 * x - 0.8 * y) + 1.1) +
           tilt_ * x;
  }
  Eigen::Vector2d SmoothGradient(double x, double y) const override {
    const double c3 = a2_ * k3_ * std::cos(k3_ * (0.6 * x - 0.8 * y) + 1.1);
    return {a1_ * k1_ * std::cos(k1_ * x + 0.3) * std::cos(k2_ * y) + 0.6 * c3 + tilt_,
            -a1_ * k2_ * std::sin(k1_ * x + 0.3) * std::sin(k2_ * y) - 0.8 * c3};
  }
  double Albedo(double, double) const override { return 0.3; }

 private:
  double a1_ = 0.4, a2_ = 0.15, tilt_ = 0.05;
  double k1_ = 2 * std::numbers::pi / 9.0, k2_ = 2 * std::numbers::pi / 7.0, k3_ = 2 * std::numbers::pi / 4.5;
};

PlaneSurface Flat(double z0 = 0.0) { return PlaneSurface(kBigBounds, z0); }

double Pitch(const Rigid3d& site_from_rover) {  // elevation of body x [rad]
  return std::asin(std::clamp(site_from_rover.RotationMatrix()(2, 0), -1.0, 1.0));
}
double Roll(const Rigid3d& site_from_rover) {  // elevation of body y [rad]
  return std::asin(std::clamp(site_from_rover.RotationMatrix()(2, 1), -1.0, 1.0));
}

// A mixed "mock-rover" path: straights, curvature-continuous arcs and a
// waypoint leg, driven continuously.
Path MixedPath(const Eigen::Vector2d& start, double heading) {
  Path path(start, heading);
  path.Straight(2.0).ArcWithTransitions(2.5, 80 * kDeg, 0.6).Straight(1.5);
  const Pose2d e = path.end();
  const Eigen::Vector2d f(std::cos(e.heading), std::sin(e.heading)), l(-f.y(), f.x());
  path.Waypoints({e.position + 3.0 * f, e.position + 5.0 * f + 2.5 * l, e.position + 4.0 * f + 6.0 * l},
                 {.min_turn_radius_m = 2.0, .transition_length_m = 0.5});
  path.ArcWithTransitions(3.0, -100 * kDeg, 0.8).Straight(2.0);
  return path;
}

// ----------------------------------------------------------- integrators

// Strapdown INS in the site frame: state of the IMU origin and frame.
struct NavState {
  Eigen::Vector4d q;  // site_from_imu as (w, x, y, z), renormalised after each step
  Eigen::Vector3d v, p;
};

Eigen::Quaterniond ToQuat(const Eigen::Vector4d& q) { return Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized(); }

NavState Rate(const NavState& s, const Eigen::Vector3d& gyro, const Eigen::Vector3d& accel, double g) {
  const Eigen::Quaterniond q(s.q[0], s.q[1], s.q[2], s.q[3]);
  const Eigen::Quaterniond w(0.0, gyro.x(), gyro.y(), gyro.z());
  const Eigen::Quaterniond dq = q * w;  // q̇ = ½ q ⊗ (0, ω)
  NavState d;
  d.q = 0.5 * Eigen::Vector4d(dq.w(), dq.x(), dq.y(), dq.z());
  d.v = ToQuat(s.q) * accel + Eigen::Vector3d(0.0, 0.0, -g);  // v̇ = R f + g_site
  d.p = s.v;
  return d;
}

NavState Add(const NavState& s, const NavState& d, double h) { return {s.q + h * d.q, s.v + h * d.v, s.p + h * d.p}; }

// Classical RK4 over two IMU intervals (H = 2 dt), the middle sample giving
// the half-step rates: 4th order without interpolating the measurements.
// Integrates samples[first .. last] (last − first even).
NavState IntegrateStrapdown(NavState s, const std::vector<ImuSample>& samples, size_t first, size_t last, double g,
                            const std::function<void(size_t, const NavState&)>& visit = nullptr) {
  for (size_t k = first; k + 2 <= last; k += 2) {
    const ImuSample &a = samples[k], &m = samples[k + 1], &b = samples[k + 2];
    const double h = b.t - a.t;
    const NavState k1 = Rate(s, a.gyro, a.accel, g);
    const NavState k2 = Rate(Add(s, k1, 0.5 * h), m.gyro, m.accel, g);
    const NavState k3 = Rate(Add(s, k2, 0.5 * h), m.gyro, m.accel, g);
    const NavState k4 = Rate(Add(s, k3, h), b.gyro, b.accel, g);
    s.q += h / 6.0 * (k1.q + 2.0 * k2.q + 2.0 * k3.q + k4.q);
    s.v += h / 6.0 * (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v);
    s.p += h / 6.0 * (k1.p + 2.0 * k2.p + 2.0 * k3.p + k4.p);
    s.q.normalize();
    if (visit) visit(k + 2, s);
  }
  return s;
}

// Ground-truth IMU state from the motion.
NavState ImuTruth(const Motion& motion, const Rigid3d& rover_from_imu, double t) {
  const RoverState st = motion.State(t);
  const Rigid3d site_from_imu = st.site_from_rover * rover_from_imu;
  const Eigen::Vector3d r_in_site = st.site_from_rover.rotation * rover_from_imu.translation;
  const Eigen::Vector3d omega_in_site = st.site_from_rover.rotation * st.angular_velocity_in_rover;
  NavState s;
  s.q = Eigen::Vector4d(site_from_imu.rotation.w(), site_from_imu.rotation.x(), site_from_imu.rotation.y(),
                        site_from_imu.rotation.z());
  s.v = st.velocity_in_site + omega_in_site.cross(r_in_site);
  s.p = site_from_imu.translation;
  return s;
}

// Planar dead reckoning from wheel encoders and the gyro (rover z rate) on
// flat ground. The IMU rate must be 4× the wheel rate on the same time grid.
// Heading at every IMU sample by the 4th-order rule
//   ψ_{i+1} = ψ_i + h/24 (−ω_{i−1} + 13 ω_i + 13 ω_{i+1} − ω_{i+2})
// (trapezoid at the two ends, where the rover is at rest); each wheel
// interval advances by its wheel distance Δd = r (Δθ_L + Δθ_R) / 2 along the
// mean direction of travel, Δp = Δd · mean(cos ψ, sin ψ), the mean by
// composite Simpson over its four gyro intervals (speed taken as constant
// within one wheel interval).
std::vector<Eigen::Vector2d> DeadReckon(const Eigen::Vector2d& p0, double heading0, const WheelSimulation& wheels,
                                        const ImuSimulation& imu) {
  const Eigen::Matrix3d rover_from_imu = imu.config.rover_from_imu.RotationMatrix();
  const size_t n = imu.samples.size();
  std::vector<double> w(n), heading(n);
  for (size_t i = 0; i < n; ++i) w[i] = (rover_from_imu * imu.samples[i].gyro).z();
  heading[0] = heading0;
  for (size_t i = 0; i + 1 < n; ++i) {
    const double h = imu.samples[i + 1].t - imu.samples[i].t;
    heading[i + 1] = heading[i] + (i >= 1 && i + 2 < n
                                       ? h / 24.0 * (-w[i - 1] + 13.0 * w[i] + 13.0 * w[i + 1] - w[i + 2])
                                       : 0.5 * h * (w[i] + w[i + 1]));
  }
  auto dir = [&](size_t i) { return Eigen::Vector2d(std::cos(heading[i]), std::sin(heading[i])); };
  const double r = wheels.config.wheel_radius_m;
  std::vector<Eigen::Vector2d> out{p0};
  Eigen::Vector2d p = p0;
  for (size_t j = 0; j + 1 < wheels.samples.size(); ++j) {
    const size_t i = 4 * j;
    EXPECT_NEAR(imu.samples[i].t, wheels.samples[j].t, 1e-12);
    const double dd = 0.5 * r *
                      ((wheels.samples[j + 1].left_rad - wheels.samples[j].left_rad) +
                       (wheels.samples[j + 1].right_rad - wheels.samples[j].right_rad));
    const Eigen::Vector2d mean = (dir(i) + 4.0 * dir(i + 1) + 2.0 * dir(i + 2) + 4.0 * dir(i + 3) + dir(i + 4)) / 12.0;
    p += dd * mean;
    out.push_back(p);
  }
  return out;
}

MotionOptions Options(double speed, double accel) {
  MotionOptions o;
  o.speed.cruise_speed_mps = speed;
  o.speed.max_accel_mps2 = accel;
  return o;
}

// ================================================================ Path

TEST(PathTest, StraightAndArcClosedForm) {
  Path p({1.0, 2.0}, 30 * kDeg);
  p.Straight(4.0).Arc(2.0, std::numbers::pi / 2);
  EXPECT_DOUBLE_EQ(p.Length(), 4.0 + std::numbers::pi);
  const Eigen::Vector2d corner =
      Eigen::Vector2d(1.0, 2.0) + 4.0 * Eigen::Vector2d(std::cos(std::numbers::pi / 6), std::sin(std::numbers::pi / 6));
  EXPECT_LT((p.At(4.0).position - corner).norm(), 1e-14);
  const Eigen::Vector2d center =
      corner + 2.0 * Eigen::Vector2d(-std::sin(std::numbers::pi / 6), std::cos(std::numbers::pi / 6));
  for (double s = 4.0; s <= p.Length(); s += 0.1) {
    const Pose2d q = p.At(s);
    EXPECT_NEAR((q.position - center).norm(), 2.0, 1e-14);
    EXPECT_NEAR(q.heading, std::numbers::pi / 6 + (s - 4.0) / 2.0, 1e-14);
  }
}

TEST(PathTest, TransitionsAreCurvatureContinuousAndTurnExactly) {
  Path p({0.0, 0.0}, 0.0);
  p.Straight(1.0).ArcWithTransitions(1.5, 70 * kDeg, 0.7).Straight(1.0);
  EXPECT_NEAR(p.end().heading, 70 * kDeg, 1e-14);
  // Curvature and its first two derivatives are continuous at every junction.
  for (size_t i = 1; i < p.pieces().size(); ++i) {
    const PathPiece& a = p.pieces()[i - 1];
    const PathPiece& b = p.pieces()[i];
    EXPECT_NEAR(a.Curvature(a.length()), b.Curvature(0.0), 1e-14);
    EXPECT_NEAR(a.CurvatureDerivative(a.length()), b.CurvatureDerivative(0.0), 1e-14);
    // d²κ/ds² on both sides of the junction: 0. (The one-sided second
    // difference of the quintic is 60 Δκ h / L³ ≈ 1e-3 here; a cubic
    // transition would give 6 Δκ / L² ≈ 8.)
    const double h = 1e-5;
    EXPECT_NEAR((a.Curvature(a.length()) - 2 * a.Curvature(a.length() - h) + a.Curvature(a.length() - 2 * h)) / (h * h),
                0.0, 5e-3);
    EXPECT_NEAR((b.Curvature(0.0) - 2 * b.Curvature(h) + b.Curvature(2 * h)) / (h * h), 0.0, 5e-3);
    EXPECT_LT((a.end().position - b.start().position).norm(), 1e-15);
  }
  // Heading is the integral of curvature: finite differences of the position
  // follow the heading, on the transition too.
  for (double s = 1.05; s < 3.0; s += 0.05) {
    const Eigen::Vector2d d = (p.At(s + 1e-5).position - p.At(s - 1e-5).position) / 2e-5;
    EXPECT_NEAR(std::atan2(d.y(), d.x()), p.At(s).heading, 1e-9) << s;
    EXPECT_NEAR(d.norm(), 1.0, 1e-9);
  }
}

TEST(PathTest, WaypointFilletsArePureArcsTangentToTheLegs) {
  // Without transitions each corner is an arc of radius R whose centre lies
  // R / cos(Δ/2) from the corner along the bisector.
  const std::vector<Eigen::Vector2d> pts{{0, 0}, {10, 0}, {10, 8}, {3, 12}};
  const double radius = 2.0;
  const Path p = WaypointPath(pts, {.min_turn_radius_m = radius, .transition_length_m = 0.0});
  EXPECT_LT((p.end().position - pts.back()).norm(), 1e-12);
  EXPECT_NEAR(p.end().heading, std::atan2(4.0, -7.0), 1e-12);
  // The first corner (90° left at (10, 0)): centre (8, 2).
  int on_arc = 0;
  for (const PathPiece& piece : p.pieces()) {
    ASSERT_FALSE(piece.is_turn());
    if (piece.curvature_start() != 0.0 && on_arc++ == 0) {
      EXPECT_NEAR(piece.curvature_start(), 1.0 / radius, 1e-15);
      for (double s = 0; s <= piece.length(); s += 0.1) {
        EXPECT_NEAR((piece.At(s).position - Eigen::Vector2d(8, 2)).norm(), radius, 1e-12);
      }
    }
  }
  EXPECT_EQ(on_arc, 2);
  // Heading continuous along the whole path.
  double prev = p.At(0.0).heading;
  for (double s = 0.01; s <= p.Length(); s += 0.01) {
    EXPECT_LT(std::abs(p.At(s).heading - prev), 0.01 / radius + 1e-12);
    prev = p.At(s).heading;
  }
}

TEST(PathTest, WaypointFilletsWithTransitionsStayOnTheLegs) {
  const std::vector<Eigen::Vector2d> pts{{0, 0}, {6, 0}, {6, 6}, {0, 9}};
  const Path p = WaypointPath(pts, {.min_turn_radius_m = 1.5, .transition_length_m = 0.6});
  EXPECT_LT((p.end().position - pts.back()).norm(), 1e-12);
  // Every straight lies on its polyline leg (distance to the leg's line < 1e-12).
  for (const PathPiece& piece : p.pieces()) {
    if (piece.curvature_start() != 0.0 || piece.curvature_end() != 0.0) continue;
    for (const Eigen::Vector2d& q : {piece.start().position, piece.end().position}) {
      double best = 1e9;
      for (size_t i = 0; i + 1 < pts.size(); ++i) {
        const Eigen::Vector2d d = (pts[i + 1] - pts[i]).normalized();
        const Eigen::Vector2d e = q - pts[i];
        best = std::min(best, std::abs(d.x() * e.y() - d.y() * e.x()));
      }
      EXPECT_LT(best, 1e-12);
    }
  }
}

TEST(PathTest, SharpCornerBecomesAPointTurnAtTheWaypoint) {
  // A 170° reversal cannot be filleted within the legs: stop and turn.
  const std::vector<Eigen::Vector2d> pts{{0, 0}, {3, 0}, {0, 0.5}};
  const Path p = WaypointPath(pts, {.min_turn_radius_m = 2.0, .transition_length_m = 0.0});
  ASSERT_EQ(p.pieces().size(), 3u);
  EXPECT_TRUE(p.pieces()[1].is_turn());
  EXPECT_LT((p.pieces()[1].start().position - pts[1]).norm(), 1e-14);
  EXPECT_NEAR(p.pieces()[1].heading_change(), std::atan2(0.5, -3.0), 1e-14);
  EXPECT_LT((p.end().position - pts[2]).norm(), 1e-12);
}

TEST(PathTest, AppendConcatenatesRelativePieces) {
  Path a({0, 0}, 0.0);
  a.Straight(2.0).Arc(1.0, std::numbers::pi / 2);
  Path b({100, 100}, 1.0);  // its start pose is ignored
  b.TurnInPlace(-std::numbers::pi / 2).Straight(1.0);
  a.Append(b);
  EXPECT_NEAR(a.end().heading, 0.0, 1e-15);
  EXPECT_LT((a.end().position - Eigen::Vector2d(4.0, 1.0)).norm(), 1e-14);
  EXPECT_DOUBLE_EQ(a.Length(), 3.0 + std::numbers::pi / 2);
}

TEST(PathTest, TargetApproachStepsAndTurnsAreBounded) {
  const Eigen::Vector2d target(6.0, 4.0);
  TargetApproachOptions o;
  o.heading_noise_rad = 5 * kDeg;
  o.seed = 7;
  const Path p = TargetApproachPath({{0.0, 0.0}, -60 * kDeg}, target, o);
  int steps = 0;
  for (const PathPiece& piece : p.pieces()) {
    if (piece.is_turn()) {
      EXPECT_LE(std::abs(piece.heading_change()), o.max_heading_change_rad + 1e-15);
    } else {
      ++steps;
      EXPECT_LE(piece.length(), o.step_length_m + 1e-15);
      EXPECT_EQ(piece.curvature_start(), 0.0);
    }
  }
  EXPECT_GT(steps, 25);
  const double final_distance = (p.end().position - target).norm();
  EXPECT_GE(final_distance, o.standoff_m - 1e-9);
  EXPECT_LT(final_distance, o.standoff_m + 0.02);
  // Seeded: same seed, same path; another seed, another path.
  const Path same = TargetApproachPath({{0.0, 0.0}, -60 * kDeg}, target, o);
  EXPECT_EQ(same.end().position, p.end().position);
  o.seed = 8;
  EXPECT_NE(TargetApproachPath({{0.0, 0.0}, -60 * kDeg}, target, o).end().position, p.end().position);

  // Arc mode: each step is one arc of the step length; without noise and
  // straight ahead, it ends exactly at the standoff.
  TargetApproachOptions arcs;
  arcs.turn_in_place = false;
  const Path q = TargetApproachPath({{0.0, 0.0}, 0.0}, {5.0, 0.0}, arcs);
  EXPECT_NEAR((q.end().position - Eigen::Vector2d(5.0, 0.0)).norm(), arcs.standoff_m, 1e-12);
  EXPECT_NEAR(q.Length(), 4.0, 1e-12);
}

TEST(PathTest, InvalidArgumentsNameTheField) {
  Path p;
  EXPECT_NE(testing::ErrorMessage([&] { p.Arc(0.0, 1.0); }).find("Arc radius_m"), std::string::npos);
  EXPECT_NE(testing::ErrorMessage([&] { p.Straight(-1.0); }).find("Straight length_m"), std::string::npos);
  EXPECT_NE(testing::ErrorMessage([] { WaypointPath({{0, 0}}); }).find("points"), std::string::npos);
  TargetApproachOptions t;
  t.step_length_m = 0.0;
  EXPECT_NE(testing::ErrorMessage([&] { t.Check(); }).find("step_length_m"), std::string::npos);
}

// ============================================================== Motion

TEST(MotionTest, StraightLineClosedForm) {
  const PlaneSurface ground = Flat(1.5);
  const Eigen::Vector2d start(2.0, 3.0);
  const double heading = 30 * kDeg, length = 10.0, v = 0.1, a = 0.05;
  MotionOptions o = Options(v, a);
  o.body_height_m = 0.4;
  o.start_time_s = 100.0;
  o.speed.start_dwell_s = 2.0;
  o.speed.end_dwell_s = 3.0;
  const Motion m(ground, StraightTransect(start, heading, length), o);
  const double ta = 1.875 * v / a;  // ramp time
  EXPECT_NEAR(m.Duration(), 2.0 + length / v + ta + 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.TotalDistance(), length);
  const double t0 = 102.0;  // motion starts after the dwell
  const Eigen::Vector2d dir(std::cos(heading), std::sin(heading));
  // Cruise: distance and velocity exactly as commanded.
  for (double t = t0 + ta; t <= t0 + length / v; t += 1.7) {
    const double d = 0.5 * v * ta + v * (t - t0 - ta);
    const RoverState s = m.State(t);
    EXPECT_NEAR(s.distance, d, 1e-12);
    EXPECT_LT((s.site_from_rover.translation - Eigen::Vector3d(start.x() + d * dir.x(), start.y() + d * dir.y(), 1.9)).norm(),
              1e-12);
    EXPECT_LT((s.velocity_in_site - v * Eigen::Vector3d(dir.x(), dir.y(), 0.0)).norm(), 1e-14);
    EXPECT_LT(s.acceleration_in_site.norm(), 1e-14);
    EXPECT_LT(s.angular_velocity_in_rover.norm(), 1e-12);
    EXPECT_NEAR(s.heading, heading, 1e-15);
    EXPECT_NEAR(m.TimeAtDistance(d), t, 1e-9);
  }
  // Peak acceleration a at the middle of the ramps; rest at the ends.
  EXPECT_NEAR(m.Acceleration(t0 + 0.5 * ta).norm(), a, 1e-13);
  EXPECT_NEAR(m.Acceleration(t0 + length / v + 0.5 * ta).dot(Eigen::Vector3d(dir.x(), dir.y(), 0)), -a, 1e-13);
  EXPECT_EQ(m.Velocity(101.0).norm(), 0.0);
  EXPECT_LT(m.Velocity(t0 + length / v + ta).norm(), 1e-15);
  EXPECT_NEAR(m.DistanceTravelled(m.EndTime()), length, 1e-12);
  EXPECT_LT((m.SiteFromRover(1e9).translation - Eigen::Vector3d(start.x() + 10 * dir.x(), start.y() + 10 * dir.y(), 1.9))
                .norm(),
            1e-12);
}

TEST(MotionTest, ShortMoveNeverReachesCruise) {
  const PlaneSurface ground = Flat();
  const double length = 0.2, v = 0.1, a = 0.05;  // v T_a = 0.375 m > 0.2 m
  const Motion m(ground, StraightTransect({0, 0}, 0.0, length), Options(v, a));
  const double vp = std::sqrt(length * a / 1.875);
  EXPECT_NEAR(m.Duration(), 2.0 * 1.875 * vp / a, 1e-12);
  EXPECT_NEAR(m.Velocity(0.5 * m.Duration()).norm(), vp, 1e-14);
  EXPECT_NEAR(m.DistanceTravelled(m.EndTime()), length, 1e-15);
}

TEST(MotionTest, ArcPositionOnCircleAndHeadingExact) {
  const PlaneSurface ground = Flat();
  for (const double turn : {120 * kDeg, -75 * kDeg}) {
    const double radius = 3.0, v = 0.2, h0 = 10 * kDeg;
    const Eigen::Vector2d start(1.0, 1.0);
    const Motion m(ground, CircularArc(start, h0, radius, turn), Options(v, 0.1));
    const double sign = turn > 0 ? 1.0 : -1.0;
    const Eigen::Vector2d center = start + sign * radius * Eigen::Vector2d(-std::sin(h0), std::cos(h0));
    EXPECT_NEAR(m.TotalDistance(), radius * std::abs(turn), 1e-12);
    const double ta = 1.875 * v / 0.1;
    for (double t = 0.0; t <= m.EndTime(); t += 0.37) {
      const RoverState s = m.State(t);
      const Eigen::Vector2d p = s.site_from_rover.translation.head<2>();
      EXPECT_NEAR((p - center).norm(), radius, 1e-12);
      EXPECT_NEAR(s.heading, h0 + sign * s.distance / radius, 1e-12);
      const Eigen::Vector3d x = s.site_from_rover.RotationMatrix().col(0);
      EXPECT_NEAR(std::atan2(x.y(), x.x()), std::remainder(s.heading, 2 * std::numbers::pi), 1e-12);
      const double speed = s.velocity_in_site.norm();
      EXPECT_NEAR(s.angular_velocity_in_rover.z(), sign * speed / radius, 1e-11);
      EXPECT_NEAR(s.angular_velocity_in_rover.head<2>().norm(), 0.0, 1e-12);
      if (t > ta && t < m.EndTime() - ta) {  // cruise: centripetal acceleration v²/R towards the centre
        const Eigen::Vector2d inward = (center - p).normalized();
        EXPECT_NEAR(speed, v, 1e-14);
        EXPECT_LT((s.acceleration_in_site.head<2>() - v * v / radius * inward).norm(), 1e-13);
      }
    }
  }
}

TEST(MotionTest, SlopePitchEqualsSlopeAngleAndZFollowsPlane) {
  const double alpha = 12 * kDeg, z0 = -3.0, b = 0.5;
  const PlaneSurface plane(kBigBounds, z0, std::tan(alpha), 0.0);  // rising towards east
  MotionOptions o = Options(0.1, 0.05);
  o.body_height_m = b;
  o.slip.uphill_slip_per_rad = 0.6;
  // heading, expected pitch, expected roll (elevation of body y = left side)
  struct Case {
    double heading, pitch, roll;
  };
  for (const Case& c :
       {Case{0.0, alpha, 0.0}, Case{std::numbers::pi, -alpha, 0.0}, Case{std::numbers::pi / 2, 0.0, -alpha}}) {
    const Motion m(plane, StraightTransect({1.0, 2.0}, c.heading, 4.0), o);
    for (double t = 0.0; t <= m.EndTime(); t += 1.3) {
      const RoverState s = m.State(t);
      const Eigen::Vector3d& p = s.site_from_rover.translation;
      EXPECT_NEAR(p.z(), z0 + std::tan(alpha) * p.x() + b, 1e-12);
      EXPECT_NEAR(Pitch(s.site_from_rover), c.pitch, 1e-12);
      EXPECT_NEAR(Roll(s.site_from_rover), c.roll, 1e-12);
      // The 3-D distance is along the slope.
      EXPECT_NEAR((p.head<2>() - Eigen::Vector2d(1.0, 2.0)).norm(), s.distance * std::cos(c.pitch), 1e-12);
      EXPECT_NEAR(s.slip, 0.6 * std::max(c.pitch, 0.0), 1e-12);
      EXPECT_LT(s.angular_velocity_in_rover.norm(), 1e-12);
    }
    EXPECT_NEAR(m.TotalDistance(), 4.0 / std::cos(c.pitch), 1e-12);
  }
}

TEST(MotionTest, RockerBogieOnAPlaneTakesThePlanesAttitude) {
  const double gx = std::tan(0.2), gy = std::tan(-0.1);
  const PlaneSurface plane(kBigBounds, 0.3, gx, gy);
  SuspensionOptions rb;
  rb.kind = SuspensionKind::kRockerBogie;
  for (double heading : {0.0, 0.7, 2.5, -1.9}) {
    const Eigen::Matrix3d a = RockerBogieAttitude(plane, {1.0, -2.0}, heading, rb);
    EXPECT_LT((a - RoverAttitude(heading, Eigen::Vector2d(gx, gy))).norm(), 1e-12) << heading;
  }
}

// z = −d cos²(π y / w) for |y| < w / 2: a trough along x.
class CrossTrough : public Surface {
 public:
  Bounds2d bounds() const override { return kBigBounds; }
  double Height(double x, double y) const override { return SmoothHeight(x, y); }
  double SmoothHeight(double, double y) const override {
    if (std::abs(y) >= 0.5 * kW) return 0.0;
    const double c = std::cos(std::numbers::pi * y / kW);
    return -kD * c * c;
  }
  Eigen::Vector2d SmoothGradient(double, double y) const override {
    if (std::abs(y) >= 0.5 * kW) return Eigen::Vector2d::Zero();
    return {0.0, kD * std::numbers::pi / kW * std::sin(2.0 * std::numbers::pi * y / kW)};
  }
  double Albedo(double, double) const override { return 0.2; }
  static constexpr double kD = 0.3, kW = 1.2;
};

TEST(MotionTest, RockerBogieSpansATroughInsteadOfDivingIntoIt) {
  // Driving north across the trough: the point-contact body pitches by the
  // wall slope (38° here); the rocker-bogie by the chords its wheels span,
  // exactly as the wheel geometry gives.
  const CrossTrough trough;
  SuspensionOptions rb;
  rb.kind = SuspensionKind::kRockerBogie;
  rb.wheelbase_m = 0.8;
  rb.track_m = 0.6;
  const double heading = std::numbers::pi / 2;
  double steepest_wall = 0.0, steepest_body = 0.0;
  for (double y = -1.0; y <= 1.0; y += 0.01) {
    steepest_wall = std::max(steepest_wall, std::atan(std::abs(trough.SmoothGradient(0.0, y).y())));
    const Eigen::Matrix3d r = RockerBogieAttitude(trough, {0.0, y}, heading, rb);
    const double pitch = std::asin(r(2, 0));
    // Per side, the same chord: front wheel at y + 0.4, bogie pivot at the
    // mean of the wheels at y and y − 0.4, 0.6 m apart; no roll.
    const double bogie = 0.5 * (trough.SmoothHeight(0, y) + trough.SmoothHeight(0, y - 0.4));
    EXPECT_NEAR(std::tan(pitch), (trough.SmoothHeight(0, y + 0.4) - bogie) / 0.6, 1e-12) << y;
    EXPECT_NEAR(r.col(1).z(), 0.0, 1e-12) << y;
    EXPECT_NEAR(r.col(0).head<2>().normalized().y(), 1.0, 1e-12);  // body x along the heading
    steepest_body = std::max(steepest_body, std::abs(pitch));
  }
  EXPECT_GT(steepest_wall, 35 * kDeg);
  EXPECT_LT(steepest_body, 0.75 * steepest_wall);
}

TEST(MotionTest, DerivativesMatchDifferencesOfThePose) {
  // Velocity, acceleration, angular velocity and angular acceleration agree
  // with 4th-order central differences of the pose itself, on rolling hills
  // (pitch and roll changing), along one transition curve (curvature
  // changing), with a time-varying speed. The differences are taken away
  // from the ramp ends, where the profile's 4th derivative jumps.
  const SinusoidalHills hills;
  MotionOptions o = Options(0.25, 0.1);
  o.body_height_m = 0.3;
  o.speed.speed_variation = 0.3;
  o.speed.speed_variation_period_s = 8.0;
  Path path({0.5, -1.0}, 20 * kDeg);
  path.Transition(20.0, 0.25);  // one piece: no junction inside
  const Motion m(hills, path, o);
  const double ta = 1.875 * 0.25 / 0.1;
  const std::vector<MotionPhase>& phases = m.Phases();
  ASSERT_EQ(phases.size(), 1u);
  // (Evaluated into T: an Eigen expression over temporaries must not escape.)
  auto d1 = [](auto f, double t, double h) {
    using T = decltype(f(t));
    return T((8.0 * (f(t + h) - f(t - h)) - (f(t + 2 * h) - f(t - 2 * h))) / (12 * h));
  };
  auto d2 = [](auto f, double t, double h) {
    using T = decltype(f(t));
    return T((16.0 * (f(t + h) + f(t - h)) - (f(t + 2 * h) + f(t - 2 * h)) - 30.0 * f(t)) / (12 * h * h));
  };
  double worst_v = 0, worst_a = 0, worst_w = 0, worst_dw = 0, worst_speed = 0;
  int n = 0;
  for (double t = 0.31; t < m.EndTime(); t += 0.53) {
    if (std::abs(t - ta) < 0.1 || std::abs(t - (m.EndTime() - ta)) < 0.1) continue;
    ++n;
    const RoverState s = m.State(t);
    auto pos = [&](double u) { return Eigen::Vector3d(m.SiteFromRover(u).translation - s.site_from_rover.translation); };
    auto rot = [&](double u) { return Eigen::Vector3d(LogSO3(s.site_from_rover.rotation.conjugate() * m.SiteFromRover(u).rotation)); };
    auto omega = [&](double u) { return m.AngularVelocity(u); };
    auto dist = [&](double u) { return m.DistanceTravelled(u); };
    worst_v = std::max(worst_v, (s.velocity_in_site - d1(pos, t, 2e-3)).norm());
    worst_a = std::max(worst_a, (s.acceleration_in_site - d2(pos, t, 1e-2)).norm());
    worst_w = std::max(worst_w, (s.angular_velocity_in_rover - d1(rot, t, 2e-3)).norm());
    worst_dw = std::max(worst_dw, (s.angular_acceleration_in_rover - d1(omega, t, 1e-2)).norm());
    worst_speed = std::max(worst_speed, std::abs(s.velocity_in_site.norm() - d1(dist, t, 2e-3)));
  }
  EXPECT_GT(n, 100);
  // The differences' own truncation (h⁴ f⁽⁵⁾/30) and rounding are ~1e-11.
  EXPECT_LT(worst_v, 1e-10);
  EXPECT_LT(worst_a, 1e-9);
  EXPECT_LT(worst_w, 1e-10);
  EXPECT_LT(worst_dw, 1e-9);
  EXPECT_LT(worst_speed, 1e-10);
  std::printf("max |analytic − finite difference|: v %.1e m/s, a %.1e m/s², ω %.1e rad/s, ω̇ %.1e rad/s²\n",
              worst_v, worst_a, worst_w, worst_dw);
}

TEST(MotionTest, StopAndGoStepsAndPauses) {
  const PlaneSurface ground = Flat();
  MotionOptions o = Options(0.1, 0.05);
  o.speed.step_length_m = 0.25;
  o.speed.pause_s = 5.0;
  const Motion m(ground, StraightTransect({0, 0}, 0.0, 1.0), o);
  const double vp = std::sqrt(0.25 * 0.05 / 1.875), t_step = 2 * 1.875 * vp / 0.05;
  EXPECT_NEAR(m.Duration(), 4 * t_step + 3 * 5.0, 1e-12);
  const std::vector<MotionPhase> stops = m.Stops();
  ASSERT_EQ(stops.size(), 3u);
  for (size_t k = 0; k < stops.size(); ++k) {
    EXPECT_NEAR(stops[k].distance_begin, 0.25 * (k + 1), 1e-15);
    EXPECT_NEAR(stops[k].t_begin, (k + 1) * t_step + k * 5.0, 1e-12);
    const double mid = 0.5 * (stops[k].t_begin + stops[k].t_end);
    EXPECT_EQ(m.Velocity(mid).norm(), 0.0);
    EXPECT_NEAR(m.SiteFromRover(mid).translation.x(), 0.25 * (k + 1), 1e-15);
  }
  // A frame due at a stop is taken on arrival.
  EXPECT_NEAR(m.TimeAtDistance(0.5), stops[1].t_begin, 1e-9);
}

TEST(MotionTest, StopSeparatesMoves) {
  const PlaneSurface ground = Flat();
  MotionOptions o = Options(0.1, 0.05);
  o.speed.pause_s = 3.0;
  Path p({0, 0}, 0.0);
  p.Straight(1.0).Stop().Straight(1.0).TurnInPlace(0.2).TurnInPlace(0.1).Stop().TurnInPlace(-0.4);
  const Motion m(ground, p, o);
  std::vector<MotionPhase::Kind> kinds;
  for (const MotionPhase& ph : m.Phases()) kinds.push_back(ph.kind);
  using K = MotionPhase::Kind;
  // drive, pause, drive, pause, turn (0.2 + 0.1 merged), pause, turn (−0.4)
  const std::vector<K> expected{K::kDrive, K::kStationary, K::kDrive, K::kStationary, K::kTurn, K::kStationary, K::kTurn};
  EXPECT_EQ(kinds, expected);
  EXPECT_NEAR(m.Phases()[4].heading_end - m.Phases()[4].heading_begin, 0.3, 1e-15);
  EXPECT_NEAR(m.State(m.EndTime()).heading, -0.1, 1e-15);
  // A target approach comes to rest after every step.
  const Path approach = TargetApproachPath({{0, 0}, 0.0}, {3.0, 0.0}, {});
  EXPECT_EQ(Motion(ground, approach, o).Stops().size(), 7u);  // 8 steps of 0.25 m to 1 m standoff
}

TEST(MotionTest, SpeedVariationIsClosedForm) {
  const PlaneSurface ground = Flat();
  MotionOptions o = Options(0.2, 0.1);
  o.speed.speed_variation = 0.4;
  o.speed.speed_variation_period_s = 10.0;
  const double length = 20.0;
  const Motion m(ground, StraightTransect({0, 0}, 0.0, length), o);
  // Mean cruise speed v (1 − 3A/8).
  const double ta = 1.875 * 0.2 / 0.1, lc = length - 0.2 * ta, tc = lc / (0.2 * (1 - 0.375 * 0.4));
  EXPECT_NEAR(m.Duration(), 2 * ta + tc, 1e-12);
  const double n = std::round(tc / 10.0);
  EXPECT_EQ(n, 11.0);
  for (double u = 0.0; u <= tc; u += 1.1) {
    const double s = std::sin(std::numbers::pi * n * u / tc);
    EXPECT_NEAR(m.Velocity(ta + u).norm(), 0.2 * (1 - 0.4 * s * s * s * s), 1e-13);
  }
  EXPECT_NEAR(m.DistanceTravelled(m.EndTime()), length, 1e-12);
}

TEST(MotionTest, FrameTimesAtDistanceSpacingAndSampledTrajectory) {
  const SinusoidalHills hills;
  MotionOptions o = Options(0.2, 0.1);
  o.speed.step_length_m = 1.0;
  o.speed.pause_s = 2.0;
  const Motion m(hills, MixedPath({0, 0}, 0.0), o);
  const std::vector<double> times = m.TimesAtDistanceSpacing(0.18);
  ASSERT_EQ(times.size(), static_cast<size_t>(std::floor(m.TotalDistance() / 0.18)) + 1);
  for (size_t k = 0; k < times.size(); ++k) {
    EXPECT_NEAR(m.DistanceTravelled(times[k]), 0.18 * k, 1e-9);
    if (k > 0) {
      EXPECT_GT(times[k], times[k - 1]);
    }
  }
  const Trajectory traj = m.SampleTrajectory(times);
  ASSERT_EQ(traj.size(), times.size());
  EXPECT_EQ(traj[7].pose.translation, m.SiteFromRover(times[7]).translation);
  const std::vector<double> rate = m.TimesAtRate(10.0);
  EXPECT_EQ(rate.front(), m.StartTime());
  EXPECT_LE(rate.back(), m.EndTime());
  EXPECT_GT(rate.back(), m.EndTime() - 0.1);
}

TEST(MotionTest, PathOutsideTheSurfaceIsRejected) {
  const PlaneSurface small(Bounds2d{0, 5, 0, 5});
  const std::string msg = testing::ErrorMessage([&] { Motion(small, StraightTransect({1, 1}, 0.0, 10.0)); });
  EXPECT_NE(msg.find("surface bounds"), std::string::npos) << msg;
}

TEST(MotionTest, InvalidOptionsNameTheField) {
  MotionOptions o;
  o.speed.cruise_speed_mps = -1.0;
  EXPECT_NE(testing::ErrorMessage([&] { o.Check(); }).find("speed.cruise_speed_mps"), std::string::npos);
  o = MotionOptions();
  o.slip.zones.emplace_back();
  o.slip.zones.back().radius_m = 0.0;
  EXPECT_NE(testing::ErrorMessage([&] { o.Check(); }).find("zones[0].radius_m"), std::string::npos);
}

// ============================================================== Wheels

TEST(WheelTest, SlipScalesWheelAnglesExactly) {
  const PlaneSurface ground = Flat();
  for (const double slip : {0.0, 0.1, 0.3, 0.5}) {
    MotionOptions o = Options(0.1, 0.05);
    o.slip.base_slip = slip;
    const Motion m(ground, StraightTransect({0, 0}, 1.0, 7.0), o);
    WheelOptions w;
    w.ticks_per_revolution = 0;
    const WheelSimulation sim = SimulateWheels(m, w);
    for (size_t k = 0; k < sim.samples.size(); k += 7) {
      const double expected = m.DistanceTravelled(sim.samples[k].t) / (1.0 - slip) / w.wheel_radius_m;
      EXPECT_NEAR(sim.samples[k].left_rad, expected, 1e-12 * (1 + expected));
      EXPECT_NEAR(sim.samples[k].right_rad, expected, 1e-12 * (1 + expected));
      EXPECT_DOUBLE_EQ(sim.slip[k], slip);
    }
    EXPECT_NEAR(sim.samples.back().left_rad, 7.0 / (1.0 - slip) / w.wheel_radius_m, 1e-11);
  }
}

TEST(WheelTest, ArcAndInPlaceTurnSideTravel) {
  const PlaneSurface ground = Flat();
  WheelOptions w;
  w.ticks_per_revolution = 0;
  w.track_width_m = 0.8;
  const double r = w.wheel_radius_m, half = 0.4;
  {  // Arc of radius R turning θ: sides travel (R ∓ W/2) θ.
    const Motion m(ground, CircularArc({0, 0}, 0.0, 2.0, 1.2), Options(0.2, 0.1));
    const WheelSimulation sim = SimulateWheels(m, w);
    EXPECT_NEAR(sim.samples.back().left_rad, (2.0 - half) * 1.2 / r, 1e-11);
    EXPECT_NEAR(sim.samples.back().right_rad, (2.0 + half) * 1.2 / r, 1e-11);
  }
  {  // Point turn by +90° with slip 0.1 + turn slip 0.15: wheels counter-rotate.
    MotionOptions o = Options(0.2, 0.1);
    o.slip.base_slip = 0.1;
    o.slip.turn_slip = 0.15;
    Path p({3, 4}, 0.3);
    p.TurnInPlace(std::numbers::pi / 2);
    const Motion m(ground, p, o);
    EXPECT_NEAR(m.Duration(), std::numbers::pi / 2 / 0.1 + 1.875 * 0.1 / 0.1, 1e-12);
    const WheelSimulation sim = SimulateWheels(m, w);
    // The last sample precedes EndTime(): compare with the turn made by then.
    const double expected = half * (m.State(sim.samples.back().t).heading - 0.3) / (1.0 - 0.25) / r;
    EXPECT_NEAR(expected, half * (std::numbers::pi / 2) / (1.0 - 0.25) / r, 1e-6);
    EXPECT_NEAR(sim.samples.back().left_rad, -expected, 1e-11);
    EXPECT_NEAR(sim.samples.back().right_rad, expected, 1e-11);
    EXPECT_LT((m.SiteFromRover(m.EndTime()).translation.head<2>() - Eigen::Vector2d(3, 4)).norm(), 1e-15);
    EXPECT_NEAR(m.State(m.EndTime()).heading, 0.3 + std::numbers::pi / 2, 1e-12);
  }
}

TEST(WheelTest, SlipModelSlopeAndSandZones) {
  SlipModel s;
  s.base_slip = 0.02;
  s.uphill_slip_per_rad = 0.6;
  s.max_slip = 0.5;
  SlipZone disc;
  disc.center = {10.0, 0.0};
  disc.radius_m = 3.0;
  disc.slip = 0.25;
  disc.edge_m = 1.0;
  SlipZone box;
  box.polygon = {{0, 5}, {4, 5}, {4, 9}, {0, 9}};
  box.slip = 0.1;
  box.edge_m = 0.0;
  s.zones = {disc, box};
  EXPECT_DOUBLE_EQ(s.SlipAt({0, 0}, -0.2, false), 0.02);              // downhill: no extra slip
  EXPECT_NEAR(s.SlipAt({0, 0}, 10 * kDeg, false), 0.02 + 0.6 * 10 * kDeg, 1e-15);
  EXPECT_NEAR(s.SlipAt({10, 0}, 0.0, false), 0.27, 1e-15);           // deep in the sand disc
  EXPECT_NEAR(s.SlipAt({13, 0}, 0.0, false), 0.02 + 0.125, 1e-15);   // on its boundary: half
  EXPECT_NEAR(s.SlipAt({14, 0}, 0.0, false), 0.02, 1e-15);           // beyond the fade band
  EXPECT_NEAR(s.SlipAt({2, 7}, 0.0, false), 0.12, 1e-15);            // inside the polygon
  EXPECT_NEAR(s.SlipAt({10, 0}, 1.0, false), 0.5, 1e-15);            // clamped
  // The motion reports the zone's slip where it drives.
  const PlaneSurface ground = Flat();
  MotionOptions o = Options(0.1, 0.05);
  o.slip = s;
  const Motion m(ground, StraightTransect({0, 0}, 0.0, 12.0), o);
  EXPECT_NEAR(m.Slip(m.TimeAtDistance(10.0)), 0.27, 1e-12);
}

TEST(WheelTest, QuantisationToTicks) {
  const PlaneSurface ground = Flat();
  const Motion m(ground, CircularArc({0, 0}, 0.0, 2.0, 1.0), Options(0.2, 0.1));
  WheelOptions w;
  w.ticks_per_revolution = 1000;
  const WheelSimulation q = SimulateWheels(m, w);
  w.ticks_per_revolution = 0;
  const WheelSimulation exact = SimulateWheels(m, w);
  const double tick = 2 * std::numbers::pi / 1000;
  for (size_t k = 0; k < q.samples.size(); ++k) {
    EXPECT_LE(std::abs(q.samples[k].left_rad - exact.samples[k].left_rad), 0.5 * tick + 1e-12);
    const double n = q.samples[k].right_rad / tick;
    EXPECT_NEAR(n, std::round(n), 1e-9);
  }
}

TEST(WheelTest, DeadReckoningReproducesThePathWithoutSlip) {
  const PlaneSurface ground = Flat();
  Path path = MixedPath({1.0, -2.0}, 35 * kDeg);
  path.TurnInPlace(-50 * kDeg).Straight(2.0);  // the in-place turn case, too
  const Motion m(ground, path, Options(0.2, 0.1));
  WheelOptions w;
  w.rate_hz = 50.0;
  w.ticks_per_revolution = 0;
  ImuOptions imu;
  imu.rover_from_imu = Rigid3d(ExpSO3(Eigen::Vector3d(0.3, -0.2, 1.0)), Eigen::Vector3d(0.4, 0.1, 0.3));
  const ImuSimulation gyro = SimulateImu(m, imu.NoiseFree());
  const WheelSimulation wheels = SimulateWheels(m, w);
  const Pose2d start = path.start();
  const std::vector<Eigen::Vector2d> est = DeadReckon(start.position, start.heading, wheels, gyro);
  double worst = 0.0;
  for (size_t j = 0; j < est.size(); ++j) {
    worst = std::max(worst, (est[j] - m.SiteFromRover(wheels.samples[j].t).translation.head<2>()).norm());
  }
  // 4th-order heading and Simpson directions leave ~1e-11 m over 27 m (the
  // constant-speed assumption within a wheel interval matters only while
  // accelerating on a curve, which this path never does).
  EXPECT_LT(worst, 1e-8);
  std::printf("wheel + gyro dead reckoning over %.1f m, %.0f s: max 2-D error %.2e m\n", m.TotalDistance(),
              m.Duration(), worst);
}

TEST(WheelTest, DeadReckoningWithSlipOvershootsByTheSlipFactor) {
  const PlaneSurface ground = Flat();
  const double slip = 0.2;
  MotionOptions o = Options(0.2, 0.1);
  o.slip.base_slip = slip;
  const Path path = MixedPath({0.0, 0.0}, 0.0);
  const Motion m(ground, path, o);
  WheelOptions w;
  w.rate_hz = 50.0;
  w.ticks_per_revolution = 0;
  ImuOptions imu;
  const ImuSimulation gyro = SimulateImu(m, imu.NoiseFree());
  const WheelSimulation wheels = SimulateWheels(m, w);
  const std::vector<Eigen::Vector2d> est = DeadReckon(path.start().position, path.start().heading, wheels, gyro);
  // With the gyro's true heading every step is 1 / (1 − s) too long, so the
  // whole estimate is the true path scaled by 1 / (1 − s) about the start.
  double worst = 0.0;
  for (size_t j = 0; j < est.size(); ++j) {
    const Eigen::Vector2d truth = m.SiteFromRover(wheels.samples[j].t).translation.head<2>();
    worst = std::max(worst, (est[j] - truth / (1.0 - slip)).norm());
  }
  EXPECT_LT(worst, 1e-6);
  const Eigen::Vector2d end = m.SiteFromRover(wheels.samples.back().t).translation.head<2>();
  EXPECT_NEAR(est.back().norm() / end.norm(), 1.0 / (1.0 - slip), 1e-9);
}

// ================================================================= IMU

TEST(ImuTest, AtRestMeasuresGravityOnly) {
  const double alpha = 8 * kDeg;
  const PlaneSurface plane(kBigBounds, 0.0, 0.0, std::tan(alpha));
  MotionOptions o;
  o.speed.start_dwell_s = 2.0;
  const Motion m(plane, Path({0, 0}, 0.4), o);
  EXPECT_DOUBLE_EQ(m.Duration(), 2.0);
  for (const double g : {kMarsGravity, kEarthGravity}) {
    ImuOptions imu;
    imu.gravity_mps2 = g;
    imu.rover_from_imu =
        Rigid3d(ExpSO3(Eigen::Vector3d(std::numbers::pi, 0.0, 0.0)), Eigen::Vector3d(0.5, 0.0, 0.2));  // upside down
    const ImuSimulation sim = SimulateImu(m, imu.NoiseFree());
    ASSERT_EQ(sim.samples.size(), 401u);
    const Rigid3d site_from_imu = m.SiteFromRover(1.0) * imu.rover_from_imu;
    const Eigen::Vector3d expected = site_from_imu.rotation.conjugate() * Eigen::Vector3d(0, 0, g);
    for (const ImuSample& s : sim.samples) {
      EXPECT_LT((s.accel - expected).norm(), 1e-14);
      EXPECT_EQ(s.gyro.norm(), 0.0);
    }
    EXPECT_NEAR(sim.samples[0].accel.z(), -g * std::cos(alpha), 1e-14);
  }
}

TEST(ImuTest, LeverArmInAPointTurn) {
  // Turning in place at a constant rate ω, an IMU at r from the turn centre
  // feels −ω² r_horizontal; while the rate ramps, also ω̇ × r.
  const PlaneSurface ground = Flat();
  MotionOptions o;
  o.speed.turn_rate_radps = 0.4;
  o.speed.max_turn_accel_radps2 = 0.2;
  Path p({0, 0}, 0.0);
  p.TurnInPlace(3.0);
  const Motion m(ground, p, o);
  ImuOptions imu;
  const Eigen::Vector3d r(0.6, -0.25, 0.35);
  imu.rover_from_imu = Rigid3d(ExpSO3(Eigen::Vector3d(0.0, 0.0, std::numbers::pi / 2)), r);  // yawed by 90°
  const ImuOptions ideal = imu.NoiseFree();
  for (double t = 0.1; t < m.EndTime(); t += 0.4) {
    const RoverState s = m.State(t);
    const double w = s.angular_velocity_in_rover.z(), dw = s.angular_acceleration_in_rover.z();
    const Eigen::Vector3d a_in_rover = -w * w * Eigen::Vector3d(r.x(), r.y(), 0) + dw * Eigen::Vector3d(-r.y(), r.x(), 0);
    const Eigen::Vector3d f_in_rover = a_in_rover + Eigen::Vector3d(0, 0, kMarsGravity);
    const ImuSample sample = IdealImuSample(s, ideal.rover_from_imu, kMarsGravity);
    // The IMU x axis is rover y, IMU y is rover −x.
    EXPECT_LT((sample.accel - Eigen::Vector3d(f_in_rover.y(), -f_in_rover.x(), f_in_rover.z())).norm(), 1e-12);
    EXPECT_LT((sample.gyro - Eigen::Vector3d(0, 0, w)).norm(), 1e-12);
    EXPECT_LT(s.angular_velocity_in_rover.head<2>().norm(), 1e-14);
  }
  EXPECT_NEAR(m.AngularVelocity(0.5 * m.Duration()).z(), 0.4, 1e-12);
}

// THE KEY CHECK: strapdown integration of the noise-free IMU reproduces the
// ground truth. What limits the agreement:
// - RK4 over H = 2 samples is 4th order where the signal is smooth; the
//   motion is C² in acceleration and yaw rate everywhere (quintic ramps,
//   quintic transition curves, sin⁴ speed dips), so the higher derivatives
//   that jump at ramp ends and junctions cost only O(H⁴)-small steps.
// - The motion's angular rates come from 4th-order differences along the
//   path (δ = 1 mm): truncation ~(kδ)⁴/30 ≈ 1e-13 relative on these hills,
//   an attitude drift of ~1e-11 rad over 60 s.
// - Attitude errors leak gravity into position as ½ g δθ t², so an attitude
//   error of 1e-10 rad alone would give 2e-7 m after 60 s on Mars.
// Measured (gcc, RelWithDebInfo): 1.0e-8 m and 7e-10° after 60 s at 200 Hz
// on the hills; 1.1e-7 m and 1.5e-9° after 134 s at 400 Hz with stops and
// point turns under Earth gravity. The bounds leave a factor ~100 for other
// compilers and flags, and are still 1000× below what the issue asks for
// (1 mm, 0.01°).
struct StrapdownResult {
  double max_position_error = 0.0;  // [m]
  double max_attitude_error = 0.0;  // [rad]
  double max_velocity_error = 0.0;  // [m/s]
  double seconds = 0.0;
};

StrapdownResult RunStrapdown(const Motion& m, const ImuOptions& imu, double seconds) {
  const ImuSimulation sim = SimulateImu(m, imu.NoiseFree());
  size_t last = std::min(sim.samples.size() - 1, static_cast<size_t>(std::llround(seconds * imu.rate_hz)));
  last -= last % 2;
  StrapdownResult res;
  res.seconds = sim.samples[last].t - sim.samples[0].t;
  const NavState init = ImuTruth(m, imu.rover_from_imu, sim.samples[0].t);
  IntegrateStrapdown(init, sim.samples, 0, last, imu.gravity_mps2, [&](size_t k, const NavState& s) {
    const NavState truth = ImuTruth(m, imu.rover_from_imu, sim.samples[k].t);
    res.max_position_error = std::max(res.max_position_error, (s.p - truth.p).norm());
    res.max_velocity_error = std::max(res.max_velocity_error, (s.v - truth.v).norm());
    const double att = RotationAngle(ToQuat(s.q).conjugate() * ToQuat(truth.q));
    res.max_attitude_error = std::max(res.max_attitude_error, att);
  });
  return res;
}

TEST(ImuTest, StrapdownReproducesGroundTruthOnHills) {
  const SinusoidalHills hills;
  MotionOptions o = Options(0.2, 0.1);
  o.body_height_m = 0.45;
  o.speed.start_dwell_s = 1.0;
  const Motion m(hills, MixedPath({0.5, -1.0}, 20 * kDeg), o);
  ASSERT_GT(m.Duration(), 60.0);
  ImuOptions imu;
  imu.rate_hz = 200.0;
  imu.rover_from_imu = Rigid3d(ExpSO3(Eigen::Vector3d(0.2, -0.4, 2.0)), Eigen::Vector3d(0.35, -0.2, 0.4));
  const StrapdownResult r = RunStrapdown(m, imu, 60.0);
  std::printf("strapdown %.0f s at 200 Hz on hills (%.1f m): position %.2e m, velocity %.2e m/s, attitude %.2e deg\n",
              r.seconds, m.DistanceTravelled(m.StartTime() + r.seconds), r.max_position_error, r.max_velocity_error,
              r.max_attitude_error / kDeg);
  EXPECT_LT(r.max_position_error, 1e-6);         // 1 µm after 60 s
  EXPECT_LT(r.max_velocity_error, 1e-7);         // m/s
  EXPECT_LT(r.max_attitude_error, 1e-7 * kDeg);
}

TEST(ImuTest, StrapdownReproducesARockerBogieOnHills) {
  // The suspension's attitude and the footprint-averaged ride height are
  // differentiated like the ground itself: the IMU still integrates to the pose.
  const SinusoidalHills hills;
  MotionOptions o = Options(0.2, 0.1);
  o.body_height_m = 0.45;
  o.suspension.kind = SuspensionKind::kRockerBogie;
  o.suspension.footprint_radius_m = 0.5;
  Path p({0.5, -1.0}, 20 * kDeg);
  p.Straight(3.0).ArcWithTransitions(2.0, 70 * kDeg, 0.5).TurnInPlace(-40 * kDeg).Straight(3.0);
  const Motion m(hills, p, o);
  ImuOptions imu;
  imu.rate_hz = 200.0;
  imu.rover_from_imu = Rigid3d(ExpSO3(Eigen::Vector3d(0.2, -0.4, 2.0)), Eigen::Vector3d(0.35, -0.2, 0.4));
  const StrapdownResult r = RunStrapdown(m, imu, 1e9);
  std::printf("strapdown %.0f s, rocker-bogie on hills: position %.2e m, attitude %.2e deg\n", r.seconds,
              r.max_position_error, r.max_attitude_error / kDeg);
  EXPECT_GT(r.seconds, 30.0);
  EXPECT_LT(r.max_position_error, 1e-5);
  EXPECT_LT(r.max_attitude_error, 1e-7 * kDeg);
}

TEST(ImuTest, StrapdownReproducesStopAndGoWithPointTurnsOnEarth) {
  const SinusoidalHills hills;
  MotionOptions o = Options(0.15, 0.08);
  o.speed.step_length_m = 0.9;
  o.speed.pause_s = 1.5;
  o.speed.speed_variation = 0.2;
  o.speed.speed_variation_period_s = 3.0;
  Path p({-3.0, 2.0}, -30 * kDeg);
  p.Straight(2.0).TurnInPlace(50 * kDeg).ArcWithTransitions(1.8, -90 * kDeg, 0.4).TurnInPlace(-35 * kDeg).Straight(3.0);
  const Motion m(hills, p, o);
  ImuOptions imu;
  imu.rate_hz = 400.0;
  imu.gravity_mps2 = kEarthGravity;
  imu.rover_from_imu = Rigid3d(ExpSO3(Eigen::Vector3d(-1.0, 0.5, 0.3)), Eigen::Vector3d(-0.3, 0.25, 0.6));
  const StrapdownResult r = RunStrapdown(m, imu, 1e9);
  std::printf("strapdown %.0f s at 400 Hz, stop-and-go + point turns, Earth g: position %.2e m, attitude %.2e deg\n",
              r.seconds, r.max_position_error, r.max_attitude_error / kDeg);
  EXPECT_GT(r.seconds, 120.0);
  EXPECT_LT(r.max_position_error, 1e-5);
  EXPECT_LT(r.max_attitude_error, 1e-7 * kDeg);
}

TEST(ImuTest, WhiteNoiseMatchesDensity) {
  const SinusoidalHills hills;
  const Motion m(hills, MixedPath({0, 0}, 0.0), Options(0.2, 0.1));
  ImuOptions imu = ImuOptions().NoiseFree();
  imu.accel_noise_density = 2e-3;
  imu.gyro_noise_density = 1.7e-4;
  imu.seed = 3;
  const ImuSimulation clean = SimulateImu(m, imu.NoiseFree());
  const ImuSimulation noisy = SimulateImu(m, imu);
  const double n = static_cast<double>(clean.samples.size());
  ASSERT_GT(n, 10000);
  Eigen::Array3d sum_a = Eigen::Array3d::Zero(), sum2_a = sum_a, sum_g = sum_a, sum2_g = sum_a;
  for (size_t k = 0; k < clean.samples.size(); ++k) {
    const Eigen::Array3d da = (noisy.samples[k].accel - clean.samples[k].accel).array();
    const Eigen::Array3d dg = (noisy.samples[k].gyro - clean.samples[k].gyro).array();
    sum_a += da;
    sum2_a += da * da;
    sum_g += dg;
    sum2_g += dg * dg;
  }
  const double sigma_a = 2e-3 * std::sqrt(200.0), sigma_g = 1.7e-4 * std::sqrt(200.0);
  for (int i = 0; i < 3; ++i) {
    // Sample std within 2 % (the estimator's own spread is 1/√(2n) ≈ 0.5 %).
    EXPECT_NEAR(std::sqrt(sum2_a[i] / n) / sigma_a, 1.0, 0.02) << i;
    EXPECT_NEAR(std::sqrt(sum2_g[i] / n) / sigma_g, 1.0, 0.02) << i;
    EXPECT_LT(std::abs(sum_a[i] / n), 5.0 * sigma_a / std::sqrt(n));
    EXPECT_LT(std::abs(sum_g[i] / n), 5.0 * sigma_g / std::sqrt(n));
  }
  EXPECT_EQ(noisy.config.accel_noise_density, 2e-3);
  EXPECT_EQ(noisy.config.gyro_noise_density, 1.7e-4);
}

TEST(ImuTest, BiasRandomWalkGrowsWithTime) {
  const PlaneSurface ground = Flat();
  MotionOptions o;
  o.speed.start_dwell_s = 20.0;
  const Motion m(ground, Path(), o);
  ImuOptions imu = ImuOptions().NoiseFree();
  imu.rate_hz = 100.0;
  imu.gyro_bias_walk = 2e-5;
  imu.accel_bias_walk = 3e-3;
  // Increments of one run: N(0, σ_w² dt) per sample.
  imu.seed = 11;
  const ImuSimulation one = SimulateImu(m, imu);
  double s2g = 0, s2a = 0;
  const size_t n = one.samples.size() - 1;
  for (size_t k = 1; k <= n; ++k) {
    s2g += (one.gyro_bias[k] - one.gyro_bias[k - 1]).squaredNorm();
    s2a += (one.accel_bias[k] - one.accel_bias[k - 1]).squaredNorm();
    EXPECT_LT((one.samples[k].gyro - one.gyro_bias[k]).norm(), 1e-18);  // at rest: the measurement is the bias
  }
  EXPECT_NEAR(std::sqrt(s2g / (3.0 * n)) / (2e-5 * std::sqrt(0.01)), 1.0, 0.03);
  EXPECT_NEAR(std::sqrt(s2a / (3.0 * n)) / (3e-3 * std::sqrt(0.01)), 1.0, 0.03);
  // Across seeds: Var b(t) = σ_w² t at t = 5, 10, 20 s.
  const int seeds = 300;
  std::array<double, 3> var{};
  const std::array<size_t, 3> at{500, 1000, 2000};
  for (int seed = 0; seed < seeds; ++seed) {
    imu.seed = 1000 + seed;
    const ImuSimulation sim = SimulateImu(m, imu);
    for (int j = 0; j < 3; ++j) var[j] += sim.gyro_bias[at[j]].squaredNorm() / (3.0 * seeds);
  }
  for (int j = 0; j < 3; ++j) {
    const double t = at[j] / 100.0;
    EXPECT_NEAR(var[j] / (4e-10 * t), 1.0, 0.15) << t;  // 900 draws: spread ≈ 5 %
  }
}

TEST(ImuTest, TurnOnBiasIsConstantAndSeeded) {
  const PlaneSurface ground = Flat();
  MotionOptions o;
  o.speed.start_dwell_s = 1.0;
  const Motion m(ground, Path(), o);
  ImuOptions imu = ImuOptions().NoiseFree();
  imu.gyro_bias = Eigen::Vector3d(1e-3, -2e-3, 3e-3);
  const ImuSimulation fixed = SimulateImu(m, imu);
  for (const ImuSample& s : fixed.samples) EXPECT_LT((s.gyro - imu.gyro_bias).norm(), 1e-18);
  imu.gyro_bias.setZero();
  imu.accel_bias_std = 0.02;
  double var = 0.0;
  const int seeds = 400;
  for (int seed = 0; seed < seeds; ++seed) {
    imu.seed = seed;
    const ImuSimulation sim = SimulateImu(m, imu);
    EXPECT_EQ(sim.accel_bias.front(), sim.accel_bias.back());
    var += (sim.accel_bias.front()).squaredNorm() / (3.0 * seeds);
  }
  EXPECT_NEAR(std::sqrt(var) / 0.02, 1.0, 0.08);
}

TEST(ImuTest, DeterministicBySeed) {
  const SinusoidalHills hills;
  const Motion m(hills, StraightTransect({0, 0}, 0.3, 3.0), Options(0.2, 0.1));
  ImuOptions imu;  // default noise and biases
  imu.seed = 42;
  const ImuSimulation a = SimulateImu(m, imu);
  imu.num_threads = 2;  // identical for every thread count
  const ImuSimulation b = SimulateImu(m, imu);
  imu.seed = 43;
  const ImuSimulation c = SimulateImu(m, imu);
  ASSERT_EQ(a.samples.size(), b.samples.size());
  bool differs = false;
  for (size_t k = 0; k < a.samples.size(); ++k) {
    EXPECT_EQ(a.samples[k].accel, b.samples[k].accel);
    EXPECT_EQ(a.samples[k].gyro, b.samples[k].gyro);
    differs = differs || a.samples[k].gyro != c.samples[k].gyro;
  }
  EXPECT_TRUE(differs);
  WheelOptions w;
  w.angle_noise_rad = 1e-3;
  w.angle_walk_rad_per_sqrt_rad = 1e-3;
  w.seed = 5;
  const WheelSimulation wa = SimulateWheels(m, w);
  w.num_threads = 2;
  const WheelSimulation wb = SimulateWheels(m, w);
  for (size_t k = 0; k < wa.samples.size(); ++k) EXPECT_EQ(wa.samples[k].left_rad, wb.samples[k].left_rad);
  w.seed = 6;
  EXPECT_NE(SimulateWheels(m, w).samples.back().right_rad, wa.samples.back().right_rad);
}

TEST(ImuTest, InvalidOptionsNameTheField) {
  ImuOptions imu;
  imu.rate_hz = 0.0;
  EXPECT_NE(testing::ErrorMessage([&] { imu.Check(); }).find("rate_hz"), std::string::npos);
  imu = ImuOptions();
  imu.gyro_noise_density = -1.0;
  EXPECT_NE(testing::ErrorMessage([&] { imu.Check(); }).find("gyro_noise_density"), std::string::npos);
  WheelOptions w;
  w.wheel_radius_m = 0.0;
  EXPECT_NE(testing::ErrorMessage([&] { w.Check(); }).find("wheel_radius_m"), std::string::npos);
}

}  // namespace
}  // namespace traverse::sim
