// Rover motion for the simulator: paths in the ground plane, a speed profile,
// the continuous-time pose of the rover body resting on a Surface, and the
// wheel slip model.
//
//   Path path({0.0, 0.0}, 0.0);                       // start at the site origin, facing east
//   path.Straight(5.0).ArcWithTransitions(2.0, std::numbers::pi / 2, 0.5).Straight(3.0);
//   MotionOptions options;
//   options.speed.cruise_speed_mps = 0.1;
//   Motion motion(terrain, path, options);            // terrain must outlive motion
//   Rigid3d site_from_rover = motion.SiteFromRover(12.5);
//   RoverState s = motion.State(12.5);                // + velocities, accelerations
//   std::vector<double> frames = motion.TimesAtDistanceSpacing(0.18);
//   Trajectory gt = motion.SampleTrajectory(frames);  // site_from_rover at the frames
//
// Frames and conventions (DESIGN.md):
// - Site frame: x east, y north, z up [m]. Rover body: x forward, y left,
//   z up; its origin is the point that moves along the path, `body_height_m`
//   vertically above the smoothed ground (Surface::SmoothHeight).
// - Headings are horizontal: the angle of the body x axis projected on the
//   site x-y plane, counter-clockwise from east [rad], unwrapped (they keep
//   counting past ±π). Positive turns and curvatures are to the left.
// - Attitude: by default body z is the unit normal of the smoothed ground
//   under the origin, body x the ground tangent in the heading direction (so
//   the rover never side-slips on a slope), body y = z × x (RoverAttitude());
//   a rocker-bogie suspension instead takes the attitude its six wheels
//   allow (SuspensionOptions). Body x always points along the heading.
// - Rotations are Eigen (Hamilton) unit quaternions; `site_from_rover`
//   rotates rover-frame vectors into the site frame. TUM files write them as
//   qx qy qz qw.
// - Angular velocity ω is of the rover with respect to the site frame,
//   expressed in the rover frame: d/dt R_site_from_rover = R · [ω]×. Its
//   derivative is also in the rover frame. Linear velocity and acceleration
//   are of the rover origin, in the site frame.
//
// Paths are sequences of pieces of horizontal arc length with a curvature
// that is constant (straights, arcs) or follows a transition curve (a
// quintic smoothstep between two curvatures, so curvature and its first two
// derivatives are continuous where the transition meets a straight or an
// arc), plus point turns in place, where the rover stops and rotates about
// its origin. With transitions the yaw rate, yaw acceleration and yaw jerk
// are continuous in time, so the simulated IMU signal is smooth enough for
// high-order integrators; plain Arc() after Straight() gives a yaw-rate step
// (physical only for an ideal skid-steer, and an impulse in the lever-arm
// acceleration that no sampled IMU can represent).
//
// Distance: the speed profile governs the 3-D distance travelled by the
// origin along the ground (what a rover's odometer counts), not the
// horizontal arc length; on a 20° slope a horizontal metre is 1.064 m of
// travel. On flat ground the two agree exactly.
//
// Numerical accuracy. Positions, headings, speeds and the speed profile are
// closed form (transition curves by 8-point Gauss-Legendre quadrature between
// knots at most 0.1 rad apart, error ~1e-15 m). The angular velocity and
// angular acceleration (and the Hessian term of the vertical acceleration)
// come from 4th-order central differences along the path with a 1 mm step
// (2 mrad for point turns), applied to the exact pose: truncation error is
// about (k δ)⁴ / 30 relative for ground undulations of wavenumber k (1e-13
// for a 5 m wavelength), rounding about 1e-13 rad/m for ω and 1e-10 rad/m²
// for dω/dt (times speed and speed²). The differences use the smooth
// extension of the path piece at hand, never straddling a junction of
// pieces, so where a curvature derivative jumps each side is exact. The
// ground itself is differenced as given: a Surface whose SmoothHeight is only
// C¹ gets correspondingly blurred accelerations over ±2 mm. Strapdown
// integration of the simulated IMU reproduces the pose to ~1e-8 m and 1e-9°
// after 60 s (motion_test.cc).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "traverse/geometry/rigid3.h"
#include "traverse/geometry/trajectory.h"
#include "traverse/sim/surface.h"

namespace traverse::sim {

// A pose in the ground plane.
struct Pose2d {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // site x, y [m]
  double heading = 0.0;                                // [rad], from east, counter-clockwise, unwrapped
};

// One piece of a Path: a drive of horizontal length > 0 with a curvature
// going from `curvature_start` to `curvature_end` along a transition curve
//   κ(s) = κ0 + (κ1 − κ0)(10x³ − 15x⁴ + 6x⁵),  x = s / length
// (constant when κ0 == κ1; heading change (κ0 + κ1) length / 2, as for a
// clothoid, but dκ/ds and d²κ/ds² vanish at both ends), or a point turn in
// place (length 0; a turn by 0 is a stop, Path::Stop()).
class PathPiece {
 public:
  static PathPiece Drive(const Pose2d& start, double length_m, double curvature_start, double curvature_end);
  static PathPiece Turn(const Pose2d& start, double angle_rad);

  bool is_turn() const { return is_turn_; }
  double length() const { return length_; }                 // horizontal [m], 0 for a turn
  double curvature_start() const { return k0_; }            // [1/m], + left
  double curvature_end() const { return k1_; }
  double heading_change() const;                            // [rad]
  const Pose2d& start() const { return start_; }
  Pose2d end() const;

  // Pose at local arc length s. For a drive, s may lie a little outside
  // [0, length()] (the polynomial heading extended smoothly). For a turn the
  // heading after the turn.
  Pose2d At(double s) const;
  double Curvature(double s) const;           // [1/m]
  double CurvatureDerivative(double s) const;  // dκ/ds [1/m²]

 private:
  double Heading(double s) const;
  bool is_turn_ = false;
  double length_ = 0.0, k0_ = 0.0, k1_ = 0.0, turn_ = 0.0;
  Pose2d start_;
  double knot_step_ = 0.0;                  // transitions: knot spacing [m]
  std::vector<Eigen::Vector2d> knots_;      // transitions: positions at i·knot_step_
};

struct WaypointOptions {
  // Radius of the arcs that round each corner of the polyline [m], > 0.
  double min_turn_radius_m = 1.5;
  // Length of each transition curve into and out of a corner arc [m], >= 0;
  // clamped to |deflection| · radius (then the corner has no constant arc).
  double transition_length_m = 0.5;
  void Check() const;  // throws Error naming the field
};

// A path in the ground plane, built piece by piece from a start pose. Each
// builder appends to the end and returns *this; they throw traverse::Error
// for invalid arguments (negative length, zero radius).
class Path {
 public:
  explicit Path(const Eigen::Vector2d& start = Eigen::Vector2d::Zero(), double heading_rad = 0.0);

  // Straight drive of horizontal length [m] (> 0; 0 adds nothing).
  Path& Straight(double length_m);
  // Circular arc of radius [m] (> 0) turning by `turn_rad` (+ left, − right).
  Path& Arc(double radius_m, double turn_rad);
  // Transition curve of horizontal length [m] (> 0) from the current end
  // curvature (0 after a straight, a point turn or at the start) to
  // `end_curvature` [1/m].
  Path& Transition(double length_m, double end_curvature);
  // Transition 0 → ±1/R, arc, transition ±1/R → 0, turning by `turn_rad` in
  // total: curvature-continuous when placed between straights. The
  // transition length is clamped to |turn| · R.
  Path& ArcWithTransitions(double radius_m, double turn_rad, double transition_length_m);
  // Stop and rotate about the rover origin by `angle_rad` (+ left); 0 adds nothing.
  Path& TurnInPlace(double angle_rad);
  // Come to rest here: the drives before and after become separate
  // rest-to-rest moves (with MotionOptions::speed.pause_s between them).
  Path& Stop();
  // Through the given points from the current end: a point turn towards the
  // first point if the current heading does not face it, then straight legs
  // whose corners are rounded by a transition-arc-transition fillet tangent
  // to both legs (the path cuts each corner and does not pass through the
  // interior points). Where a fillet does not fit (its tangent length exceeds
  // half of an adjacent leg, or all of the first / last leg), the rover
  // drives to the corner and turns in place. Ends exactly at the last point,
  // facing along the last leg. Consecutive duplicate points are skipped.
  Path& Waypoints(const std::vector<Eigen::Vector2d>& points, const WaypointOptions& options = {});
  // Appends the pieces of `other` (their shapes, not its start pose),
  // continuing from the current end: concatenation of relative paths.
  Path& Append(const Path& other);
  // The first `length_m` metres of this path (horizontal arc length):
  // pieces up to that length, the last one cut if its curvature is constant
  // (a transition curve is kept whole, so the result may be a little longer).
  Path Truncated(double length_m) const;

  const Pose2d& start() const { return start_; }
  Pose2d end() const;
  double end_curvature() const { return end_curvature_; }
  // Horizontal arc length of all drives [m]; point turns add nothing.
  double Length() const { return length_; }
  // Pose at horizontal arc length s in [0, Length()] (clamped); at the
  // position of a point turn, the heading after it.
  Pose2d At(double s) const;
  const std::vector<PathPiece>& pieces() const { return pieces_; }

 private:
  void AddDrive(double length_m, double k0, double k1);
  Pose2d start_;
  std::vector<PathPiece> pieces_;
  std::vector<double> piece_s_;  // horizontal arc length at the start of each piece
  double length_ = 0.0;
  double end_curvature_ = 0.0;
};

// Convenience constructors.
Path StraightTransect(const Eigen::Vector2d& start, double heading_rad, double length_m);
Path CircularArc(const Eigen::Vector2d& start, double heading_rad, double radius_m, double turn_rad);
// A waypoint path starting at points[0] facing points[1] (at least two
// distinct points; throws Error otherwise).
Path WaypointPath(const std::vector<Eigen::Vector2d>& points, const WaypointOptions& options = {});

struct TargetApproachOptions {
  // Length of each drive step [m], (0, 10].
  double step_length_m = 0.25;
  // Largest heading change between two steps [rad], (0, π]. 10°.
  double max_heading_change_rad = 0.17453292519943295;
  // The approach ends when the rover origin is within this distance of the
  // target [m], >= 0 (a rover stops with its instrument arm at the target).
  double standoff_m = 1.0;
  // Standard deviation of a seeded random error added to each heading
  // command before clamping [rad], >= 0: operator / visual-servo corrections.
  double heading_noise_rad = 0.0;
  // true: each heading change is a point turn in place before the step;
  // false: each step is an arc over the step length that changes the
  // heading (curvature jumps between steps, harmless in stop-and-go).
  bool turn_in_place = true;
  int max_steps = 2000;  // >= 1
  uint64_t seed = 0;
  void Check() const;
};

// A stop-and-go approach to `target`: steps of step_length_m (the last one
// shortened to end at the standoff distance), each preceded by a heading
// change of at most max_heading_change_rad towards the target (bearing
// error plus the seeded noise, clamped). Every step is its own rest-to-rest
// move (Path::Stop() between steps); MotionOptions::speed.pause_s sets the
// dwell at each stop, e.g. for imaging the target.
Path TargetApproachPath(const Pose2d& start, const Eigen::Vector2d& target, const TargetApproachOptions& options);

// A region of loose material where wheels slip more ("sand"): a polygon
// (counter-clockwise or clockwise, >= 3 vertices) or, when `polygon` is
// empty, a disc. The added slip fades in across a band of width edge_m
// centred on the boundary (smoothstep), so slip is continuous in position.
struct SlipZone {
  std::vector<Eigen::Vector2d> polygon;                 // site x, y [m]
  Eigen::Vector2d center = Eigen::Vector2d::Zero();     // disc centre [m]
  double radius_m = 0.0;                                // disc radius [m], > 0 for a disc
  double slip = 0.2;                                    // slip added inside, [0, 0.9]
  double edge_m = 0.5;                                  // width of the fade band [m], >= 0
  // Weight in [0, 1]: 1 well inside, 0.5 on the boundary, 0 well outside.
  double Weight(const Eigen::Vector2d& p) const;
};

// Wheel slip ratio s = 1 − (actual ground travel) / (commanded wheel travel):
// the motion is the actual ground motion, the wheels turn 1 / (1 − s) times
// as far (sensors.h). Slip at a point, with θ the uphill pitch of the rover
// along its heading on the smoothed ground (θ > 0 climbing):
//   s = clamp(base_slip + uphill_slip_per_rad · max(θ, 0)
//             + Σ_zones zone.slip · zone.Weight(p) + turn_slip (in point turns),
//             0, max_slip)
// Typical values: 0.02 on firm soil, 0.1–0.3 in loose sand, rising steeply
// above 15° slopes (MER and MSL experience).
struct SlipModel {
  double base_slip = 0.0;             // [0, 0.9]
  double uphill_slip_per_rad = 0.0;   // [1/rad], >= 0; 0.6 gives 0.1 on a 10° climb
  double turn_slip = 0.0;             // added during point turns (skid-steer scrubbing), [0, 0.9]
  double max_slip = 0.5;              // [0, 0.9]
  std::vector<SlipZone> zones;
  // `uphill_pitch_rad` > 0 when climbing; `turning`: in a point turn.
  double SlipAt(const Eigen::Vector2d& position, double uphill_pitch_rad, bool turning) const;
  void Check() const;
};

struct SpeedProfile {
  // Speed along the ground while cruising [m/s], (0, 5]. MER ~0.05, field rovers 0.1–0.5.
  double cruise_speed_mps = 0.1;
  // Largest acceleration and deceleration [m/s²], (0, 10]. Each rest-to-rest
  // move ramps its speed with a quintic smoothstep 10x³ − 15x⁴ + 6x⁵ over
  // T_a = 1.875 v / a (acceleration and jerk continuous, zero at rest), so a
  // move of length L >= v T_a lasts exactly L / v + T_a; a shorter one peaks
  // at v' = sqrt(L a / 1.875) and lasts 2 · 1.875 v' / a.
  double max_accel_mps2 = 0.05;
  // Point turns: yaw rate [rad/s], (0, 5], and yaw acceleration [rad/s²],
  // (0, 20]; the same ramp shape, applied to the horizontal heading.
  double turn_rate_radps = 0.1;
  double max_turn_accel_radps2 = 0.1;
  // Stop-and-go: split every drive between point turns into equal steps of
  // at most this length [m] (3-D, along the ground); 0 drives continuously.
  double step_length_m = 0.0;
  // Stationary time after every step and every point turn except the last
  // move [s], >= 0.
  double pause_s = 0.0;
  // Stationary time before the first and after the last move [s], >= 0
  // (IMU initial alignment at rest).
  double start_dwell_s = 0.0;
  double end_dwell_s = 0.0;
  // Time-varying speed: while cruising, v = v_c (1 − A sin⁴(π N τ / T_c)),
  // N = max(1, round(T_c / period)) dips over each cruise phase of duration
  // T_c (only when T_c >= period / 2), so speed, acceleration and jerk stay
  // continuous. A = speed_variation in [0, 0.9), period > 0 [s]. The cruise
  // phase then lasts longer by the factor 1 / (1 − 3A / 8).
  double speed_variation = 0.0;
  double speed_variation_period_s = 30.0;
  void Check() const;
};

// How the body rests on the ground.
enum class SuspensionKind {
  // Body z is the normal of the ride ground under the origin (RoverAttitude).
  kGroundNormal,
  // A six-wheel rocker-bogie. On each side the front wheel is at +L/2, the
  // middle at 0 and the rear at −L/2 along the heading (horizontal offsets,
  // the sides at ±T/2 across it); the wheels touch Surface::SmoothHeight
  // below them. The bogie pivot rides at the mean of its two wheels, the
  // rocker joins the front wheel and the bogie pivot, and the body hangs on
  // the two rockers through a differential: body x climbs at the mean of
  // the two rocker angles, and the line joining the two rocker pivots (at the
  // origin's station, a third of the way from the bogie pivot to the front
  // wheel) lies in the body x-y plane. On a plane this is the plane's own
  // attitude (as kGroundNormal); over a trough or a bump the body pitches by
  // the chord its wheels span, not by the slope under its centre.
  kRockerBogie,
};

struct SuspensionOptions {
  SuspensionKind kind = SuspensionKind::kGroundNormal;
  // The origin's height (and the slope used for distance and slip) follows
  // Surface::SmoothHeight averaged over a disc of this radius [m] (the
  // centre and two rings of 8 points), so the body straddles a trough
  // instead of diving into it; 0: the ground under the origin. In [0, 5].
  double footprint_radius_m = 0.0;
  double wheelbase_m = 0.8;  // rocker-bogie L, front to rear axle [m], (0, 10]
  double track_m = 0.6;      // rocker-bogie T, between wheel centre lines [m], (0, 10]
  void Check() const;
};

struct MotionOptions {
  // Height of the rover origin above the smoothed ground, along the vertical [m], [0, 10].
  double body_height_m = 0.0;
  SuspensionOptions suspension;
  // Time of the start of the motion [s since the dataset epoch], finite.
  double start_time_s = 0.0;
  SpeedProfile speed;
  SlipModel slip;
  void Check() const;  // throws Error("MotionOptions", "<field>", ...)
};

// The rotation site_from_rover of a rover with horizontal heading `heading`
// resting on ground of gradient (dz/dx, dz/dy): columns x = (cos h, sin h,
// g·(cos h, sin h)) normalised, z = (−gx, −gy, 1) normalised, y = z × x. On a
// plane sloping by α along the heading the pitch is exactly α (nose up when
// climbing); across it the roll is exactly α.
Eigen::Matrix3d RoverAttitude(double heading_rad, const Eigen::Vector2d& gradient);

// site_from_rover of a rocker-bogie (SuspensionKind::kRockerBogie) with its
// origin above `position` and horizontal heading `heading_rad`, its wheels
// on ground.SmoothHeight.
Eigen::Matrix3d RockerBogieAttitude(const Surface& ground, const Eigen::Vector2d& position, double heading_rad,
                                    const SuspensionOptions& suspension);

struct RoverState {
  double t = 0.0;
  Rigid3d site_from_rover;
  Eigen::Vector3d velocity_in_site = Eigen::Vector3d::Zero();       // of the origin [m/s]
  Eigen::Vector3d acceleration_in_site = Eigen::Vector3d::Zero();   // of the origin [m/s²]
  Eigen::Vector3d angular_velocity_in_rover = Eigen::Vector3d::Zero();      // ω [rad/s]
  Eigen::Vector3d angular_acceleration_in_rover = Eigen::Vector3d::Zero();  // dω/dt [rad/s²]
  double distance = 0.0;  // 3-D distance travelled since the start [m]
  double heading = 0.0;   // horizontal heading [rad], unwrapped
  double slip = 0.0;      // slip ratio (SlipModel) at this time
};

struct MotionPhase {
  enum class Kind { kStationary, kDrive, kTurn };
  Kind kind = Kind::kStationary;
  double t_begin = 0.0, t_end = 0.0;                 // [s]
  double distance_begin = 0.0, distance_end = 0.0;   // 3-D travelled [m]
  double heading_begin = 0.0, heading_end = 0.0;     // [rad]
};

// Ground and wheel-frame motion over a time interval, as wheel odometry sees
// it: both divided by (1 − slip) pointwise when slip is included.
struct WheelTravel {
  double forward_m = 0.0;  // ∫ ground speed / (1 − s) dt [m]
  double yaw_rad = 0.0;    // ∫ ω_z (rover z) / (1 − s) dt [rad]
};

// The rover driving `path` over `surface` with the speed profile; before the
// start and after the end it rests at the first / last pose. Immutable and
// cheap to copy; thread-safe to query. The surface must outlive it.
class Motion {
 public:
  // Throws Error for invalid options or a path leaving the surface bounds.
  Motion(const Surface& surface, const Path& path, const MotionOptions& options = {});

  double StartTime() const;
  double EndTime() const;
  double Duration() const { return EndTime() - StartTime(); }
  // 3-D distance along the ground over the whole motion [m].
  double TotalDistance() const;

  RoverState State(double t) const;
  Rigid3d SiteFromRover(double t) const;
  Eigen::Vector3d AngularVelocity(double t) const;   // rover frame [rad/s]
  Eigen::Vector3d Velocity(double t) const;          // site frame [m/s]
  Eigen::Vector3d Acceleration(double t) const;      // site frame [m/s²]
  double DistanceTravelled(double t) const;          // [m], non-decreasing
  double Slip(double t) const;

  // Earliest time at which DistanceTravelled reaches d (clamped to [0, total]).
  double TimeAtDistance(double d) const;
  // Times at distances 0, spacing, 2·spacing, ... <= TotalDistance() (spacing > 0),
  // e.g. a stereo pair every 0.18 m. In stop-and-go, a frame due at a stop
  // is taken on arrival.
  std::vector<double> TimesAtDistanceSpacing(double spacing_m) const;
  // StartTime() + k / rate for every k with the time <= EndTime() (rate > 0).
  std::vector<double> TimesAtRate(double rate_hz) const;
  // The stationary intervals (dwells and pauses), in time order.
  std::vector<MotionPhase> Stops() const;
  const std::vector<MotionPhase>& Phases() const;
  // site_from_rover at `times` (strictly increasing).
  Trajectory SampleTrajectory(const std::vector<double>& times) const;

  // Forward travel and rotation about rover z between t_a <= t_b, divided
  // pointwise by (1 − slip) if `with_slip`: Gauss-Legendre along the path
  // (exact for constant slip on straights and flat arcs, else ~1e-12).
  WheelTravel WheelTravelBetween(double t_a, double t_b, bool with_slip = true) const;

  const Path& path() const;
  const MotionOptions& options() const;
  const Surface& surface() const;


 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

}  // namespace traverse::sim
