// CAHV / CAHVOR / CAHVORE camera models, as used by Mars rover cameras
// (Yakimovsky & Cunningham 1978; Gennery 2001, 2006).
//
// The model maps a point P in its reference frame (for MSL labels, e.g. the
// rover navigation frame) to image coordinates (x = sample, y = line):
//   CAHV:     x = (P-C)·H / (P-C)·A,  y = (P-C)·V / (P-C)·A
//   CAHVOR:   radial distortion about the optical axis O with coefficients
//             R = (r0, r1, r2) applied before the CAHV projection
//   CAHVORE:  additionally an entrance pupil that moves along O with the
//             field angle (E = (e0, e1, e2)) and a linearity parameter
//             (1 = perspective, 0 = fisheye, other values general).
//
//   CahvorCamera cam(params, 1024, 1024);
//   std::optional<Eigen::Vector2d> px = cam.Project(p_in_rover_nav);
//   CameraRay ray = cam.Unproject(*px);
#pragma once

#include <optional>
#include <string>

#include <Eigen/Core>

#include "traverse/camera/pinhole.h"
#include "traverse/geometry/rigid3.h"

namespace traverse {

enum class CahvorType { kCahv, kCahvor, kCahvore };

// The parameters as stored in PDS labels (MODEL_COMPONENT_1..9).
struct CahvorParams {
  CahvorType type = CahvorType::kCahvor;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();   // camera centre [m]
  Eigen::Vector3d a = Eigen::Vector3d::UnitZ();  // axis, unit vector
  Eigen::Vector3d h = Eigen::Vector3d::UnitX();  // horizontal vector [px]
  Eigen::Vector3d v = Eigen::Vector3d::UnitY();  // vertical vector [px]
  Eigen::Vector3d o = Eigen::Vector3d::UnitZ();  // optical axis, unit vector (CAHVOR/E)
  Eigen::Vector3d r = Eigen::Vector3d::Zero();   // radial distortion r0, r1, r2 (CAHVOR/E)
  Eigen::Vector3d e = Eigen::Vector3d::Zero();   // entrance-pupil terms e0, e1, e2 [m] (CAHVORE)
  double linearity = 1.0;                        // CAHVORE: 1 perspective, 0 fisheye
};

// A viewing ray in the model's reference frame. For CAHV and CAHVOR the
// origin is C; for CAHVORE it is the entrance pupil, which moves along O with
// the field angle.
struct CameraRay {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();      // [m]
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // unit vector

  Eigen::Vector3d PointAt(double distance) const { return origin + distance * direction; }
};

// The CAHV core of a model as a pinhole camera (CahvorCamera::Linearize()).
struct CahvLinearization {
  double hs;  // |A×H|, horizontal focal length [px]
  double hc;  // A·H, principal point sample [px]
  double vs;  // |A×V|, vertical focal length [px]
  double vc;  // A·V, principal point line [px]
  // Angle between H' and V' minus 90° [rad]; the skew the pinhole drops.
  double non_orthogonality;
  PinholeCamera camera;           // fx = hs, fy = vs, cx = hc, cy = vc, no distortion
  Rigid3d reference_from_camera;  // camera axes x ≈ H', y ≈ V', z = A; origin C
};

// Projection and back-projection for CAHV, CAHVOR and CAHVORE (params.type).
//
//   CahvorCamera navcam(params_from_label, 1024, 1024, "NLB_...LBL");
//   std::optional<Eigen::Vector2d> px = navcam.Project(p_in_rover_nav);
//   CameraRay ray = navcam.Unproject({512.0, 300.0});
//   Eigen::Vector3d p = ray.PointAt(5.0);   // projects back to (512, 300)
//
// Image coordinates are the model's own, x = sample, y = line, used as is (no
// half-pixel shift); the linearised pinhole camera uses the same coordinates.
//
// The maths (p = P - C throughout):
//  CAHV (Yakimovsky & Cunningham 1978, "A system for extracting
//  three-dimensional measurements from a stereo pair of TV cameras"):
//    x = p·H / p·A, y = p·V / p·A. Back-projection: the ray is orthogonal to
//    H - x A and V - y A, so it is their cross product (sign: towards +A).
//  CAHVOR (Gennery 2001, "Least-squares camera calibration including lens
//  distortion and automatic editing of calibration points"): with
//    ζ = p·O, λ = p - ζ O, τ = |λ|²/ζ², μ = r0 + r1 τ + r2 τ²,
//  the CAHV projection of p' = p + μ λ. Writing t = |λ|/ζ (tangent of the
//  field angle), the distortion maps t ↦ D(t) = t (1 + r0 + r1 t² + r2 t⁴);
//  back-projection inverts D by safeguarded Newton. D is a valid lens model
//  only while it increases: points beyond the first zero of D' do not project
//  (they would fold back into the image), pixels beyond D there back-project
//  to the edge of that field.
//  CAHVORE (Gennery 2006, "Generalized camera calibration including fish-eye
//  lenses"): the entrance pupil sits at C + s(θ) O, s(θ) = (θ/sin θ - 1)
//  (e0 + e1 θ² + e2 θ⁴), for the incidence angle θ to O, which solves
//    f(θ) = ζ sin θ - L cos θ - (θ - sin θ) E(θ) = 0,  L = |λ|
//  (Newton from atan2(L, ζ)). The linearity Λ maps θ to
//    χ = tan(Λθ)/Λ (Λ > 0), sin(Λθ)/Λ (Λ < 0), θ (Λ = 0)
//  (1 perspective, 0 equidistant fisheye, -1 orthographic), the radial
//  distortion acts on χ as D(χ), and the CAHV projection is taken of
//    p'' = O + (1 + μ(χ)) (χ/L) λ,
//  which is Gennery's (L/χ) O + (1 + μ) λ divided by L/χ > 0: the same pixel,
//  but with the small-angle limit χ/L → 1/ζ explicit. With E = 0 and Λ = 1 it
//  reduces to CAHVOR. A CAHVORE camera can see beyond 90° from O. E(θ) is a
//  fit over the calibrated field, and extrapolated far beyond it the pupil
//  can move metres, making points behind the camera "visible"; so CAHVORE
//  projects only points within 10° beyond the field angle of the image
//  border, where f has a single root.
//
// The constructor normalises A (scaling H and V by 1/|A|, which leaves the
// CAHV projection unchanged) and O (a direction) so that the formulas above
// are exact, and throws Error(source, field, ...) for: non-positive image
// size or one above 100 megapixels, non-finite values, |A| or |O| not within 1e-3 of 1, H or V parallel to
// A, H' × V' not along +A (not a right-handed x-right / y-down image),
// O·A < 0.5 (O more than 60° from A), or 1 + r0 <= 0; and for parameters
// no camera has, whose arithmetic would overflow: focal lengths |A×H|, |A×V|
// outside [1, 1e6] px, image centres A·H, A·V beyond ±1e6 px, |C| > 1e7 m,
// R or E terms beyond ±1e3, |linearity| > 2, and for CAHV/CAHVOR image
// corners more than 85° from A or O.
class CahvorCamera {
 public:
  CahvorCamera(const CahvorParams& params, int width, int height, const std::string& source = "CAHVOR model");

  const CahvorParams& params() const { return params_; }
  CahvorType type() const { return params_.type; }
  int width() const { return width_; }
  int height() const { return height_; }

  // Image coordinates of a point in the reference frame, and the 2×3
  // Jacobian d(x, y)/dP if `jacobian` is given (analytic; for CAHVORE by
  // implicit differentiation of f(θ) = 0: dθ/dζ = -sin θ / f', dθ/dL =
  // cos θ / f'). nullopt if the point is behind the camera (ζ <= 0 for
  // CAHV/CAHVOR, p'·A <= 0 for all) or outside the model's valid field (see
  // above), or if CAHVORE's θ iteration does not converge.
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& p_in_reference,
                                         Matrix2x3d* jacobian = nullptr) const;
  // The Jacobian alone; requires that the point projects (checked).
  Matrix2x3d ProjectionJacobian(const Eigen::Vector3d& p_in_reference) const;

  // Viewing ray through an image point.
  CameraRay Unproject(const Eigen::Vector2d& pixel) const;

  // The CAHV core (H, V, A; O, R, E ignored) as a pinhole camera: hs = |A×H|,
  // hc = A·H, vs = |A×V|, vc = A·V, H' = (H - hc A)/hs, V' = (V - vc A)/vs.
  // H' and V' are made orthogonal by rotating each by half their deviation
  // from 90° within the image plane (the smallest symmetric change); the
  // deviation is reported. Exact for a CAHV model with H' ⊥ V'; for CAHVOR(E)
  // a first approximation, best near the principal point.
  CahvLinearization Linearize() const;

  // True if the point lies at least `border` pixels inside
  // [-0.5, width - 0.5) × [-0.5, height - 0.5), as PinholeCamera::InImage.
  bool InImage(const Eigen::Vector2d& pixel, double border = 0.0) const;

 private:
  // p ↦ the point p' (CAHVOR) or p'' (CAHVORE) handed to the CAHV
  // projection, with d p'/dp if `jacobian`; false if it does not project.
  bool DistortCahvor(const Eigen::Vector3d& p, Eigen::Vector3d* out, Eigen::Matrix3d* jacobian) const;
  bool DistortCahvore(const Eigen::Vector3d& p, Eigen::Vector3d* out, Eigen::Matrix3d* jacobian) const;
  double ChiFromTheta(double theta) const;
  double ThetaFromChi(double chi) const;

  CahvorParams params_;
  int width_;
  int height_;
  Eigen::Vector3d c_, a_, h_, v_, o_;  // a_, o_ unit; h_, v_ scaled by 1/|A|
  Eigen::Vector3d r_, e_;
  double linearity_;
  double max_tan_;    // D(t) increases for t in [0, max_tan_) (infinity if always)
  double max_theta_;  // CAHVORE: largest field angle the linearity map covers
  double max_chi_;    // CAHVORE: min(max_tan_, χ(max_theta_))
  double max_field_angle_;  // CAHVORE: field angle of the image border + 10°, <= max_theta_
};

// The CAHV model (type kCahv, O = A, R = 0) of a distortion-free pinhole
// camera at `reference_from_camera`: A = z, H = fx x + cx A, V = fy y + cy A,
// C = the camera centre, with x, y, z the camera axes in the reference frame.
// Linearize() inverts it exactly. Requires !camera.HasDistortion() (checked).
CahvorParams CahvFromPinhole(const PinholeCamera& camera, const Rigid3d& reference_from_camera);

}  // namespace traverse
