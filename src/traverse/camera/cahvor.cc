#include "traverse/camera/cahvor.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>

#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kUnitTolerance = 1e-3;     // on |A| and |O|
constexpr double kLinearityEpsilon = 1e-8;  // |Λ| below this is Λ = 0; the branches differ by O(Λ² θ³)
constexpr double kSmallTheta = 1e-8;        // rad; below, χ/L = 1/ζ up to O(θ²)
// Largest CAHVORE field angle: beyond any lens, and it keeps the pupil shift
// (θ / sin θ - 1) E bounded.
constexpr double kMaxFieldAngle = 0.95 * std::numbers::pi;
// CAHVORE projects points up to this far beyond the image's field of view.
constexpr double kFieldMargin = 10.0 * std::numbers::pi / 180.0;
constexpr int kMaxIterations = 100;

// D(t) = t (1 + r0 + r1 t² + r2 t⁴) and D'(t).
double Radial(const Vector3d& r, double t) {
  const double s = t * t;
  return t * (1.0 + r.x() + s * (r.y() + s * r.z()));
}
double RadialSlope(const Vector3d& r, double t) {
  const double s = t * t;
  return 1.0 + r.x() + s * (3.0 * r.y() + 5.0 * s * r.z());
}

// Bounds on a model's parameters that no real camera comes near, so that
// the arithmetic of projection stays finite (see the constructor).
constexpr double kMaxModelPixels = 1e6;
constexpr double kMaxModelMetres = 1e7;
constexpr double kMaxDistortionTerm = 1e3;
constexpr double kMinOpticalAxisCosine = 0.5;
constexpr double kMaxPerspectiveCornerDeg = 85.0;
const double kMaxPerspectiveTangent = std::tan(89.5 * std::numbers::pi / 180.0);

// Smallest t > 0 with D'(t) = 0 (infinity if none): the quadratic
// 5 r2 s² + 3 r1 s + (1 + r0) = 0 in s = t², solved stably.
double RadialFoldTangent(const Vector3d& r) {
  const double a = 5.0 * r.z();
  const double b = 3.0 * r.y();
  const double c = 1.0 + r.x();  // > 0 (checked)
  double s = kInf;
  if (a == 0.0) {
    if (b < 0.0) s = -c / b;
  } else {
    const double disc = b * b - 4.0 * a * c;
    if (disc >= 0.0) {
      const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
      for (const double root : {q / a, c / q}) {
        if (root > 0.0) s = std::min(s, root);
      }
    }
  }
  return std::sqrt(s);
}

// Solves D(t) = target for t in [0, t_max], on which D increases. Newton
// from t = target (no distortion), with a bracket: a step that leaves it is
// replaced by bisection, so it converges for any monotonic D. A target beyond
// D(t_max) has no preimage and gives t_max, the edge of the valid field.
double InvertRadial(const Vector3d& r, double target, double t_max) {
  if (!(target > 0.0)) return 0.0;
  if (!(target < kInf)) return t_max;
  double lo = 0.0;
  double hi = t_max;
  if (hi < kInf) {
    if (Radial(r, hi) <= target) return hi;
  } else {
    // No fold: D' > 0 everywhere and D grows without bound.
    hi = std::max(target, 1.0);
    for (int i = 0; i < 64 && Radial(r, hi) < target; ++i) hi *= 2.0;
  }
  double t = std::clamp(target, lo, hi);
  for (int i = 0; i < kMaxIterations && hi - lo > 0.0; ++i) {
    const double f = Radial(r, t) - target;
    if (f == 0.0) break;
    (f < 0.0 ? lo : hi) = t;
    const double newton = t - f / RadialSlope(r, t);
    // Quadratic convergence: after a step this small, t is at machine precision.
    if (std::abs(newton - t) <= 1e-14 * std::max(1.0, t)) return newton;
    t = (newton > lo && newton < hi) ? newton : 0.5 * (lo + hi);
  }
  return t;
}

// CAHVORE entrance-pupil offset along O, s(θ) = (θ / sin θ - 1) E(θ); the
// series θ²/6 + 7θ⁴/360 replaces θ / sin θ - 1 near 0, where it is 0/0.
double PupilShift(const Vector3d& e, double theta) {
  const double t2 = theta * theta;
  const double factor = theta < 1e-4 ? t2 * (1.0 / 6.0 + 7.0 / 360.0 * t2) : theta / std::sin(theta) - 1.0;
  return factor * (e.x() + t2 * (e.y() + t2 * e.z()));
}

}  // namespace

CahvorCamera::CahvorCamera(const CahvorParams& params, int width, int height, const std::string& source)
    : params_(params), width_(width), height_(height) {
  if (width <= 0) throw Error(source, "width", fmt::format("a positive image width in pixels, got {}", width));
  if (height <= 0) throw Error(source, "height", fmt::format("a positive image height in pixels, got {}", height));
  if (static_cast<int64_t>(width) * height > kMaxPinholePixels) {  // as for its linearisation, a pinhole
    throw Error(source, "width/height",
                fmt::format("an image of at most {} megapixels, got {}x{}", kMaxPinholePixels / 1'000'000, width, height));
  }
  const bool distorted = params.type != CahvorType::kCahv;
  const bool cahvore = params.type == CahvorType::kCahvore;
  const auto require_finite = [&source](const Vector3d& x, const char* field) {
    if (!x.allFinite()) {
      throw Error(source, field, fmt::format("three finite numbers, got ({}, {}, {})", x.x(), x.y(), x.z()));
    }
  };
  const auto require_unit = [&source](const Vector3d& x, const char* field) {
    const double norm = x.norm();
    if (!(std::abs(norm - 1.0) <= kUnitTolerance)) {
      throw Error(source, field, fmt::format("a unit vector (norm within {} of 1), got norm {}", kUnitTolerance, norm));
    }
  };
  require_finite(params.c, "C");
  require_finite(params.a, "A");
  require_finite(params.h, "H");
  require_finite(params.v, "V");
  require_unit(params.a, "A");

  // Dividing A, H and V by |A| leaves p·H / p·A unchanged and makes A unit.
  const double a_norm = params.a.norm();
  c_ = params.c;
  a_ = params.a / a_norm;
  h_ = params.h / a_norm;
  v_ = params.v / a_norm;
  const double hs = a_.cross(h_).norm();
  const double vs = a_.cross(v_).norm();
  if (!(hs > 1e-6 * h_.norm())) throw Error(source, "H", "a vector not parallel to A (|A×H| > 0)");
  if (!(vs > 1e-6 * v_.norm())) throw Error(source, "V", "a vector not parallel to A (|A×V| > 0)");
  // A camera's scales, not what overflows or underflows the arithmetic: the
  // focal lengths |A×H|, |A×V| and the image centres A·H, A·V in pixels,
  // the centre C in metres (a planet's radius).
  if (!(hs >= 1.0 && hs <= kMaxModelPixels)) {
    throw Error(source, "H", fmt::format("a horizontal focal length |A×H| in [1, {:g}] px, got {}", kMaxModelPixels, hs));
  }
  if (!(vs >= 1.0 && vs <= kMaxModelPixels)) {
    throw Error(source, "V", fmt::format("a vertical focal length |A×V| in [1, {:g}] px, got {}", kMaxModelPixels, vs));
  }
  if (!(std::abs(a_.dot(h_)) <= kMaxModelPixels)) {
    throw Error(source, "H", fmt::format("an image centre A·H within ±{:g} px, got {}", kMaxModelPixels, a_.dot(h_)));
  }
  if (!(std::abs(a_.dot(v_)) <= kMaxModelPixels)) {
    throw Error(source, "V", fmt::format("an image centre A·V within ±{:g} px, got {}", kMaxModelPixels, a_.dot(v_)));
  }
  if (!(c_.norm() <= kMaxModelMetres)) {
    throw Error(source, "C", fmt::format("a camera centre within {:g} m of the frame's origin, got {} m", kMaxModelMetres,
                                         c_.norm()));
  }
  const Vector3d h_prime = (h_ - a_.dot(h_) * a_) / hs;
  const Vector3d v_prime = (v_ - a_.dot(v_) * a_) / vs;
  const double handedness = h_prime.cross(v_prime).dot(a_);
  if (!(handedness > 0.5)) {
    throw Error(source, "V",
                fmt::format("H' × V' along +A (a right-handed image: x = sample right, y = line down, A forward), "
                            "got (H' × V')·A = {}",
                            handedness));
  }

  // A perspective image ends well short of 90° from A and from O (the
  // widest rover hazcams: ~65° at the corners); its projection and its
  // distortion degenerate towards 90°.
  const auto check_corners = [&](const Vector3d& axis, const char* name) {
    for (const Vector2d& corner : {Vector2d(-0.5, -0.5), Vector2d(width - 0.5, -0.5), Vector2d(-0.5, height - 0.5),
                                  Vector2d(width - 0.5, height - 0.5)}) {
      Vector3d ray = (v_ - corner.y() * a_).cross(h_ - corner.x() * a_).normalized();
      if (ray.dot(a_) < 0.0) ray = -ray;
      const double angle_deg = std::acos(std::clamp(ray.dot(axis), -1.0, 1.0)) * 180.0 / std::numbers::pi;
      if (!(angle_deg <= kMaxPerspectiveCornerDeg)) {
        throw Error(source, name,
                    fmt::format("a field of view whose image corners are within {}° of {}, got {:.2f}° at pixel "
                                "({}, {})",
                                kMaxPerspectiveCornerDeg, name, angle_deg, corner.x(), corner.y()));
      }
    }
  };
  if (!cahvore) check_corners(a_, "A");

  o_ = a_;
  r_ = Vector3d::Zero();
  e_ = Vector3d::Zero();
  linearity_ = 1.0;
  if (distorted) {
    require_finite(params.o, "O");
    require_finite(params.r, "R");
    require_unit(params.o, "O");
    o_ = params.o / params.o.norm();
    r_ = params.r;
    // Real lenses put O within a few degrees of A; 60° is far beyond any.
    if (!(o_.dot(a_) >= kMinOpticalAxisCosine)) {
      throw Error(source, "O",
                  fmt::format("an optical axis within 60° of A (O·A >= {}), got {}", kMinOpticalAxisCosine, o_.dot(a_)));
    }
    if (!(1.0 + r_.x() > 0.0)) throw Error(source, "R", fmt::format("r0 > -1, got r0 = {}", r_.x()));
    if (!cahvore) check_corners(o_, "O");
    if (!(r_.cwiseAbs().maxCoeff() <= kMaxDistortionTerm)) {
      throw Error(source, "R", fmt::format("radial terms within ±{:g}, got ({}, {}, {})", kMaxDistortionTerm, r_.x(),
                                           r_.y(), r_.z()));
    }
  }
  if (cahvore) {
    require_finite(params.e, "E");
    if (!std::isfinite(params.linearity)) {
      throw Error(source, "linearity", fmt::format("a finite number, got {}", params.linearity));
    }
    if (!(params.e.cwiseAbs().maxCoeff() <= kMaxDistortionTerm)) {
      throw Error(source, "E", fmt::format("pupil terms within ±{:g}, got ({}, {}, {})", kMaxDistortionTerm,
                                           params.e.x(), params.e.y(), params.e.z()));
    }
    // 1: perspective, 0: fisheye (equidistant), < 0: towards orthographic.
    if (!(std::abs(params.linearity) <= 2.0)) {
      throw Error(source, "linearity", fmt::format("a linearity within ±2, got {}", params.linearity));
    }
    e_ = params.e;
    linearity_ = params.linearity;
  }
  // No perspective ray reaches 90° from O; past 89.5° (far beyond the image
  // corners, checked above) D(τ) only overflows.
  max_tan_ = std::min(RadialFoldTangent(r_), kMaxPerspectiveTangent);
  // The linearity map χ(θ) increases up to Λθ = π/2 (tan: to infinity, sin:
  // to its maximum 1/|Λ|).
  max_theta_ = kMaxFieldAngle;
  if (std::abs(linearity_) > kLinearityEpsilon) {
    max_theta_ = std::min(max_theta_, std::numbers::pi / (2.0 * std::abs(linearity_)));
  }
  max_chi_ = (linearity_ >= 0.5) ? max_tan_ : std::min(max_tan_, ChiFromTheta(max_theta_));
  max_field_angle_ = max_theta_;
  if (cahvore) {
    // Largest field angle on the image border (corners included).
    double border_angle = 0.0;
    const auto visit = [&](double x, double y) {
      const double cos_angle = std::clamp(Unproject(Vector2d(x, y)).direction.dot(o_), -1.0, 1.0);
      border_angle = std::max(border_angle, std::acos(cos_angle));
    };
    constexpr int kSamples = 64;
    for (int i = 0; i <= kSamples; ++i) {
      const double x = -0.5 + width * static_cast<double>(i) / kSamples;
      const double y = -0.5 + height * static_cast<double>(i) / kSamples;
      visit(x, -0.5);
      visit(x, height - 0.5);
      visit(-0.5, y);
      visit(width - 0.5, y);
    }
    max_field_angle_ = std::min(max_theta_, border_angle + kFieldMargin);
  }
}

double CahvorCamera::ChiFromTheta(double theta) const {
  if (linearity_ > kLinearityEpsilon) return std::tan(linearity_ * theta) / linearity_;
  if (linearity_ < -kLinearityEpsilon) return std::sin(linearity_ * theta) / linearity_;
  return theta;
}

double CahvorCamera::ThetaFromChi(double chi) const {
  if (linearity_ > kLinearityEpsilon) return std::atan(linearity_ * chi) / linearity_;
  if (linearity_ < -kLinearityEpsilon) return std::asin(std::clamp(linearity_ * chi, -1.0, 1.0)) / linearity_;
  return chi;
}

bool CahvorCamera::DistortCahvor(const Vector3d& p, Vector3d* out, Matrix3d* jacobian) const {
  const double zeta = p.dot(o_);
  if (!(zeta > 0.0)) return false;
  const Vector3d lambda = p - zeta * o_;
  const double tau = lambda.squaredNorm() / (zeta * zeta);
  if (!(tau < max_tan_ * max_tan_)) return false;
  const double mu = r_.x() + tau * (r_.y() + tau * r_.z());
  *out = p + mu * lambda;
  if (jacobian != nullptr) {
    // dτ/dp = 2 λᵀ/ζ² - 2 τ Oᵀ/ζ (λ ⊥ O), dλ/dp = I - O Oᵀ.
    const double dmu_dtau = r_.y() + 2.0 * tau * r_.z();
    const Eigen::RowVector3d dtau_dp = (2.0 / (zeta * zeta)) * lambda.transpose() - (2.0 * tau / zeta) * o_.transpose();
    *jacobian = Matrix3d::Identity() + mu * (Matrix3d::Identity() - o_ * o_.transpose()) +
                (dmu_dtau * lambda) * dtau_dp;
  }
  return true;
}

bool CahvorCamera::DistortCahvore(const Vector3d& p, Vector3d* out, Matrix3d* jacobian) const {
  const double zeta = p.dot(o_);
  const Vector3d lambda = p - zeta * o_;
  const double l = lambda.norm();
  const double e0 = e_.x();
  const double e1 = e_.y();
  const double e2 = e_.z();
  // f(θ) = ζ sin θ - L cos θ - (θ - sin θ) E(θ) and f'(θ).
  const auto f_and_slope = [&](double theta, double* slope) {
    const double s = std::sin(theta);
    const double c = std::cos(theta);
    const double t2 = theta * theta;
    const double e = e0 + t2 * (e1 + t2 * e2);
    const double de = theta * (2.0 * e1 + 4.0 * e2 * t2);
    *slope = zeta * c + l * s - (1.0 - c) * e - (theta - s) * de;
    return zeta * s - l * c - (theta - s) * e;
  };
  // f(θ) = |p| sin(θ - θ0) - (θ - sin θ) E(θ) with θ0 = atan2(L, ζ): for a
  // point farther from C than the pupil moves it has one root in
  // [0, max_field_angle_], near θ0, bracketed by f(0) = -L <= 0 and
  // f(max_field_angle_) >= 0. Newton from θ0, bisecting whenever a step would
  // leave the bracket.
  double theta = 0.0;
  double slope = 0.0;  // f'(θ)
  if (l > 0.0) {
    double lo = 0.0;
    double hi = max_field_angle_;
    if (f_and_slope(hi, &slope) < 0.0) return false;  // outside the valid field
    theta = std::min(std::atan2(l, zeta), hi);
    for (int i = 0; i < kMaxIterations && hi - lo > 0.0; ++i) {
      const double f = f_and_slope(theta, &slope);
      if (f == 0.0) break;
      (f < 0.0 ? lo : hi) = theta;
      const double newton = theta - f / slope;
      if (slope > 0.0 && std::abs(newton - theta) <= 1e-14) {  // rad; θ is now at machine precision
        theta = newton;
        break;
      }
      theta = (slope > 0.0 && newton > lo && newton < hi) ? newton : 0.5 * (lo + hi);
    }
    // f' = (distance along the ray) - s'(θ) sin θ: negative inside the caustic
    // of the pupil, where neighbouring rays cross and the pixel is ambiguous.
    f_and_slope(theta, &slope);
    if (!(slope > 0.0)) return false;
  } else if (!(zeta > 0.0)) {
    return false;  // exactly behind, on the axis
  }
  const double chi = ChiFromTheta(theta);
  if (!(chi < max_tan_)) return false;

  // p'' = O + w λ with w = (1 + μ(χ)) χ / L = D(χ) / L; χ / L -> 1/ζ as θ -> 0.
  const bool small = theta < kSmallTheta;
  if (small && !(zeta > 0.0)) return false;
  const double w = small ? (1.0 + r_.x()) / zeta : Radial(r_, chi) / l;
  *out = o_ + w * lambda;
  if (jacobian != nullptr) {
    // w(ζ, L) through θ(ζ, L): dθ/dζ = -sin θ / f', dθ/dL = cos θ / f' (from
    // ∂f/∂ζ = sin θ, ∂f/∂L = -cos θ), dw/dχ = D'(χ)/L, plus ∂w/∂L = -w/L.
    // dp''/dp = w (I - O Oᵀ) + λ (dw/dζ Oᵀ + dw/dL λᵀ/L). For θ below
    // kSmallTheta, dw/dζ = -w/ζ and the dw/dL term is O(L²).
    *jacobian = w * (Matrix3d::Identity() - o_ * o_.transpose());
    if (small) {
      *jacobian -= (w / zeta) * lambda * o_.transpose();
    } else {
      double dchi_dtheta = 1.0;
      if (linearity_ > kLinearityEpsilon) dchi_dtheta = 1.0 + (linearity_ * chi) * (linearity_ * chi);
      if (linearity_ < -kLinearityEpsilon) dchi_dtheta = std::cos(linearity_ * theta);
      const double k = RadialSlope(r_, chi) / l * dchi_dtheta / slope;
      const double dw_dzeta = -k * std::sin(theta);
      const double dw_dl = k * std::cos(theta) - w / l;
      *jacobian += lambda * (dw_dzeta * o_.transpose() + (dw_dl / l) * lambda.transpose());
    }
  }
  return true;
}

std::optional<Vector2d> CahvorCamera::Project(const Vector3d& p_in_reference, Matrix2x3d* jacobian) const {
  const Vector3d p = p_in_reference - c_;
  Vector3d q = p;  // the point the CAHV projection sees
  Matrix3d dq_dp = Matrix3d::Identity();
  Matrix3d* dq = jacobian != nullptr ? &dq_dp : nullptr;
  switch (params_.type) {
    case CahvorType::kCahv:
      break;
    case CahvorType::kCahvor:
      if (!DistortCahvor(p, &q, dq)) return std::nullopt;
      break;
    case CahvorType::kCahvore:
      if (!DistortCahvore(p, &q, dq)) return std::nullopt;
      break;
  }
  const double den = q.dot(a_);
  if (!(den > 0.0)) return std::nullopt;
  const Vector2d xy(q.dot(h_) / den, q.dot(v_) / den);
  if (jacobian != nullptr) {
    Matrix2x3d dxy_dq;
    dxy_dq.row(0) = (h_ - xy.x() * a_).transpose() / den;
    dxy_dq.row(1) = (v_ - xy.y() * a_).transpose() / den;
    *jacobian = dxy_dq * dq_dp;
  }
  return xy;
}

Matrix2x3d CahvorCamera::ProjectionJacobian(const Vector3d& p_in_reference) const {
  Matrix2x3d jacobian;
  const bool projects = Project(p_in_reference, &jacobian).has_value();
  TRV_CHECK(projects) << "projection Jacobian of a point that does not project: " << p_in_reference.transpose();
  return jacobian;
}

CameraRay CahvorCamera::Unproject(const Vector2d& pixel) const {
  // CAHV: the ray is orthogonal to H - x A and to V - y A.
  Vector3d cahv = (v_ - pixel.y() * a_).cross(h_ - pixel.x() * a_).normalized();
  if (cahv.dot(a_) < 0.0) cahv = -cahv;
  CameraRay ray{c_, cahv};
  if (params_.type == CahvorType::kCahv) return ray;

  // The CAHV ray is the distorted one: split it about O and undo D.
  const double zeta = cahv.dot(o_);
  const Vector3d lambda = cahv - zeta * o_;
  const double l = lambda.norm();
  if (l < 1e-15) return ray;  // on the optical axis, where the distortion vanishes
  const Vector3d n = lambda / l;
  const double distorted_tangent = zeta > 0.0 ? l / zeta : kInf;
  if (params_.type == CahvorType::kCahvor) {
    const double t = InvertRadial(r_, distorted_tangent, max_tan_);
    // O + t n, normalised without overflowing for t near the fold at 90°.
    ray.direction = !(t < kInf) ? n : t > 1.0 ? Vector3d((o_ / t + n).normalized()) : Vector3d((o_ + t * n).normalized());
    return ray;
  }
  const double chi = InvertRadial(r_, distorted_tangent, max_chi_);
  const double theta = std::min(ThetaFromChi(chi), max_theta_);
  ray.direction = std::sin(theta) * n + std::cos(theta) * o_;
  ray.origin = c_ + PupilShift(e_, theta) * o_;
  return ray;
}

CahvLinearization CahvorCamera::Linearize() const {
  const double hc = a_.dot(h_);
  const double vc = a_.dot(v_);
  const double hs = a_.cross(h_).norm();
  const double vs = a_.cross(v_).norm();
  const Vector3d h_prime = (h_ - hc * a_) / hs;
  const Vector3d v_prime = (v_ - vc * a_) / vs;
  const double angle = std::atan2(h_prime.cross(v_prime).norm(), h_prime.dot(v_prime));
  // H', V' are unit and ⊥ A; their bisectors b, d are orthogonal, and
  // (b ± d)/√2 is the orthonormal pair closest to (H', V') symmetrically.
  const Vector3d b = (h_prime + v_prime).normalized();
  const Vector3d d = (h_prime - v_prime).normalized();
  Matrix3d rotation;
  rotation.col(0) = (b + d) / std::sqrt(2.0);
  rotation.col(1) = (b - d) / std::sqrt(2.0);
  rotation.col(2) = a_;
  return CahvLinearization{hs,
                           hc,
                           vs,
                           vc,
                           angle - std::numbers::pi / 2.0,
                           PinholeCamera(hs, vs, hc, vc, width_, height_, {}, "linearised CAHV"),
                           Rigid3d(rotation, c_)};
}

bool CahvorCamera::InImage(const Vector2d& pixel, double border) const {
  return pixel.x() >= border - 0.5 && pixel.x() < width_ - 0.5 - border &&  //
         pixel.y() >= border - 0.5 && pixel.y() < height_ - 0.5 - border;
}

CahvorParams CahvFromPinhole(const PinholeCamera& camera, const Rigid3d& reference_from_camera) {
  TRV_CHECK(!camera.HasDistortion()) << "CAHV has no Brown–Conrady distortion";
  const Matrix3d r = reference_from_camera.RotationMatrix();
  CahvorParams params;
  params.type = CahvorType::kCahv;
  params.c = reference_from_camera.translation;
  params.a = r.col(2);
  params.h = camera.fx() * r.col(0) + camera.cx() * params.a;
  params.v = camera.fy() * r.col(1) + camera.cy() * params.a;
  params.o = params.a;
  params.r = Vector3d::Zero();
  return params;
}

}  // namespace traverse
