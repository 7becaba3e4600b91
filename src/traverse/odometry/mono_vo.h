// Monocular direct visual odometry over flat ground: the camera's 6-DoF
// motion maximises the likelihood of the intensity differences at many
// high-gradient observation points on a planar surface model, without
// feature correspondences or optical flow.
//
//   GroundPatch patch = MakeGroundPatch(PlaneFromRover(rover_from_camera, 0.0), camera, {});
//   MonoVisualOdometry vo(camera, patch, MonoVoOptions{});
//   MonoVoStep first = vo.Process(0, image0);         // seeds the surface model
//   MonoVoStep step  = vo.Process(1, image1);         // step.motion: ref_from_cur
//
// The model. A rectangle of two triangles (default 40 × 30 cm) lies on the
// ground plane; at seeding its pose in the camera frame is the t0 pose
// (from the flat-ground assumption and rover_from_camera, or from a
// chessboard lying on the ground in the first image). Observation points
// are the reference image's pixels on the rectangle whose gradient
// magnitude exceeds a threshold (default 12 DN/px), each stored with its
// triangle, barycentric coordinates, intensity and gradient, per level of
// an image pyramid.
//
// The estimate. With the reference intensities I₀ᵢ, the current image I₁,
// the motion T = cur_from_ref and the points Xᵢ on the model, the
// intensity difference FDᵢ = I₀ᵢ − (a·I₁(π(T Xᵢ)) + b) is linearised in
// the six motion parameters δ (T ← Exp(δ)·T, geometry/se3.h) and a global
// gain a and offset b (illumination changes between frames):
//   FD ≈ O·ΔB,  Oᵢ = [ ½(∇I₀ᵢ + a∇I₁)·∂π/∂X·∂X/∂δ,  I₁(π(T Xᵢ)),  1 ],
// with the gradient averaged between the stored and the current image
// (second-order minimisation), ∂π/∂X from the focal length and the point's
// position in the current camera, and ∂X/∂δ = [I, −[X]×]. The linearised
// maximum-likelihood step ΔB = (OᵀWO)⁻¹ OᵀW FD (W: Huber weights, identity
// when huber_k = 0) is iterated to convergence with Levenberg-Marquardt
// damping, coarse to fine over the pyramid, so that inter-frame motions of
// tens of pixels converge. On the coarse levels the gain and offset match
// the first two moments of the sampled and the stored intensities instead
// (a least-squares gain is meaningless while the images are misaligned);
// at full resolution they are estimated jointly with the motion.
//
// The plane's tilt (optional, plane_tilt_sigma_deg > 0). The points are
// then Xᵢ(n) = X⁰ᵢ·d/(n·X⁰ᵢ): on their reference rays and on the plane of
// normal n at the seed plane's distance d, so the scale stays tied to the
// known camera height. Two more columns of O, −(Xᵢ·bₖ)/d · ∂I/∂X·R Xᵢ for
// n ← n + τ₁b₁ + τ₂b₂ (b ⟂ n), and a Gaussian prior on τ about the seed
// plane estimate the bank and grade with the motion: a camera whose pitch
// to the ground is off by a degree otherwise scales every step (~12 % for a
// forward camera 1.65 m over a road, the model 9 m ahead, 1.5° off).
//
// Starts. The prior, else constant velocity; with neither (the first step,
// after a failure) the three best of a grid of translations along the
// direction of travel and turns about the up axis, on the coarsest level,
// keeping the best fit; a step whose residual is far above the recent
// steps' is estimated again from there.
//
// Re-seeding. When a vertex of the model leaves the field of view of the
// current frame, or before its image would be scaled by more than 1.2× at
// the next frame if the motion goes on (a forward camera closing in on the
// model), the current frame becomes the reference: the model is put back at
// its t0 pose relative to the camera and new observation points are
// selected from the current image. Motions are always ref_from_cur of the
// camera with respect to the reference (step.reference_id).
//
// Failures (never a silent wrong answer): a frame without enough
// observation points on the model (textureless, black) or one where the
// estimate does not converge to a small residual is reported with ok =
// false and a reason; the caller falls back (odometry/vo_runner.h). A
// plane behind the camera or a model outside the image is bad input
// (traverse::Error from MakeGroundPatch).
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>

#include "traverse/camera/pinhole.h"
#include "traverse/geometry/rigid3.h"

namespace traverse {

class OptionsBinder;

// A plane n·X = d in the camera frame, n unit, d > 0: the camera's distance
// to the plane (n points away from the camera).
struct CameraPlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double distance = 1.0;
};

// The ground z = ground_height (rover frame) seen from a camera at
// rover_from_camera. Throws Error(source, "rover_from_camera", ...) when the
// camera is not above the ground.
CameraPlane PlaneFromRover(const Rigid3d& rover_from_camera, double ground_height_m,
                           const std::string& source = "dataset.json");

// The plane of a chessboard lying on the ground, from its inner corners
// found in `image` (OpenCV findChessboardCorners + cornerSubPix + solvePnP).
// Throws Error(source, ...) when the board is not found, OptionError
// ("OdometryRunOptions", target_cols/target_rows/target_square_m) for a bad board size.
CameraPlane PlaneFromChessboard(const cv::Mat& image, const PinholeCamera& camera, int inner_cols, int inner_rows,
                                double square_m, const std::string& source);

struct GroundPatchOptions {
  double width_m = 0.4;   // across the line of sight (image horizontal)
  double depth_m = 0.3;   // along the line of sight, on the ground
  // Horizontal distance on the plane from the camera's foot point to the
  // patch centre along the line of sight [m]; 0: centre where the optical
  // axis meets the plane (needs a camera looking down).
  double distance_m = 0.0;
  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("GroundPatchOptions", field, ...)
};

// The surface model: a rectangle of two triangles (v0 v1 v2) and (v0 v2 v3)
// in the camera frame.
struct GroundPatch {
  CameraPlane plane;
  std::array<Eigen::Vector3d, 4> vertices;
};

// The rectangle on `plane` in front of `camera`. Throws OptionError("GroundPatchOptions", ...)
// when its centre or a vertex is behind the camera or outside the image.
GroundPatch MakeGroundPatch(const CameraPlane& plane, const PinholeCamera& camera, const GroundPatchOptions& options);

struct MonoVoOptions {
  GroundPatchOptions patch;
  // Observation points: gradient magnitude above this [DN/px] (central
  // differences), at every pyramid level.
  float min_gradient = 12.0f;
  // At most this many points at full resolution (0: all), taken evenly.
  int max_points = 0;
  // A model with fewer points than this cannot be used (textureless frame).
  int min_points = 200;
  // Gaussian blur of each frame before the gradients [px]: suppresses the
  // detail that bilinear interpolation cannot reproduce between pixels.
  double blur_sigma_px = 0.0;
  int pyramid_levels = 4;       // levels including full resolution
  int max_iterations = 30;      // per level
  // Converged when the step moves every model point by less than this [px].
  double convergence_px = 1e-3;
  // Huber threshold in units of the residual's robust sigma; 0: plain
  // least squares.
  double huber_k = 1.5;
  bool estimate_gain = true;  // joint global gain and offset
  // Without a prior or a motion history (the first step, or after a
  // failure) the estimate starts from the best of translations along the
  // direction of travel (set_rover_from_camera) of up to this fraction of the
  // model's distance, compared on the coarsest level; 0: start at rest.
  double search_range = 0.2;
  // ... and of turns about the rover's up axis of up to ± this [deg] (5 per
  // translation; 0: translations only).
  double search_yaw_deg = 4.0;
  // A step whose residual RMS is over 1.5× the recent steps' is estimated
  // again from the searched start, keeping the better fit (needs
  // search_range > 0).
  bool retry_outliers = true;
  // A frame whose final residual RMS exceeds this [DN], or where fewer
  // than min_visible_fraction of the points project into the image, failed.
  double max_residual_dn = 20.0;
  double min_visible_fraction = 0.5;
  // Frames with a grey-level spread below this are black [DN].
  double min_image_stddev = 2.0;
  // > 0: the plane's tilt (bank and grade, 2 unknowns) is estimated with
  // the motion in every step, at the seed plane's distance (so the scale
  // stays tied to the known camera height), with a Gaussian prior of this
  // standard deviation [deg] about the seed plane; 0: the plane is fixed.
  // For a forward-looking camera over a road, whose pitch to the road is
  // not known to a degree.
  double plane_tilt_sigma_deg = 0.0;
  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("MonoVoOptions", field, ...)
};

// What one call to Process() did.
struct MonoVoStep {
  bool ok = false;
  bool first = false;          // the model was seeded on this frame: nothing to estimate
  std::string reason;          // why not, when !ok and !first
  int64_t reference_id = -1;   // the frame `motion` is relative to
  bool reseeded = false;       // this frame is the new reference
  bool searched = false;       // the start came from the search grid (translations and turns)
  bool retried = false;        // estimated twice: the first fit's residual was far above the recent ones
  Rigid3d motion;              // ref_from_cur of the camera, when ok
  int points = 0;              // observation points used at full resolution
  int visible = 0;             // of those, projected into the current image
  int iterations = 0;          // Gauss-Newton iterations, all levels
  std::vector<int> level_iterations;  // coarse to fine
  double residual_rms_dn = 0.0;
  double gain = 1.0, offset_dn = 0.0;
  // The estimated plane relative to the seed plane [deg]: bank about the
  // line of sight, grade about the across axis (plane_tilt_sigma_deg > 0).
  std::optional<Eigen::Vector2d> plane_tilt_deg;
  double ms_total = 0.0;
  nlohmann::json ToJson() const;
};

// One row of the observation matrix's motion part: the derivative of the
// image intensity at the projection of X (in the current camera) with
// respect to a left perturbation δ = (ρ, φ) of cur_from_ref, for image
// gradient g = (gx, gy) at that projection:
//   g · ∂π/∂X · [I, −[X]×].
template <typename T>
inline void MotionObservationRow(T fx, T fy, T x, T y, T z, T gx, T gy, T* row) {
  const T iz = T(1) / z;
  const T a = gx * fx * iz, b = gy * fy * iz;
  const T c = -(a * x + b * y) * iz;  // d/dz
  row[0] = a;
  row[1] = b;
  row[2] = c;
  // ∂X/∂φ = −[X]×, columns (0, −z, y), (z, 0, −x), (−y, x, 0).
  row[3] = b * (-z) + c * y;
  row[4] = a * z - c * x;
  row[5] = -a * y + b * x;
}

// The plane tilt's two columns of the observation matrix. A reference point
// X on the plane n·X = d that stays on its ray while the normal moves to
// n + τ₁b₁ + τ₂b₂ (b ⟂ n) moves by ∂X/∂τₖ = −X (X·bₖ)/d, so with the motion
// row's translation part J_ρ = ∂I/∂X (current camera) the columns are
//   −(X·bₖ)/d · J_ρ·(R X),
// for R X = `rx, ry, rz` (the point rotated into the current camera) and
// X·bₖ = `xb1`, `xb2`.
template <typename T>
inline void PlaneTiltObservationRow(const T* motion_row, T rx, T ry, T rz, T xb1, T xb2, T d, T* row) {
  const T jr = motion_row[0] * rx + motion_row[1] * ry + motion_row[2] * rz;
  row[0] = -xb1 / d * jr;
  row[1] = -xb2 / d * jr;
}

class MonoVisualOdometry {
 public:
  // `camera` without distortion (undistort first); `seed_patch` the t0 pose
  // of the model.
  MonoVisualOdometry(const PinholeCamera& camera, const GroundPatch& seed_patch, const MonoVoOptions& options);
  ~MonoVisualOdometry();
  MonoVisualOdometry(const MonoVisualOdometry&) = delete;
  MonoVisualOdometry& operator=(const MonoVisualOdometry&) = delete;

  // Adds 8-bit grey frame `id`. `prior` (ref_from_cur of the camera), when
  // given, initialises the estimate; else the last frame's motion is
  // extrapolated (constant velocity).
  MonoVoStep Process(int64_t id, const cv::Mat& image, const std::optional<Rigid3d>& prior = std::nullopt);

  // The camera's mounting: the rover's x axis is the direction of travel
  // for the start search (MonoVoOptions::search_range).
  void set_rover_from_camera(const Rigid3d& rover_from_camera);

  int64_t reference_id() const;
  // The model's seed pose: where it lies in the reference camera frame (up
  // to the estimated tilt when plane_tilt_sigma_deg > 0).
  const GroundPatch& patch() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace traverse
