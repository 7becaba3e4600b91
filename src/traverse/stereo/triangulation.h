// Triangulation of matches in a rectified stereo pair, with the 3×3
// covariance of each point from pixel noise.
//
//   RectifiedGeometry geometry = RectifiedGeometry::FromRectifiedStereo(rect);
//   TriangulationOptions options;                     // σ = 0.5 px, d ≥ 1 px
//   TriangulatedPoint p = Triangulate(geometry, {u_l, v_l, u_r, v_r}, options);
//   if (p.status == TriangulationStatus::kOk) {
//     Eigen::Matrix3d weight = p.covariance.inverse();  // the point's weight in motion estimation
//   }
//
// Model (rectified pair, both cameras with focal lengths fx, fy and principal
// point (cu, cv); the right camera centre at (+b, 0, 0) in the left camera
// frame, x right, y down, z forward). With disparity d = u_L − u_R and the
// row v̄ = (v_L + v_R) / 2:
//
//   z = fx b / d,   x = b (u_L − cu) / d,   y = (fx / fy) b (v̄ − cv) / d.     (1)
//
// For independent isotropic pixel noise of standard deviation σ on the four
// measurements m = (u_L, v_L, u_R, v_R) this is the maximum-likelihood point:
// (u_L, u_R) determine (x, z) exactly and the two row measurements of the same
// y are averaged. Its covariance is the first-order propagation of the pixel
// covariance σ² I₄ through (1) (Matthies & Shafer 1987, "Error modeling in
// stereo navigation", IEEE J. Robotics and Automation 3(3): 3D Gaussian
// error ellipsoids from linearised triangulation; here in closed form for the
// rectified pair):
//
//   Σ = σ² J Jᵀ,   J = ∂(x, y, z)/∂(u_L, v_L, u_R, v_R)
//
//           ⎡ −b (u_R − cu)/d²    0            b (u_L − cu)/d²   0          ⎤
//     J  =  ⎢ −y / d              z/(2 fy)     y / d             z/(2 fy)   ⎥   (2)
//           ⎣ −fx b / d²          0            fx b / d²         0          ⎦
//
// so the depth standard deviation is σ_z = √2 σ z² / (fx b): it grows with the
// square of range, and far points are long thin ellipsoids along the viewing
// ray. Without a right-image row (v_R unknown) the y column uses v_L alone
// (∂y/∂v_L = z / fy).
//
// The first-order model is good while σ_d / d = √2 σ / d is small; at a
// disparity of a few σ the depth distribution is visibly skewed (range is
// biased long, Matthies & Shafer §III). `min_disparity_px` is the place to
// decide how far to trust it.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "traverse/camera/stereo_rig.h"

namespace traverse {

class OptionsBinder;

// Intrinsics of a rectified stereo pair: what triangulation needs.
struct RectifiedGeometry {
  double fx_px = 0.0;       // focal length along u, pixels (> 0)
  double fy_px = 0.0;       // focal length along v, pixels (> 0)
  double cu_px = 0.0;       // principal point column, pixels
  double cv_px = 0.0;       // principal point row, pixels
  double baseline_m = 0.0;  // right camera centre at (+baseline, 0, 0) in the left frame, metres (> 0)

  // The rectified left camera of `rect` (fx, fy, cx, cy) and its baseline.
  static RectifiedGeometry FromRectifiedStereo(const RectifiedStereo& rect);
  // fx > 0, fy > 0, baseline > 0, all finite.
  bool IsValid() const;
};

// One stereo match in the rectified pair, in pixels (OpenCV convention: the
// centre of pixel (0, 0) is (0, 0)).
struct StereoObservation {
  double u_left = 0.0;
  double v_left = 0.0;
  double u_right = 0.0;
  double v_right = 0.0;  // ignored unless TriangulationOptions::use_right_row
};

struct TriangulationOptions {
  // Standard deviation of the (isotropic, independent) pixel noise on every
  // image coordinate, pixels (> 0).
  double pixel_sigma_px = 0.5;
  // Matches with disparity u_L − u_R below this are rejected, pixels (> 0).
  // 1 px keeps points out to fx b metres (93 m on the Devon rig) whose depth
  // is uncertain by ~70 % at σ = 0.5 px; the motion estimator weights them
  // accordingly, but raise it if the first-order model matters more than
  // the extra rotation constraints from far points.
  double min_disparity_px = 1.0;
  // Matches whose rows differ by more than this are rejected as off the
  // epipolar line, pixels (> 0; only with use_right_row). For true matches
  // v_L − v_R ~ N(0, 2σ²): the default 2 px is 2.8σ at σ = 0.5 px.
  double max_row_difference_px = 2.0;
  // Average v_L and v_R for the row (true) or use v_L alone (false).
  bool use_right_row = true;

  // Throws OptionError("TriangulationOptions", field, ...).
  void Check() const;
  // --pixel-sigma, --min-disparity, --max-row-difference.
  void Bind(OptionsBinder& binder);
};

enum class TriangulationStatus : uint8_t {
  kOk = 0,
  kNonFinite,             // a coordinate is NaN or infinite
  kNonPositiveDisparity,  // u_L − u_R ≤ 0: no finite depth in front of the rig
  kBelowMinDisparity,     // 0 < u_L − u_R < min_disparity_px
  kRowMismatch,           // |v_L − v_R| > max_row_difference_px
};
inline constexpr int kNumTriangulationStatus = 5;

// "ok", "non-finite coordinate", "non-positive disparity", ...
const char* TriangulationStatusName(TriangulationStatus status);

struct TriangulatedPoint {
  TriangulationStatus status = TriangulationStatus::kOk;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();           // left rectified camera frame, metres
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();      // of `point`, m²
  double disparity_px = 0.0;
  bool ok() const { return status == TriangulationStatus::kOk; }
};

// Triangulates one match with equations (1), (2). Requires a valid geometry
// and options.Check() (both checked). Point and covariance are set only when
// status == kOk.
TriangulatedPoint Triangulate(const RectifiedGeometry& geometry, const StereoObservation& observation,
                              const TriangulationOptions& options);

// The Jacobian (2) of (x, y, z) with respect to (u_L, v_L, u_R, v_R) at
// `observation`; with use_right_row = false the v_R column is zero and the
// v_L column carries z / fy. Requires a positive disparity (checked).
Eigen::Matrix<double, 3, 4> TriangulationJacobian(const RectifiedGeometry& geometry,
                                                  const StereoObservation& observation, bool use_right_row);

// Projects a point in the left rectified frame (z > 0, checked) into both
// images: the noise-free observation, with v_right == v_left.
StereoObservation ProjectToStereo(const RectifiedGeometry& geometry, const Eigen::Vector3d& point_in_left);

// Triangulates every observation; entry i of the result describes match i.
struct TriangulationBatch {
  std::vector<TriangulatedPoint> points;
  // How many matches ended in each status, indexed by TriangulationStatus.
  int counts[kNumTriangulationStatus] = {};
  int num_ok() const { return counts[0]; }
};
TriangulationBatch TriangulateAll(const RectifiedGeometry& geometry, std::span<const StereoObservation> observations,
                                  const TriangulationOptions& options);

}  // namespace traverse
