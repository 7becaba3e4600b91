// Pinhole camera with Brown–Conrady lens distortion, in OpenCV's convention.
//
// Camera frame: x right, y down, z forward (DESIGN.md). Pixel coordinates
// (u = column, v = row) put the centre of pixel (0, 0) at (0, 0), as OpenCV
// does, so the image spans [-0.5, width - 0.5] × [-0.5, height - 0.5].
//
//   PinholeCamera cam(500, 500, 319.5, 239.5, 640, 480, {.k1 = -0.28, .k2 = 0.07});
//   std::optional<Eigen::Vector2d> px = cam.Project(p_in_camera);   // nullopt behind
//   Eigen::Vector3d ray = cam.Unproject(*px);                        // (x, y, 1)
//   cv::undistort(image, out, cam.CvCameraMatrix(), cam.CvDistCoeffs());
//
// Distortion (Brown 1966, "Decentering distortion of lenses"; Conrady 1919),
// on normalised coordinates (x, y) = (X/Z, Y/Z), r² = x² + y²:
//   x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
//   y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y
//   u = fx x_d + cx,  v = fy y_d + cy
// identical to cv::projectPoints with distCoeffs (k1, k2, p1, p2, k3).
//
// A polynomial distortion is only a valid lens model up to the radius where
// the radial map r ↦ r (1 + k1 r² + k2 r⁴ + k3 r⁶) stops increasing; beyond it
// the model folds back, and points far outside the field of view would land
// inside the image. Project() rejects those points (max_undistorted_radius()),
// and the constructor warns when the fold lies inside the image.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

namespace traverse {

using Matrix2x3d = Eigen::Matrix<double, 2, 3>;

// Brown–Conrady coefficients, in OpenCV's order (k1, k2, p1, p2, k3).
struct BrownConrady {
  double k1 = 0.0;  // radial, r²
  double k2 = 0.0;  // radial, r⁴
  double p1 = 0.0;  // tangential (decentering)
  double p2 = 0.0;  // tangential (decentering)
  double k3 = 0.0;  // radial, r⁶

  bool IsZero() const { return k1 == 0.0 && k2 == 0.0 && p1 == 0.0 && p2 == 0.0 && k3 == 0.0; }
};

// The largest image a camera may have (width x height): 100 megapixels.
inline constexpr int64_t kMaxPinholePixels = 100'000'000;

class PinholeCamera {
 public:
  // Throws Error(source, field, ...) unless fx, fy > 0, cx, cy and the
  // distortion are finite, and width, height > 0. `source` names where the
  // parameters came from (a calibration file) for the message.
  PinholeCamera(double fx, double fy, double cx, double cy, int width, int height,
                const BrownConrady& distortion = {}, const std::string& source = "pinhole camera");

  double fx() const { return fx_; }
  double fy() const { return fy_; }
  double cx() const { return cx_; }
  double cy() const { return cy_; }
  int width() const { return width_; }
  int height() const { return height_; }
  const BrownConrady& distortion() const { return distortion_; }
  bool HasDistortion() const { return !distortion_.IsZero(); }
  // Largest normalised radius |(x, y)| where the radial distortion is still
  // monotonic (infinity if it always is). Project() rejects points beyond it.
  double max_undistorted_radius() const;

  // Pixel of a point in the camera frame; nullopt if z <= 0 or the point lies
  // beyond max_undistorted_radius().
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& p_in_camera) const;
  // The same without either check; requires z > 0.
  Eigen::Vector2d ProjectUnchecked(const Eigen::Vector3d& p_in_camera) const;
  // d pixel / d p_in_camera, including the distortion. Requires z > 0 (checked).
  Matrix2x3d ProjectionJacobian(const Eigen::Vector3d& p_in_camera) const;

  // Viewing ray of a pixel on the normalised plane, (x, y, 1), undistorted by
  // Undistort().
  Eigen::Vector3d Unproject(const Eigen::Vector2d& pixel) const;

  // Normalised undistorted -> distorted coordinates, with the 2×2 Jacobian
  // d distorted / d undistorted if `jacobian` is given.
  Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted, Eigen::Matrix2d* jacobian = nullptr) const;
  // Inverse of Distort() by Newton's method on the 2×2 distortion map, with a
  // backtracking step so that it cannot diverge; iterates until the Newton
  // step is below 1e-12 (normalised units), i.e. to machine precision, within
  // 50 iterations. For a point with no preimage inside the monotonic radius
  // (beyond the fold), returns the closest iterate found.
  Eigen::Vector2d Undistort(const Eigen::Vector2d& distorted) const;

  // [fx 0 cx; 0 fy cy; 0 0 1].
  Eigen::Matrix3d K() const;
  // K as a 3×3 CV_64F matrix and the distortion as a 1×5 CV_64F row
  // (k1, k2, p1, p2, k3), for OpenCV's cameraMatrix / distCoeffs arguments.
  cv::Mat CvCameraMatrix() const;
  cv::Mat CvDistCoeffs() const;

  // True if the pixel lies at least `border` pixels inside the image edge
  // [-0.5, width - 0.5) × [-0.5, height - 0.5). False for NaN.
  bool InImage(const Eigen::Vector2d& pixel, double border = 0.0) const;

 private:
  double fx_;
  double fy_;
  double cx_;
  double cy_;
  int width_;
  int height_;
  BrownConrady distortion_;
  double max_radius2_;  // squared fold radius, see max_undistorted_radius()
};

}  // namespace traverse
