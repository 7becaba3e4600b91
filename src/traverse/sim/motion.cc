#include "traverse/sim/motion.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

#include "traverse/geometry/se3.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/random.h"

namespace traverse::sim {
namespace {

// Steps of the central differences along the path and in point turns
// (motion.h, "Numerical accuracy").
constexpr double kPathStep = 1e-3;   // [m]
constexpr double kTurnStep = 2e-3;   // [rad]
// Cell of the distance-along-the-ground table [m] and the largest heading
// change between two knots of a transition curve [rad].
constexpr double kDistanceCell = 0.05;
constexpr double kMaxKnotTurn = 0.1;
// Sub-interval of the Gauss-Legendre wheel-travel integrals [m] / [rad].
constexpr double kWheelCell = 0.02;
constexpr double kWheelTurnCell = 0.05;

// ----------------------------------------------------------- quadrature

// 8-point Gauss–Legendre nodes and weights on [−1, 1], computed once by
// Newton's method on the Legendre polynomial P8 (exact for degree <= 15).
struct GaussLegendre {
  static constexpr int kN = 8;
  std::array<double, kN> x{}, w{};
};

const GaussLegendre& Gl8() {
  static const GaussLegendre gl = [] {
    GaussLegendre g;
    const int n = GaussLegendre::kN;
    for (int i = 0; i < n; ++i) {
      double x = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5));
      double dp = 0.0;
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = x;
        for (int k = 2; k <= n; ++k) {
          const double p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
          p0 = p1;
          p1 = p2;
        }
        dp = n * (x * p1 - p0) / (x * x - 1.0);
        const double dx = p1 / dp;
        x -= dx;
        if (std::abs(dx) < 1e-16) break;
      }
      double p0 = 1.0, p1 = x;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (x * p1 - p0) / (x * x - 1.0);
      g.x[i] = x;
      g.w[i] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
    return g;
  }();
  return gl;
}

// ∫_a^b f with the 8-point rule (one panel).
template <typename T, typename F>
T Integrate(double a, double b, F&& f, T zero) {
  const GaussLegendre& gl = Gl8();
  const double m = 0.5 * (a + b), h = 0.5 * (b - a);
  T sum = zero;
  for (int i = 0; i < GaussLegendre::kN; ++i) sum += gl.w[i] * f(m + h * gl.x[i]);
  return h * sum;
}

double Sinc(double x) {
  if (std::abs(x) < 1e-4) {
    const double x2 = x * x;
    return 1.0 - x2 / 6.0 + x2 * x2 / 120.0;
  }
  return std::sin(x) / x;
}

double WrapPi(double a) {
  a = std::remainder(a, 2.0 * std::numbers::pi);
  return a;
}

double Smoothstep01(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

// 4th-order central differences from samples at u = −2δ, −δ, δ, 2δ (f(0) given).
template <typename T>
T FirstDerivative(const T& fm2, const T& fm1, const T& fp1, const T& fp2, double delta) {
  return (8.0 * (fp1 - fm1) - (fp2 - fm2)) / (12.0 * delta);
}
template <typename T>
T SecondDerivative(const T& fm2, const T& fm1, const T& f0, const T& fp1, const T& fp2, double delta) {
  return (16.0 * (fp1 + fm1) - (fp2 + fm2) - 30.0 * f0) / (12.0 * delta * delta);
}

// Body-frame rate Ω and its derivative of a rotation curve R(u) at u = 0
// from samples at u = jδ: with φ(u) = Log(R(0)ᵀ R(u)), Ω = φ'(0) and
// dΩ/du = φ''(0) (the right Jacobian's first-order term is −½ φ'×φ' = 0).
void RotationRates(const std::array<Eigen::Matrix3d, 5>& r, double delta, Eigen::Vector3d* omega,
                   Eigen::Vector3d* domega) {
  std::array<Eigen::Vector3d, 5> phi;
  for (int j = 0; j < 5; ++j) {
    phi[j] = j == 2 ? Eigen::Vector3d::Zero()
                    : LogSO3(Eigen::Quaterniond(Eigen::Matrix3d(r[2].transpose() * r[j])));
  }
  *omega = FirstDerivative(phi[0], phi[1], phi[3], phi[4], delta);
  *domega = SecondDerivative(phi[0], phi[1], phi[2], phi[3], phi[4], delta);
}

void CheckFinite(const char* owner, const char* field, double v) {
  if (!std::isfinite(v)) throw Error(owner, field, fmt::format("a finite number, got {}", v));
}
void CheckRange(const char* owner, const char* field, double v, double lo, double hi, const char* unit,
                bool lo_open = false) {
  const bool ok = std::isfinite(v) && (lo_open ? v > lo : v >= lo) && v <= hi;
  if (!ok) {
    throw Error(owner, field, fmt::format("{} in {}{}, {}] {}, got {}", "a value", lo_open ? "(" : "[", lo, hi, unit, v));
  }
}

// ------------------------------------------------------------ profile

// Quintic smoothstep S (the speed shape of a ramp), its integral I and derivative.
double RampS(double x) { return x * x * x * (10.0 + x * (-15.0 + 6.0 * x)); }
double RampI(double x) { return x * x * x * x * (2.5 + x * (-3.0 + x)); }
double RampDS(double x) { return 30.0 * x * x * (1.0 - x) * (1.0 - x); }
constexpr double kRampPeak = 1.875;  // max S' = S'(1/2)

// A rest-to-rest move over `length` (metres or radians), motion.h SpeedProfile.
class RestToRest {
 public:
  RestToRest() = default;
  RestToRest(double length, double v_max, double a_max, double variation, double period) : length_(length) {
    if (length <= 0.0) return;
    ta_ = kRampPeak * v_max / a_max;
    if (length >= v_max * ta_) {
      vp_ = v_max;
      lc_ = length - v_max * ta_;
      tc_ = lc_ / vp_;
      if (variation > 0.0 && lc_ > 0.0) {
        const double tc = lc_ / (vp_ * (1.0 - 0.375 * variation));
        if (tc >= 0.5 * period) {
          variation_ = variation;
          tc_ = tc;
          cycles_ = std::max(1.0, std::round(tc / period));
        }
      }
    } else {
      vp_ = std::sqrt(length * a_max / kRampPeak);
      ta_ = kRampPeak * vp_ / a_max;
    }
  }

  double duration() const { return 2.0 * ta_ + tc_; }
  double length() const { return length_; }

  // Distance, speed and acceleration at time tau after the start (clamped).
  void Eval(double tau, double* d, double* v, double* a) const {
    if (length_ <= 0.0) {
      *d = *v = *a = 0.0;
      return;
    }
    tau = std::clamp(tau, 0.0, duration());
    const double d_ramp = 0.5 * vp_ * ta_;
    if (tau < ta_) {
      const double x = tau / ta_;
      *d = vp_ * ta_ * RampI(x);
      *v = vp_ * RampS(x);
      *a = vp_ / ta_ * RampDS(x);
    } else if (tau < ta_ + tc_) {
      const double u = tau - ta_;
      if (variation_ > 0.0) {
        // v = vp (1 − A sin⁴θ), θ = π N u / T_c; ∫ sin⁴ = 3θ/8 − sin 2θ / 4 + sin 4θ / 32.
        const double k = std::numbers::pi * cycles_ / tc_, th = k * u;
        const double s = std::sin(th), c = std::cos(th);
        *d = d_ramp + vp_ * (u - variation_ / k * (0.375 * th - 0.25 * std::sin(2.0 * th) + std::sin(4.0 * th) / 32.0));
        *v = vp_ * (1.0 - variation_ * s * s * s * s);
        *a = -vp_ * variation_ * 4.0 * k * s * s * s * c;
      } else {
        *d = d_ramp + vp_ * u;
        *v = vp_;
        *a = 0.0;
      }
    } else {
      const double x = 1.0 - (tau - ta_ - tc_) / ta_;
      *d = d_ramp + lc_ + vp_ * ta_ * (0.5 - RampI(x));
      *v = vp_ * RampS(x);
      *a = -vp_ / ta_ * RampDS(x);
    }
  }

  double Distance(double tau) const {
    double d, v, a;
    Eval(tau, &d, &v, &a);
    return d;
  }

  // The time at which the distance reaches d (unique inside the move: the
  // speed is positive between the ends). Safeguarded Newton.
  double TimeAt(double d) const {
    if (length_ <= 0.0 || d <= 0.0) return 0.0;
    if (d >= length_) return duration();
    double lo = 0.0, hi = duration(), tau = duration() * d / length_;
    for (int it = 0; it < 200; ++it) {
      double f, v, a;
      Eval(tau, &f, &v, &a);
      f -= d;
      if (f == 0.0) return tau;
      (f < 0.0 ? lo : hi) = tau;
      double next = v > 0.0 ? tau - f / v : 0.5 * (lo + hi);
      if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
      if (std::abs(next - tau) <= 1e-15 * (1.0 + duration())) return next;
      tau = next;
    }
    return tau;
  }

 private:
  double length_ = 0.0;
  double vp_ = 0.0, ta_ = 0.0, tc_ = 0.0, lc_ = 0.0;
  double variation_ = 0.0, cycles_ = 0.0;
};

}  // namespace

// ------------------------------------------------------------- PathPiece

PathPiece PathPiece::Drive(const Pose2d& start, double length_m, double curvature_start, double curvature_end) {
  TRV_CHECK(std::isfinite(length_m) && length_m > 0.0) << "drive length " << length_m;
  TRV_CHECK(std::isfinite(curvature_start) && std::isfinite(curvature_end));
  PathPiece p;
  p.length_ = length_m;
  p.k0_ = curvature_start;
  p.k1_ = curvature_end;
  p.start_ = start;
  if (p.k0_ != p.k1_) {
    const double kmax = std::max(std::abs(p.k0_), std::abs(p.k1_));
    const double step = std::min({length_m, kMaxKnotTurn / kmax, 1.0});
    const int n = std::max(1, static_cast<int>(std::ceil(length_m / step - 1e-12)));
    p.knot_step_ = length_m / n;
    p.knots_.resize(n + 1);
    p.knots_[0] = start.position;
    for (int i = 1; i <= n; ++i) {
      const double a = (i - 1) * p.knot_step_, b = i * p.knot_step_;
      p.knots_[i] = p.knots_[i - 1] + Integrate(a, b, [&](double s) {
                      const double h = p.Heading(s);
                      return Eigen::Vector2d(std::cos(h), std::sin(h));
                    }, Eigen::Vector2d(Eigen::Vector2d::Zero()));
    }
  }
  return p;
}

PathPiece PathPiece::Turn(const Pose2d& start, double angle_rad) {
  TRV_CHECK(std::isfinite(angle_rad));
  PathPiece p;
  p.is_turn_ = true;
  p.turn_ = angle_rad;
  p.start_ = start;
  return p;
}

double PathPiece::Heading(double s) const {
  if (is_turn_) return start_.heading + turn_;
  const double x = s / length_;
  // ∫ (10x³ − 15x⁴ + 6x⁵) = x⁴ (2.5 − 3x + x²)
  return start_.heading + k0_ * s + (k1_ - k0_) * length_ * x * x * x * x * (2.5 + x * (-3.0 + x));
}

double PathPiece::heading_change() const {
  return is_turn_ ? turn_ : k0_ * length_ + 0.5 * (k1_ - k0_) * length_;
}

Pose2d PathPiece::end() const { return At(length_); }

Pose2d PathPiece::At(double s) const {
  if (is_turn_) return {start_.position, start_.heading + turn_};
  Pose2d p;
  p.heading = Heading(s);
  if (k0_ == k1_) {
    // Chord of the arc: exact, and stable as κ → 0.
    const double half = 0.5 * k0_ * s;
    const double mid = start_.heading + half;
    p.position = start_.position + s * Sinc(half) * Eigen::Vector2d(std::cos(mid), std::sin(mid));
  } else {
    const int n = static_cast<int>(knots_.size()) - 1;
    const int i = std::clamp(static_cast<int>(std::floor(s / knot_step_)), 0, n);
    const double a = i * knot_step_;
    p.position = knots_[i] + Integrate(a, s, [&](double u) {
                   const double h = Heading(u);
                   return Eigen::Vector2d(std::cos(h), std::sin(h));
                 }, Eigen::Vector2d(Eigen::Vector2d::Zero()));
  }
  return p;
}

double PathPiece::Curvature(double s) const {
  if (is_turn_) return 0.0;
  const double x = s / length_;
  return k0_ + (k1_ - k0_) * x * x * x * (10.0 + x * (-15.0 + 6.0 * x));
}

double PathPiece::CurvatureDerivative(double s) const {
  if (is_turn_) return 0.0;
  const double x = s / length_;
  return (k1_ - k0_) * 30.0 * x * x * (1.0 - x) * (1.0 - x) / length_;
}

// ------------------------------------------------------------------- Path

void WaypointOptions::Check() const {
  CheckRange("WaypointOptions", "min_turn_radius_m", min_turn_radius_m, 0.0, 1e6, "m", true);
  CheckRange("WaypointOptions", "transition_length_m", transition_length_m, 0.0, 1e6, "m");
}

Path::Path(const Eigen::Vector2d& start, double heading_rad) : start_{start, heading_rad} {
  if (!start.allFinite()) throw Error("Path", "start", "a finite position");
  CheckFinite("Path", "heading_rad", heading_rad);
}

Pose2d Path::end() const { return pieces_.empty() ? start_ : pieces_.back().end(); }

void Path::AddDrive(double length_m, double k0, double k1) {
  pieces_.push_back(PathPiece::Drive(end(), length_m, k0, k1));
  piece_s_.push_back(length_);
  length_ += length_m;
  end_curvature_ = k1;
}

Path& Path::Straight(double length_m) {
  CheckRange("Path", "Straight length_m", length_m, 0.0, 1e7, "m");
  if (length_m > 0.0) AddDrive(length_m, 0.0, 0.0);
  return *this;
}

Path& Path::Arc(double radius_m, double turn_rad) {
  CheckRange("Path", "Arc radius_m", radius_m, 0.0, 1e7, "m", true);
  CheckFinite("Path", "Arc turn_rad", turn_rad);
  if (turn_rad == 0.0) return *this;
  const double k = std::copysign(1.0 / radius_m, turn_rad);
  AddDrive(std::abs(turn_rad) * radius_m, k, k);
  return *this;
}

Path& Path::Transition(double length_m, double end_curvature) {
  CheckRange("Path", "Transition length_m", length_m, 0.0, 1e7, "m", true);
  CheckFinite("Path", "Transition end_curvature", end_curvature);
  AddDrive(length_m, end_curvature_, end_curvature);
  return *this;
}

Path& Path::ArcWithTransitions(double radius_m, double turn_rad, double transition_length_m) {
  CheckRange("Path", "ArcWithTransitions radius_m", radius_m, 0.0, 1e7, "m", true);
  CheckFinite("Path", "ArcWithTransitions turn_rad", turn_rad);
  CheckRange("Path", "ArcWithTransitions transition_length_m", transition_length_m, 0.0, 1e7, "m");
  if (turn_rad == 0.0) return *this;
  const double k = std::copysign(1.0 / radius_m, turn_rad);
  const double lt = std::min(transition_length_m, std::abs(turn_rad) * radius_m);
  // Each transition turns by lt / (2R); the arc turns by the rest.
  const double arc_length = std::abs(turn_rad) * radius_m - lt;
  if (lt > 0.0) AddDrive(lt, 0.0, k);
  if (arc_length > 1e-12 * radius_m) AddDrive(arc_length, k, k);
  if (lt > 0.0) AddDrive(lt, k, 0.0);
  return *this;
}

Path& Path::TurnInPlace(double angle_rad) {
  CheckFinite("Path", "TurnInPlace angle_rad", angle_rad);
  if (angle_rad == 0.0) return *this;
  pieces_.push_back(PathPiece::Turn(end(), angle_rad));
  piece_s_.push_back(length_);
  end_curvature_ = 0.0;
  return *this;
}

Path& Path::Stop() {
  pieces_.push_back(PathPiece::Turn(end(), 0.0));
  piece_s_.push_back(length_);
  end_curvature_ = 0.0;
  return *this;
}

namespace {

// Distance from a corner vertex to where a symmetric transition-arc-
// transition fillet of total deflection `deflection` (in (0, π)) leaves
// the incoming leg; infinite when the legs nearly reverse.
double FilletTangentLength(double radius, double transition, double deflection) {
  if (deflection > std::numbers::pi - 1e-6) return std::numeric_limits<double>::infinity();
  Path p;
  p.ArcWithTransitions(radius, deflection, transition);
  const Eigen::Vector2d e = p.end().position;
  return e.x() - e.y() * std::cos(deflection) / std::sin(deflection);
}

}  // namespace

Path& Path::Waypoints(const std::vector<Eigen::Vector2d>& points, const WaypointOptions& options) {
  options.Check();
  std::vector<Eigen::Vector2d> pts{end().position};
  for (size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) throw Error("Path", fmt::format("Waypoints point {}", i), "finite coordinates");
    if ((points[i] - pts.back()).norm() > 1e-9) pts.push_back(points[i]);
  }
  const int n = static_cast<int>(pts.size());
  if (n < 2) return *this;
  const int num_legs = n - 1;
  std::vector<double> leg_length(num_legs), bearing(num_legs);
  for (int i = 0; i < num_legs; ++i) {
    const Eigen::Vector2d d = pts[i + 1] - pts[i];
    leg_length[i] = d.norm();
    bearing[i] = std::atan2(d.y(), d.x());
  }
  // Corner i (1 .. n−2) joins leg i−1 and leg i.
  std::vector<double> deflection(n, 0.0), tangent(n, 0.0);
  std::vector<bool> fillet(n, false);
  for (int i = 1; i + 1 < n; ++i) {
    deflection[i] = WrapPi(bearing[i] - bearing[i - 1]);
    if (std::abs(deflection[i]) < 1e-12) continue;
    const double t = FilletTangentLength(options.min_turn_radius_m, options.transition_length_m,
                                         std::abs(deflection[i]));
    const double room_in = i == 1 ? leg_length[0] : 0.5 * leg_length[i - 1];
    const double room_out = i + 1 == n - 1 ? leg_length[i] : 0.5 * leg_length[i];
    if (t <= room_in && t <= room_out) {
      fillet[i] = true;
      tangent[i] = t;
    }
  }
  const double d0 = WrapPi(bearing[0] - end().heading);
  if (std::abs(d0) > 1e-12) TurnInPlace(d0);
  for (int i = 0; i < num_legs; ++i) {
    // Drive along leg i to where the next corner's fillet starts (or to the
    // corner / the last point), measured from where the path really is, so
    // rounding never accumulates along the legs.
    const Eigen::Vector2d dir(std::cos(bearing[i]), std::sin(bearing[i]));
    const Eigen::Vector2d stop = pts[i + 1] - tangent[i + 1] * dir;
    const double straight = (stop - end().position).dot(dir);
    if (straight > 1e-12) Straight(straight);
    const int c = i + 1;
    if (c < n - 1 && std::abs(deflection[c]) >= 1e-12) {
      if (fillet[c]) {
        ArcWithTransitions(options.min_turn_radius_m, deflection[c], options.transition_length_m);
      } else {
        TurnInPlace(deflection[c]);
      }
    }
  }
  return *this;
}

Path& Path::Append(const Path& other) {
  for (const PathPiece& piece : other.pieces_) {
    if (piece.is_turn()) {
      piece.heading_change() == 0.0 ? Stop() : TurnInPlace(piece.heading_change());
    } else {
      AddDrive(piece.length(), piece.curvature_start(), piece.curvature_end());
    }
  }
  return *this;
}

Path Path::Truncated(double length_m) const {
  CheckRange("Path", "Truncated length_m", length_m, 0.0, 1e12, "m");
  Path out(start_.position, start_.heading);
  for (const PathPiece& piece : pieces_) {
    if (out.length_ >= length_m) break;
    if (piece.is_turn()) {
      piece.heading_change() == 0.0 ? out.Stop() : out.TurnInPlace(piece.heading_change());
      continue;
    }
    const double remaining = length_m - out.length_;
    // A constant-curvature piece is cut where the length runs out; a
    // transition is kept whole (its shape depends on its length).
    const bool cut = remaining < piece.length() && piece.curvature_start() == piece.curvature_end();
    out.AddDrive(cut ? remaining : piece.length(), piece.curvature_start(), piece.curvature_end());
  }
  return out;
}

Pose2d Path::At(double s) const {
  if (pieces_.empty()) return start_;
  s = std::clamp(s, 0.0, length_);
  const auto it = std::upper_bound(piece_s_.begin(), piece_s_.end(), s);
  const size_t i = static_cast<size_t>(std::max<std::ptrdiff_t>(0, it - piece_s_.begin() - 1));
  return pieces_[i].At(s - piece_s_[i]);
}

Path StraightTransect(const Eigen::Vector2d& start, double heading_rad, double length_m) {
  Path p(start, heading_rad);
  p.Straight(length_m);
  return p;
}

Path CircularArc(const Eigen::Vector2d& start, double heading_rad, double radius_m, double turn_rad) {
  Path p(start, heading_rad);
  p.Arc(radius_m, turn_rad);
  return p;
}

Path WaypointPath(const std::vector<Eigen::Vector2d>& points, const WaypointOptions& options) {
  if (points.size() < 2 || (points[1] - points[0]).norm() <= 1e-9) {
    throw Error("WaypointPath", "points", "at least two points, the first two distinct");
  }
  const Eigen::Vector2d d = points[1] - points[0];
  Path p(points[0], std::atan2(d.y(), d.x()));
  p.Waypoints(std::vector<Eigen::Vector2d>(points.begin() + 1, points.end()), options);
  return p;
}

void TargetApproachOptions::Check() const {
  CheckRange("TargetApproachOptions", "step_length_m", step_length_m, 0.0, 10.0, "m", true);
  CheckRange("TargetApproachOptions", "max_heading_change_rad", max_heading_change_rad, 0.0, std::numbers::pi, "rad",
             true);
  CheckRange("TargetApproachOptions", "standoff_m", standoff_m, 0.0, 1e6, "m");
  CheckRange("TargetApproachOptions", "heading_noise_rad", heading_noise_rad, 0.0, std::numbers::pi, "rad");
  if (max_steps < 1) throw Error("TargetApproachOptions", "max_steps", fmt::format(">= 1, got {}", max_steps));
}

Path TargetApproachPath(const Pose2d& start, const Eigen::Vector2d& target, const TargetApproachOptions& options) {
  options.Check();
  if (!target.allFinite()) throw Error("TargetApproachPath", "target", "finite coordinates");
  Path path(start.position, start.heading);
  Rng noise(StreamSeed(options.seed, 0));
  for (int step = 0; step < options.max_steps; ++step) {
    const Pose2d pose = path.end();
    const Eigen::Vector2d to = target - pose.position;
    const double dist = to.norm();
    const double len = std::min(options.step_length_m, dist - options.standoff_m);
    if (len < 1e-6) break;
    double turn = WrapPi(std::atan2(to.y(), to.x()) - pose.heading);
    if (options.heading_noise_rad > 0.0) turn += options.heading_noise_rad * noise.Normal();
    turn = std::clamp(turn, -options.max_heading_change_rad, options.max_heading_change_rad);
    if (std::abs(turn) < 1e-12) turn = 0.0;
    if (step > 0) path.Stop();
    if (options.turn_in_place) {
      path.TurnInPlace(turn).Straight(len);
    } else if (turn == 0.0) {
      path.Straight(len);
    } else {
      path.Arc(len / std::abs(turn), turn);
    }
  }
  return path;
}

// ----------------------------------------------------------------- slip

double SlipZone::Weight(const Eigen::Vector2d& p) const {
  double signed_distance;  // negative inside
  if (polygon.empty()) {
    signed_distance = (p - center).norm() - radius_m;
  } else {
    bool inside = false;
    double best = std::numeric_limits<double>::infinity();
    const size_t n = polygon.size();
    for (size_t i = 0, j = n - 1; i < n; j = i++) {
      const Eigen::Vector2d& a = polygon[j];
      const Eigen::Vector2d& b = polygon[i];
      if ((b.y() > p.y()) != (a.y() > p.y()) &&
          p.x() < (a.x() - b.x()) * (p.y() - b.y()) / (a.y() - b.y()) + b.x()) {
        inside = !inside;
      }
      const Eigen::Vector2d ab = a - b;
      const double len2 = ab.squaredNorm();
      const double u = len2 > 0.0 ? std::clamp((p - b).dot(ab) / len2, 0.0, 1.0) : 0.0;
      best = std::min(best, (p - (b + u * ab)).norm());
    }
    signed_distance = inside ? -best : best;
  }
  if (edge_m <= 0.0) return signed_distance <= 0.0 ? 1.0 : 0.0;
  return Smoothstep01(0.5 - signed_distance / edge_m);
}

double SlipModel::SlipAt(const Eigen::Vector2d& position, double uphill_pitch_rad, bool turning) const {
  double s = base_slip + uphill_slip_per_rad * std::max(uphill_pitch_rad, 0.0);
  for (const SlipZone& zone : zones) s += zone.slip * zone.Weight(position);
  if (turning) s += turn_slip;
  return std::clamp(s, 0.0, max_slip);
}

void SlipModel::Check() const {
  CheckRange("SlipModel", "base_slip", base_slip, 0.0, 0.9, "");
  CheckRange("SlipModel", "uphill_slip_per_rad", uphill_slip_per_rad, 0.0, 100.0, "1/rad");
  CheckRange("SlipModel", "turn_slip", turn_slip, 0.0, 0.9, "");
  CheckRange("SlipModel", "max_slip", max_slip, 0.0, 0.9, "");
  for (size_t i = 0; i < zones.size(); ++i) {
    const SlipZone& z = zones[i];
    const std::string name = fmt::format("zones[{}]", i);
    if (!z.polygon.empty()) {
      if (z.polygon.size() < 3) throw Error("SlipModel", name + ".polygon", "at least 3 vertices");
      for (const auto& v : z.polygon) {
        if (!v.allFinite()) throw Error("SlipModel", name + ".polygon", "finite vertices");
      }
    } else {
      if (!z.center.allFinite()) throw Error("SlipModel", name + ".center", "finite coordinates");
      CheckRange("SlipModel", (name + ".radius_m").c_str(), z.radius_m, 0.0, 1e7, "m", true);
    }
    CheckRange("SlipModel", (name + ".slip").c_str(), z.slip, 0.0, 0.9, "");
    CheckRange("SlipModel", (name + ".edge_m").c_str(), z.edge_m, 0.0, 1e6, "m");
  }
}

void SpeedProfile::Check() const {
  CheckRange("MotionOptions", "speed.cruise_speed_mps", cruise_speed_mps, 0.0, 5.0, "m/s", true);
  CheckRange("MotionOptions", "speed.max_accel_mps2", max_accel_mps2, 0.0, 10.0, "m/s²", true);
  CheckRange("MotionOptions", "speed.turn_rate_radps", turn_rate_radps, 0.0, 5.0, "rad/s", true);
  CheckRange("MotionOptions", "speed.max_turn_accel_radps2", max_turn_accel_radps2, 0.0, 20.0, "rad/s²", true);
  CheckRange("MotionOptions", "speed.step_length_m", step_length_m, 0.0, 1e6, "m");
  CheckRange("MotionOptions", "speed.pause_s", pause_s, 0.0, 1e7, "s");
  CheckRange("MotionOptions", "speed.start_dwell_s", start_dwell_s, 0.0, 1e7, "s");
  CheckRange("MotionOptions", "speed.end_dwell_s", end_dwell_s, 0.0, 1e7, "s");
  if (!(std::isfinite(speed_variation) && speed_variation >= 0.0 && speed_variation < 0.9)) {
    throw Error("MotionOptions", "speed.speed_variation", fmt::format("a fraction in [0, 0.9), got {}", speed_variation));
  }
  CheckRange("MotionOptions", "speed.speed_variation_period_s", speed_variation_period_s, 0.0, 1e7, "s", true);
}

void SuspensionOptions::Check() const {
  if (kind != SuspensionKind::kGroundNormal && kind != SuspensionKind::kRockerBogie) {
    throw Error("MotionOptions", "suspension.kind", "ground-normal or rocker-bogie");
  }
  CheckRange("MotionOptions", "suspension.footprint_radius_m", footprint_radius_m, 0.0, 5.0, "m");
  CheckRange("MotionOptions", "suspension.wheelbase_m", wheelbase_m, 0.0, 10.0, "m", true);
  CheckRange("MotionOptions", "suspension.track_m", track_m, 0.0, 10.0, "m", true);
}

void MotionOptions::Check() const {
  CheckRange("MotionOptions", "body_height_m", body_height_m, 0.0, 10.0, "m");
  suspension.Check();
  CheckFinite("MotionOptions", "start_time_s", start_time_s);
  speed.Check();
  slip.Check();
}

Eigen::Matrix3d RoverAttitude(double heading_rad, const Eigen::Vector2d& gradient) {
  const double c = std::cos(heading_rad), s = std::sin(heading_rad);
  const Eigen::Vector3d x = Eigen::Vector3d(c, s, gradient.x() * c + gradient.y() * s).normalized();
  const Eigen::Vector3d z = Eigen::Vector3d(-gradient.x(), -gradient.y(), 1.0).normalized();
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = z.cross(x);
  r.col(2) = z;
  return r;
}

Eigen::Matrix3d RockerBogieAttitude(const Surface& ground, const Eigen::Vector2d& position, double heading_rad,
                                    const SuspensionOptions& suspension) {
  const double c = std::cos(heading_rad), s = std::sin(heading_rad);
  const Eigen::Vector2d forward(c, s), left(-s, c);
  const double half_l = 0.5 * suspension.wheelbase_m, half_t = 0.5 * suspension.track_m;
  // Per side: rocker angle (as a slope) and the height of its pivot.
  double slope[2], pivot[2];
  for (int side = 0; side < 2; ++side) {
    const Eigen::Vector2d q = position + (side == 0 ? half_t : -half_t) * left;
    const Eigen::Vector2d f = q + half_l * forward, r = q - half_l * forward;
    const double z_front = ground.SmoothHeight(f.x(), f.y());
    const double z_bogie = 0.5 * (ground.SmoothHeight(q.x(), q.y()) + ground.SmoothHeight(r.x(), r.y()));
    // Bogie pivot at −L/4, front wheel at +L/2: the rocker spans 3L/4 and its
    // pivot (at 0) is a third of the way from the bogie pivot.
    slope[side] = (z_front - z_bogie) / (1.5 * half_l);
    pivot[side] = z_bogie + slope[side] * 0.5 * half_l;
  }
  const double climb = 0.5 * (slope[0] + slope[1]);  // differential: the mean rocker slope
  const Eigen::Vector3d x = Eigen::Vector3d(c, s, climb).normalized();
  const Eigen::Vector3d across(left.x() * 2.0 * half_t, left.y() * 2.0 * half_t, pivot[0] - pivot[1]);
  const Eigen::Vector3d z = x.cross(across).normalized();
  Eigen::Matrix3d rot;
  rot.col(0) = x;
  rot.col(1) = z.cross(x);
  rot.col(2) = z;
  return rot;
}

// ------------------------------------------------------------------ Motion

namespace {

// The ground as the rover's body rides on it: SmoothHeight averaged over
// the footprint (a disc: the centre and two rings of 8 points). An average
// of C¹ functions with fixed weights stays C¹, so IMU data stay well
// defined. Everything else is the base surface's.
class FootprintGround : public Surface {
 public:
  FootprintGround(const Surface& base, double radius_m) : base_(base) {
    offsets_.push_back({Eigen::Vector2d::Zero(), 1.0});
    for (int ring = 1; ring <= 2; ++ring) {
      for (int k = 0; k < 8; ++k) {
        const double a = (k + 0.5 * (ring - 1)) * std::numbers::pi / 4.0;
        offsets_.push_back({0.5 * ring * radius_m * Eigen::Vector2d(std::cos(a), std::sin(a)), ring == 1 ? 1.0 : 0.5});
      }
    }
    double total = 0.0;
    for (const auto& o : offsets_) total += o.second;
    for (auto& o : offsets_) o.second /= total;
  }
  Bounds2d bounds() const override { return base_.bounds(); }
  double Height(double x, double y) const override { return base_.Height(x, y); }
  double SmoothHeight(double x, double y) const override {
    double z = 0.0;
    for (const auto& [d, w] : offsets_) z += w * base_.SmoothHeight(x + d.x(), y + d.y());
    return z;
  }
  Eigen::Vector2d SmoothGradient(double x, double y) const override {
    Eigen::Vector2d g = Eigen::Vector2d::Zero();
    for (const auto& [d, w] : offsets_) g += w * base_.SmoothGradient(x + d.x(), y + d.y());
    return g;
  }
  double Albedo(double x, double y) const override { return base_.Albedo(x, y); }

 private:
  const Surface& base_;
  std::vector<std::pair<Eigen::Vector2d, double>> offsets_;
};

// Where the body rides (`ride`: height, slope) and how it is tilted.
struct Stance {
  const Surface* ride = nullptr;    // the footprint-averaged ground, or the surface itself
  const Surface* ground = nullptr;  // the surface the wheels touch
  SuspensionOptions suspension;

  Eigen::Matrix3d Attitude(const Eigen::Vector2d& position, double heading, const Eigen::Vector2d& ride_gradient) const {
    if (suspension.kind == SuspensionKind::kRockerBogie) {
      return RockerBogieAttitude(*ground, position, heading, suspension);
    }
    return RoverAttitude(heading, ride_gradient);
  }
};

// Pose, its derivatives along a curve parameter u (path arc length or
// heading) and what the speed profile needs.
struct CurveGeometry {
  Eigen::Vector2d position2 = Eigen::Vector2d::Zero();
  double heading = 0.0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();    // rover origin in site
  Eigen::Vector3d dp = Eigen::Vector3d::Zero();   // dP/du
  Eigen::Vector3d ddp = Eigen::Vector3d::Zero();  // d²P/du²
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();  // site_from_rover
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();   // rover-frame rate per unit u
  Eigen::Vector3d domega = Eigen::Vector3d::Zero();  // its derivative per unit u
  double slope = 0.0;        // W = ∇h · (cos h, sin h): tangent of the uphill pitch
  double dd = 1.0, ddd = 0.0;  // dD/du, d²D/du² (3-D distance), drives only
};

// A run of drive pieces between point turns, parametrised by leg-local
// horizontal arc length σ, with the 3-D distance D(σ) tabulated.
class Leg {
 public:
  Leg(const Stance& stance, double body_height, std::vector<PathPiece> pieces)
      : surface_(stance.ride), stance_(&stance), body_height_(body_height), pieces_(std::move(pieces)) {
    s0_.reserve(pieces_.size());
    for (const PathPiece& p : pieces_) {
      s0_.push_back(length_);
      length_ += p.length();
    }
    const int cells = std::max(1, static_cast<int>(std::ceil(length_ / kDistanceCell)));
    cell_ = length_ / cells;
    cum_d_.resize(cells + 1);
    cum_d_[0] = 0.0;
    const Bounds2d b = surface_->bounds();
    for (int i = 0; i <= cells; ++i) {
      const Eigen::Vector2d q = At(i * cell_).position;
      if (!b.Contains(q.x(), q.y())) {
        throw Error("Path", "position",
                    fmt::format("a path inside the surface bounds x [{}, {}], y [{}, {}]; it reaches ({:.3f}, {:.3f})",
                                b.x_min, b.x_max, b.y_min, b.y_max, q.x(), q.y()));
      }
      if (i > 0) {
        cum_d_[i] = cum_d_[i - 1] + Integrate((i - 1) * cell_, i * cell_, [&](double s) { return DistanceRate(s); }, 0.0);
      }
    }
  }

  double sigma_length() const { return length_; }
  double distance_length() const { return cum_d_.back(); }

  Pose2d At(double sigma) const {
    const size_t i = Piece(sigma);
    return pieces_[i].At(sigma - s0_[i]);
  }
  double Curvature(double sigma) const {
    const size_t i = Piece(sigma);
    return pieces_[i].Curvature(sigma - s0_[i]);
  }

  double DistanceRate(double sigma) const {
    const Pose2d q = At(sigma);
    const Eigen::Vector2d g = surface_->SmoothGradient(q.position.x(), q.position.y());
    const double w = g.x() * std::cos(q.heading) + g.y() * std::sin(q.heading);
    return std::sqrt(1.0 + w * w);
  }

  double Distance(double sigma) const {
    const int n = static_cast<int>(cum_d_.size()) - 1;
    const int i = std::clamp(static_cast<int>(std::floor(sigma / cell_)), 0, n);
    return cum_d_[i] + Integrate(i * cell_, sigma, [&](double s) { return DistanceRate(s); }, 0.0);
  }

  // σ at which D(σ) = d, by Newton from the table (D' >= 1, smooth).
  double SigmaAtDistance(double d) const {
    d = std::clamp(d, 0.0, distance_length());
    const auto it = std::upper_bound(cum_d_.begin(), cum_d_.end(), d);
    const int n = static_cast<int>(cum_d_.size()) - 1;
    const int i = std::clamp(static_cast<int>(it - cum_d_.begin()) - 1, 0, n - 1);
    const double span = cum_d_[i + 1] - cum_d_[i];
    double sigma = i * cell_ + (span > 0.0 ? (d - cum_d_[i]) / span * cell_ : 0.0);
    // Newton converges quadratically: once a step is below 1e-7 m the next
    // would be below ~|D''| 1e-14 / 2, so it is not taken.
    for (int iter = 0; iter < 30; ++iter) {
      const double step = (Distance(sigma) - d) / DistanceRate(sigma);
      sigma -= step;
      if (std::abs(step) < 1e-7) break;
    }
    return sigma;
  }

  // The differences are taken on the smooth extension of the piece that
  // holds σ, never across a junction of pieces, so a jump of a curvature
  // derivative at a junction is not blurred: each side is exact.
  CurveGeometry Geometry(double sigma) const {
    std::array<Eigen::Matrix3d, 5> r;
    std::array<double, 5> w{};
    CurveGeometry geo;
    const size_t piece = Piece(sigma);
    const double local = sigma - s0_[piece];
    for (int j = 0; j < 5; ++j) {
      const Pose2d q = pieces_[piece].At(local + (j - 2) * kPathStep);
      const Eigen::Vector2d g = surface_->SmoothGradient(q.position.x(), q.position.y());
      w[j] = g.x() * std::cos(q.heading) + g.y() * std::sin(q.heading);
      r[j] = stance_->Attitude(q.position, q.heading, g);
      if (j == 2) {
        geo.position2 = q.position;
        geo.heading = q.heading;
      }
    }
    const double c = std::cos(geo.heading), s = std::sin(geo.heading);
    const double kappa = pieces_[piece].Curvature(local);
    const double dw = FirstDerivative(w[0], w[1], w[3], w[4], kPathStep);
    geo.p = Eigen::Vector3d(geo.position2.x(), geo.position2.y(),
                            surface_->SmoothHeight(geo.position2.x(), geo.position2.y()) + body_height_);
    geo.slope = w[2];
    geo.dp = Eigen::Vector3d(c, s, w[2]);
    geo.ddp = Eigen::Vector3d(-kappa * s, kappa * c, dw);
    geo.dd = std::sqrt(1.0 + w[2] * w[2]);
    geo.ddd = w[2] * dw / geo.dd;
    geo.r = r[2];
    RotationRates(r, kPathStep, &geo.omega, &geo.domega);
    return geo;
  }

 private:
  size_t Piece(double sigma) const {
    const auto it = std::upper_bound(s0_.begin(), s0_.end(), sigma);
    return static_cast<size_t>(std::max<std::ptrdiff_t>(0, it - s0_.begin() - 1));
  }

  const Surface* surface_;
  const Stance* stance_;
  double body_height_;
  std::vector<PathPiece> pieces_;
  std::vector<double> s0_;
  double length_ = 0.0;
  double cell_ = 0.0;
  std::vector<double> cum_d_;
};

struct Phase {
  MotionPhase::Kind kind = MotionPhase::Kind::kStationary;
  double t_begin = 0.0, t_end = 0.0;
  double distance_begin = 0.0;
  RestToRest profile;
  // Drive.
  int leg = -1;
  double leg_d_begin = 0.0;
  // Turn and stationary: the point, its ground, the heading at the start,
  // the turn direction.
  Eigen::Vector2d point = Eigen::Vector2d::Zero();
  Eigen::Vector2d gradient = Eigen::Vector2d::Zero();
  double z = 0.0;
  double heading_begin = 0.0;
  double turn_sign = 0.0;
};

}  // namespace

struct Motion::Impl {
  const Surface* surface = nullptr;
  std::unique_ptr<Surface> footprint;  // when suspension.footprint_radius_m > 0
  Stance stance;
  Path path;
  MotionOptions options;
  std::vector<Leg> legs;
  std::vector<Phase> phases;
  std::vector<MotionPhase> public_phases;
  double start_time = 0.0, end_time = 0.0, total_distance = 0.0;

  size_t PhaseIndex(double t) const {
    const auto it = std::upper_bound(phases.begin(), phases.end(), t,
                                     [](double v, const Phase& p) { return v < p.t_begin; });
    return static_cast<size_t>(std::max<std::ptrdiff_t>(0, it - phases.begin() - 1));
  }

  CurveGeometry TurnGeometry(const Phase& ph, double heading) const {
    std::array<Eigen::Matrix3d, 5> r;
    for (int j = 0; j < 5; ++j) r[j] = stance.Attitude(ph.point, heading + (j - 2) * kTurnStep, ph.gradient);
    CurveGeometry geo;
    geo.position2 = ph.point;
    geo.heading = heading;
    geo.p = Eigen::Vector3d(ph.point.x(), ph.point.y(), ph.z);
    geo.r = r[2];
    geo.slope = ph.gradient.x() * std::cos(heading) + ph.gradient.y() * std::sin(heading);
    geo.dd = 0.0;
    RotationRates(r, kTurnStep, &geo.omega, &geo.domega);
    return geo;
  }

  RoverState Evaluate(const Phase& ph, double t) const {
    RoverState st;
    st.t = t;
    const double tau = t - ph.t_begin;
    double d = 0.0, v = 0.0, a = 0.0;
    ph.profile.Eval(tau, &d, &v, &a);
    switch (ph.kind) {
      case MotionPhase::Kind::kDrive: {
        const Leg& leg = legs[ph.leg];
        const double sigma = leg.SigmaAtDistance(ph.leg_d_begin + d);
        const CurveGeometry geo = leg.Geometry(sigma);
        const double sd = v / geo.dd;
        const double sdd = (a - geo.ddd * sd * sd) / geo.dd;
        st.site_from_rover = Rigid3d(geo.r, geo.p);
        st.velocity_in_site = geo.dp * sd;
        st.acceleration_in_site = geo.ddp * sd * sd + geo.dp * sdd;
        st.angular_velocity_in_rover = geo.omega * sd;
        st.angular_acceleration_in_rover = geo.domega * sd * sd + geo.omega * sdd;
        st.distance = ph.distance_begin + d;
        st.heading = geo.heading;
        st.slip = options.slip.SlipAt(geo.position2, std::atan(geo.slope), false);
        break;
      }
      case MotionPhase::Kind::kTurn:
      case MotionPhase::Kind::kStationary: {
        const bool turning = ph.kind == MotionPhase::Kind::kTurn;
        const double heading = ph.heading_begin + ph.turn_sign * d;
        const double hd = ph.turn_sign * v, hdd = ph.turn_sign * a;
        if (turning) {
          const CurveGeometry geo = TurnGeometry(ph, heading);
          st.site_from_rover = Rigid3d(geo.r, geo.p);
          st.angular_velocity_in_rover = geo.omega * hd;
          st.angular_acceleration_in_rover = geo.domega * hd * hd + geo.omega * hdd;
          st.slip = options.slip.SlipAt(ph.point, std::atan(geo.slope), true);
        } else {
          st.site_from_rover =
              Rigid3d(stance.Attitude(ph.point, heading, ph.gradient), Eigen::Vector3d(ph.point.x(), ph.point.y(), ph.z));
          const double slope = ph.gradient.x() * std::cos(heading) + ph.gradient.y() * std::sin(heading);
          st.slip = options.slip.SlipAt(ph.point, std::atan(slope), false);
        }
        st.distance = ph.distance_begin;
        st.heading = heading;
        break;
      }
    }
    return st;
  }

  // Wheel travel over [t_a, t_b] inside one phase.
  WheelTravel PhaseTravel(const Phase& ph, double t_a, double t_b, bool with_slip) const {
    WheelTravel out;
    if (ph.kind == MotionPhase::Kind::kStationary || !(t_b > t_a)) return out;
    const double da = ph.profile.Distance(t_a - ph.t_begin);
    const double db = ph.profile.Distance(t_b - ph.t_begin);
    if (!(db > da)) return out;
    if (ph.kind == MotionPhase::Kind::kDrive) {
      const Leg& leg = legs[ph.leg];
      const double sa = leg.SigmaAtDistance(ph.leg_d_begin + da);
      const double sb = leg.SigmaAtDistance(ph.leg_d_begin + db);
      const int n = std::max(1, static_cast<int>(std::ceil((sb - sa) / kWheelCell)));
      for (int k = 0; k < n; ++k) {
        const double a = sa + (sb - sa) * k / n, b = sa + (sb - sa) * (k + 1) / n;
        const Eigen::Vector2d f = Integrate(a, b, [&](double sigma) {
          const CurveGeometry geo = leg.Geometry(sigma);
          const double scale =
              with_slip ? 1.0 / (1.0 - options.slip.SlipAt(geo.position2, std::atan(geo.slope), false)) : 1.0;
          return Eigen::Vector2d(geo.dd * scale, geo.omega.z() * scale);
        }, Eigen::Vector2d(Eigen::Vector2d::Zero()));
        out.forward_m += f.x();
        out.yaw_rad += f.y();
      }
    } else {
      const double ha = ph.heading_begin + ph.turn_sign * da;
      const double hb = ph.heading_begin + ph.turn_sign * db;
      const int n = std::max(1, static_cast<int>(std::ceil(std::abs(hb - ha) / kWheelTurnCell)));
      for (int k = 0; k < n; ++k) {
        const double a = ha + (hb - ha) * k / n, b = ha + (hb - ha) * (k + 1) / n;
        out.yaw_rad += Integrate(a, b, [&](double heading) {
          const CurveGeometry geo = TurnGeometry(ph, heading);
          const double scale =
              with_slip ? 1.0 / (1.0 - options.slip.SlipAt(ph.point, std::atan(geo.slope), true)) : 1.0;
          return geo.omega.z() * scale;
        }, 0.0);
      }
    }
    return out;
  }
};

Motion::Motion(const Surface& ground, const Path& path, const MotionOptions& options) {
  options.Check();
  auto impl = std::make_shared<Impl>();
  impl->surface = &ground;
  if (options.suspension.footprint_radius_m > 0.0) {
    impl->footprint = std::make_unique<FootprintGround>(ground, options.suspension.footprint_radius_m);
  }
  impl->stance.ground = &ground;
  impl->stance.ride = impl->footprint ? impl->footprint.get() : &ground;
  impl->stance.suspension = options.suspension;
  const Surface& surface = *impl->stance.ride;
  impl->path = path;
  impl->options = options;
  const SpeedProfile& sp = options.speed;

  // Moves: drives (a leg, or a stop-and-go step of one) and point turns.
  struct Move {
    bool turn = false;
    int leg = -1;
    double d_begin = 0.0, length = 0.0;  // drive [m]
    Eigen::Vector2d point = Eigen::Vector2d::Zero();
    double heading = 0.0, angle = 0.0;  // turn [rad]
  };
  std::vector<Move> moves;
  std::vector<PathPiece> current;
  bool stopped = false;  // a Path::Stop() since the last move
  auto flush_leg = [&] {
    if (current.empty()) return;
    impl->legs.emplace_back(impl->stance, options.body_height_m, std::move(current));
    current.clear();
    const int leg = static_cast<int>(impl->legs.size()) - 1;
    const double length = impl->legs.back().distance_length();
    const int steps = sp.step_length_m > 0.0
                          ? std::max(1, static_cast<int>(std::ceil(length / sp.step_length_m - 1e-9)))
                          : 1;
    for (int k = 0; k < steps; ++k) {
      Move m;
      m.leg = leg;
      m.d_begin = length * k / steps;
      m.length = length * (k + 1) / steps - m.d_begin;
      moves.push_back(m);
    }
  };
  for (const PathPiece& piece : path.pieces()) {
    if (!piece.is_turn()) {
      current.push_back(piece);
      continue;
    }
    const size_t before = moves.size();
    flush_leg();
    if (moves.size() != before) stopped = false;
    if (piece.heading_change() == 0.0) {  // a stop
      stopped = true;
      continue;
    }
    if (moves.size() == before && !stopped && !moves.empty() && moves.back().turn) {  // turn after turn: one turn
      moves.back().angle += piece.heading_change();
      if (moves.back().angle == 0.0) moves.pop_back();
      continue;
    }
    stopped = false;
    Move m;
    m.turn = true;
    m.point = piece.start().position;
    m.heading = piece.start().heading;
    m.angle = piece.heading_change();
    const Bounds2d b = surface.bounds();
    if (!b.Contains(m.point.x(), m.point.y())) {
      throw Error("Path", "position", fmt::format("a point turn inside the surface bounds, got ({}, {})",
                                                  m.point.x(), m.point.y()));
    }
    moves.push_back(m);
  }
  flush_leg();

  // Phases: [start dwell] move [pause] move ... move [end dwell].
  const bool has_moves = !moves.empty();
  double t = options.start_time_s + (has_moves ? sp.start_dwell_s : 0.0);
  double distance = 0.0;
  // A stationary phase holding the pose of `st` at `point`.
  auto stationary = [&](double t_begin, double duration, const RoverState& st, const Eigen::Vector2d& point) {
    Phase ph;
    ph.kind = MotionPhase::Kind::kStationary;
    ph.t_begin = t_begin;
    ph.t_end = t_begin + duration;
    ph.distance_begin = st.distance;
    ph.point = point;
    ph.gradient = surface.SmoothGradient(point.x(), point.y());
    ph.z = st.site_from_rover.translation.z();
    ph.heading_begin = st.heading;
    return ph;
  };
  // The 2-D point where a move phase is at distance d into it.
  auto point_at = [&](const Phase& ph, double d) -> Eigen::Vector2d {
    if (ph.kind != MotionPhase::Kind::kDrive) return ph.point;
    const Leg& leg = impl->legs[ph.leg];
    return leg.At(leg.SigmaAtDistance(ph.leg_d_begin + d)).position;
  };
  for (size_t k = 0; k < moves.size(); ++k) {
    const Move& m = moves[k];
    Phase ph;
    ph.t_begin = t;
    ph.distance_begin = distance;
    if (m.turn) {
      ph.kind = MotionPhase::Kind::kTurn;
      ph.profile = RestToRest(std::abs(m.angle), sp.turn_rate_radps, sp.max_turn_accel_radps2, 0.0, 1.0);
      ph.point = m.point;
      ph.gradient = surface.SmoothGradient(m.point.x(), m.point.y());
      ph.z = surface.SmoothHeight(m.point.x(), m.point.y()) + options.body_height_m;
      ph.heading_begin = m.heading;
      ph.turn_sign = m.angle > 0.0 ? 1.0 : -1.0;
    } else {
      ph.kind = MotionPhase::Kind::kDrive;
      ph.profile = RestToRest(m.length, sp.cruise_speed_mps, sp.max_accel_mps2, sp.speed_variation,
                              sp.speed_variation_period_s);
      ph.leg = m.leg;
      ph.leg_d_begin = m.d_begin;
      distance += m.length;
    }
    ph.t_end = t + ph.profile.duration();
    impl->phases.push_back(ph);
    t = ph.t_end;
    const double dwell = k + 1 == moves.size() ? sp.end_dwell_s : sp.pause_s;
    if (dwell > 0.0) {
      impl->phases.push_back(stationary(t, dwell, impl->Evaluate(ph, ph.t_end), point_at(ph, ph.profile.length())));
      t += dwell;
    }
  }
  if (!has_moves) {
    const Pose2d p = path.end();
    RoverState st;
    st.heading = p.heading;
    st.site_from_rover.translation.z() = surface.SmoothHeight(p.position.x(), p.position.y()) + options.body_height_m;
    impl->phases.push_back(stationary(t, sp.start_dwell_s + sp.end_dwell_s, st, p.position));
    t += sp.start_dwell_s + sp.end_dwell_s;
  } else if (sp.start_dwell_s > 0.0) {
    const Phase& first = impl->phases.front();
    impl->phases.insert(impl->phases.begin(), stationary(options.start_time_s, sp.start_dwell_s,
                                                         impl->Evaluate(first, first.t_begin), point_at(first, 0.0)));
  }
  impl->start_time = options.start_time_s;
  impl->end_time = t;
  impl->total_distance = distance;

  for (const Phase& ph : impl->phases) {
    MotionPhase mp;
    mp.kind = ph.kind;
    mp.t_begin = ph.t_begin;
    mp.t_end = ph.t_end;
    const RoverState a = impl->Evaluate(ph, ph.t_begin), b = impl->Evaluate(ph, ph.t_end);
    mp.distance_begin = a.distance;
    mp.distance_end = b.distance;
    mp.heading_begin = a.heading;
    mp.heading_end = b.heading;
    impl->public_phases.push_back(mp);
  }
  impl_ = std::move(impl);
}

double Motion::StartTime() const { return impl_->start_time; }
double Motion::EndTime() const { return impl_->end_time; }
double Motion::TotalDistance() const { return impl_->total_distance; }
const Path& Motion::path() const { return impl_->path; }
const MotionOptions& Motion::options() const { return impl_->options; }
const Surface& Motion::surface() const { return *impl_->surface; }
const std::vector<MotionPhase>& Motion::Phases() const { return impl_->public_phases; }

RoverState Motion::State(double t) const {
  const double tc = std::clamp(t, impl_->start_time, impl_->end_time);
  RoverState st = impl_->Evaluate(impl_->phases[impl_->PhaseIndex(tc)], tc);
  st.t = t;
  return st;
}

Rigid3d Motion::SiteFromRover(double t) const { return State(t).site_from_rover; }
Eigen::Vector3d Motion::AngularVelocity(double t) const { return State(t).angular_velocity_in_rover; }
Eigen::Vector3d Motion::Velocity(double t) const { return State(t).velocity_in_site; }
Eigen::Vector3d Motion::Acceleration(double t) const { return State(t).acceleration_in_site; }
double Motion::Slip(double t) const { return State(t).slip; }

double Motion::DistanceTravelled(double t) const {
  const double tc = std::clamp(t, impl_->start_time, impl_->end_time);
  const Phase& ph = impl_->phases[impl_->PhaseIndex(tc)];
  if (ph.kind != MotionPhase::Kind::kDrive) return ph.distance_begin;
  return ph.distance_begin + ph.profile.Distance(tc - ph.t_begin);
}

double Motion::TimeAtDistance(double d) const {
  for (const Phase& ph : impl_->phases) {
    if (ph.kind != MotionPhase::Kind::kDrive) {
      if (d <= ph.distance_begin) return ph.t_begin;
      continue;
    }
    if (d <= ph.distance_begin) return ph.t_begin;
    if (d <= ph.distance_begin + ph.profile.length()) return ph.t_begin + ph.profile.TimeAt(d - ph.distance_begin);
  }
  // Beyond the end: the arrival time of the last drive.
  for (auto it = impl_->phases.rbegin(); it != impl_->phases.rend(); ++it) {
    if (it->kind == MotionPhase::Kind::kDrive) return it->t_end;
  }
  return impl_->start_time;
}

std::vector<double> Motion::TimesAtDistanceSpacing(double spacing_m) const {
  TRV_CHECK(spacing_m > 0.0) << "spacing " << spacing_m;
  std::vector<double> times;
  const int64_t n = static_cast<int64_t>(std::floor(impl_->total_distance / spacing_m + 1e-9));
  for (int64_t k = 0; k <= n; ++k) {
    const double t = TimeAtDistance(std::min(k * spacing_m, impl_->total_distance));
    if (times.empty() || t > times.back()) times.push_back(t);
  }
  return times;
}

std::vector<double> Motion::TimesAtRate(double rate_hz) const {
  TRV_CHECK(rate_hz > 0.0) << "rate " << rate_hz;
  std::vector<double> times;
  const int64_t n = static_cast<int64_t>(std::floor(Duration() * rate_hz + 1e-9));
  times.reserve(n + 1);
  for (int64_t k = 0; k <= n; ++k) times.push_back(impl_->start_time + static_cast<double>(k) / rate_hz);
  return times;
}

std::vector<MotionPhase> Motion::Stops() const {
  std::vector<MotionPhase> out;
  for (const MotionPhase& p : impl_->public_phases) {
    if (p.kind == MotionPhase::Kind::kStationary) out.push_back(p);
  }
  return out;
}

Trajectory Motion::SampleTrajectory(const std::vector<double>& times) const {
  Trajectory traj;
  for (double t : times) traj.Add(t, SiteFromRover(t));
  return traj;
}

WheelTravel Motion::WheelTravelBetween(double t_a, double t_b, bool with_slip) const {
  TRV_CHECK_LE(t_a, t_b);
  WheelTravel out;
  const double a = std::max(t_a, impl_->start_time), b = std::min(t_b, impl_->end_time);
  if (!(b > a)) return out;
  for (size_t i = impl_->PhaseIndex(a); i < impl_->phases.size(); ++i) {
    const Phase& ph = impl_->phases[i];
    if (ph.t_begin >= b) break;
    const WheelTravel w = impl_->PhaseTravel(ph, std::max(a, ph.t_begin), std::min(b, ph.t_end), with_slip);
    out.forward_m += w.forward_m;
    out.yaw_rad += w.yaw_rad;
  }
  return out;
}

}  // namespace traverse::sim
