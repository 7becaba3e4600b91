#include "traverse/camera/pinhole.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <opencv2/core.hpp>

#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxUndistortIterations = 50;
constexpr double kUndistortStepTolerance = 1e-12;  // normalised units

// Smallest s = r² > 0 where d/dr [r (1 + k1 r² + k2 r⁴ + k3 r⁶)]
// = 1 + 3 k1 s + 5 k2 s² + 7 k3 s³ reaches zero (infinity if it never does
// for r <= 100, i.e. within 89.4° of the axis). The cubic is scanned on a 5 %
// geometric grid from r = 0.01 and its first sign change bisected.
double FoldRadius2(const BrownConrady& d) {
  if (d.k1 >= 0.0 && d.k2 >= 0.0 && d.k3 >= 0.0) return kInf;
  const auto slope = [&d](double s) { return 1.0 + s * (3.0 * d.k1 + s * (5.0 * d.k2 + s * 7.0 * d.k3)); };
  double lo = 0.0;
  for (double s = 1e-4; s <= 1e4; s *= 1.05) {
    if (slope(s) <= 0.0) {
      double hi = s;
      for (int i = 0; i < 100 && hi - lo > 1e-15 * hi; ++i) {
        const double mid = 0.5 * (lo + hi);
        (slope(mid) > 0.0 ? lo : hi) = mid;
      }
      return lo;
    }
    lo = s;
  }
  return kInf;
}

void RequireFinite(double value, const std::string& source, const char* field) {
  if (!std::isfinite(value)) throw Error(source, field, fmt::format("a finite number, got {}", value));
}

}  // namespace

PinholeCamera::PinholeCamera(double fx, double fy, double cx, double cy, int width, int height,
                             const BrownConrady& distortion, const std::string& source)
    : fx_(fx), fy_(fy), cx_(cx), cy_(cy), width_(width), height_(height), distortion_(distortion) {
  for (const auto& [value, field] : {std::pair{fx, "fx"}, std::pair{fy, "fy"}}) {
    if (!(std::isfinite(value) && value > 0.0)) {
      throw Error(source, field, fmt::format("a positive finite focal length in pixels, got {}", value));
    }
  }
  RequireFinite(cx, source, "cx");
  RequireFinite(cy, source, "cy");
  if (width <= 0) throw Error(source, "width", fmt::format("a positive image width in pixels, got {}", width));
  if (height <= 0) throw Error(source, "height", fmt::format("a positive image height in pixels, got {}", height));
  // Far above any camera's image: each map or image of this size is
  // allocated (rectification maps are 12 bytes a pixel).
  if (static_cast<int64_t>(width) * height > kMaxPinholePixels) {
    throw Error(source, "width/height",
                fmt::format("an image of at most {} megapixels, got {}x{}", kMaxPinholePixels / 1'000'000, width, height));
  }
  RequireFinite(distortion.k1, source, "k1");
  RequireFinite(distortion.k2, source, "k2");
  RequireFinite(distortion.p1, source, "p1");
  RequireFinite(distortion.p2, source, "p2");
  RequireFinite(distortion.k3, source, "k3");
  max_radius2_ = FoldRadius2(distortion);

  if (std::isfinite(max_radius2_)) {
    // Distorted radius at the fold vs the farthest image corner (radial part).
    const double s = max_radius2_;
    const double fold_distorted = std::sqrt(s) * (1.0 + s * (distortion.k1 + s * (distortion.k2 + s * distortion.k3)));
    const double dx = std::max(cx + 0.5, width - 0.5 - cx) / fx;
    const double dy = std::max(cy + 0.5, height - 0.5 - cy) / fy;
    if (std::hypot(dx, dy) > fold_distorted) {
      spdlog::warn("{}: the radial distortion folds back at normalised radius {:.4g}, inside the image; "
                   "pixels beyond it have no valid viewing ray",
                   source, std::sqrt(s));
    }
  }
}

double PinholeCamera::max_undistorted_radius() const { return std::sqrt(max_radius2_); }

Eigen::Vector2d PinholeCamera::Distort(const Eigen::Vector2d& xn, Eigen::Matrix2d* jacobian) const {
  const BrownConrady& d = distortion_;
  const double x = xn.x();
  const double y = xn.y();
  const double x2 = x * x;
  const double y2 = y * y;
  const double xy = x * y;
  const double r2 = x2 + y2;
  const double radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  if (jacobian != nullptr) {
    const double dradial = d.k1 + r2 * (2.0 * d.k2 + 3.0 * r2 * d.k3);  // d radial / d r²
    const double cross = 2.0 * xy * dradial + 2.0 * d.p1 * x + 2.0 * d.p2 * y;  // the map's Jacobian is symmetric
    *jacobian << radial + 2.0 * x2 * dradial + 2.0 * d.p1 * y + 6.0 * d.p2 * x, cross,  //
        cross, radial + 2.0 * y2 * dradial + 6.0 * d.p1 * y + 2.0 * d.p2 * x;
  }
  return {x * radial + 2.0 * d.p1 * xy + d.p2 * (r2 + 2.0 * x2),
          y * radial + d.p1 * (r2 + 2.0 * y2) + 2.0 * d.p2 * xy};
}

Eigen::Vector2d PinholeCamera::Undistort(const Eigen::Vector2d& distorted) const {
  if (!HasDistortion()) return distorted;
  Eigen::Vector2d x = distorted;
  if (x.squaredNorm() >= max_radius2_) x *= std::sqrt(0.5 * max_radius2_ / x.squaredNorm());
  Eigen::Matrix2d jac;
  Eigen::Vector2d residual = Distort(x, &jac) - distorted;
  for (int iter = 0; iter < kMaxUndistortIterations; ++iter) {
    const double det = jac(0, 0) * jac(1, 1) - jac(0, 1) * jac(1, 0);
    if (!(std::abs(det) > 1e-12)) break;  // singular: at the fold, no further progress
    const Eigen::Vector2d step(( jac(1, 1) * residual.x() - jac(0, 1) * residual.y()) / det,
                               (-jac(1, 0) * residual.x() + jac(0, 0) * residual.y()) / det);
    if (step.norm() <= kUndistortStepTolerance) {
      x -= step;  // quadratic convergence: the remaining error is ~ step², below rounding
      break;
    }
    // Take the Newton step, halved until it reduces the residual and stays
    // inside the monotonic radius.
    bool accepted = false;
    double t = 1.0;
    for (int k = 0; k < 40 && !accepted; ++k, t *= 0.5) {
      const Eigen::Vector2d candidate = x - t * step;
      if (!(candidate.squaredNorm() < max_radius2_)) continue;
      Eigen::Matrix2d candidate_jac;
      const Eigen::Vector2d candidate_residual = Distort(candidate, &candidate_jac) - distorted;
      if (candidate_residual.squaredNorm() < residual.squaredNorm()) {
        x = candidate;
        residual = candidate_residual;
        jac = candidate_jac;
        accepted = true;
      }
    }
    if (!accepted) break;  // at the residual's floor (or no preimage): x is the best point found
  }
  return x;
}

Eigen::Vector2d PinholeCamera::ProjectUnchecked(const Eigen::Vector3d& p) const {
  const Eigen::Vector2d xd = Distort(p.head<2>() / p.z());
  return {fx_ * xd.x() + cx_, fy_ * xd.y() + cy_};
}

std::optional<Eigen::Vector2d> PinholeCamera::Project(const Eigen::Vector3d& p) const {
  if (!(p.z() > 0.0)) return std::nullopt;
  if (!((p.head<2>() / p.z()).squaredNorm() <= max_radius2_)) return std::nullopt;
  return ProjectUnchecked(p);
}

Matrix2x3d PinholeCamera::ProjectionJacobian(const Eigen::Vector3d& p) const {
  TRV_CHECK_GT(p.z(), 0.0) << "projection Jacobian of a point behind the camera";
  const double inv_z = 1.0 / p.z();
  const Eigen::Vector2d xn = p.head<2>() * inv_z;
  Matrix2x3d dxn_dp;
  dxn_dp << inv_z, 0.0, -xn.x() * inv_z,  //
      0.0, inv_z, -xn.y() * inv_z;
  Eigen::Matrix2d dxd_dxn;
  Distort(xn, &dxd_dxn);
  return Eigen::Vector2d(fx_, fy_).asDiagonal() * dxd_dxn * dxn_dp;
}

Eigen::Vector3d PinholeCamera::Unproject(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d xn = Undistort({(pixel.x() - cx_) / fx_, (pixel.y() - cy_) / fy_});
  return {xn.x(), xn.y(), 1.0};
}

Eigen::Matrix3d PinholeCamera::K() const {
  Eigen::Matrix3d k;
  k << fx_, 0.0, cx_, 0.0, fy_, cy_, 0.0, 0.0, 1.0;
  return k;
}

cv::Mat PinholeCamera::CvCameraMatrix() const {
  return (cv::Mat_<double>(3, 3) << fx_, 0.0, cx_, 0.0, fy_, cy_, 0.0, 0.0, 1.0);
}

cv::Mat PinholeCamera::CvDistCoeffs() const {
  const BrownConrady& d = distortion_;
  return (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3);
}

bool PinholeCamera::InImage(const Eigen::Vector2d& pixel, double border) const {
  return pixel.x() >= border - 0.5 && pixel.x() < width_ - 0.5 - border &&  //
         pixel.y() >= border - 0.5 && pixel.y() < height_ - 0.5 - border;
}

}  // namespace traverse
