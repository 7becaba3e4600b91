// Visual servoing of a low-cost rover on tracked landmarks (landmark_tracker.h):
// a proportional steering law toward the landmarks' centroid, a monocular
// range estimate from the spread of two landmarks, and the rule that stops
// the approach at a commanded stand-off. One fixed forward camera, no mast,
// no stereo.
//
//   tracker.Designate(image0, {p1, p2});                       // landmark_tracker.h
//   SteeringController steer(fx, cx, {.gain = 0.5});
//   MonocularRange range(p1.x(), p2.x(), d0_m);                // d0_m: the known initial range
//   ApproachOptions approach{.standoff_m = 1.0};
//   double d_m = d0_m;
//   loop:
//     const std::vector<LandmarkState>& lm = tracker.Update(image, range.Scale(d_m));
//     std::optional<double> d = range.Range(lm[0], lm[1]);      // nullopt once one is lost
//     if (!d || StandoffReached(*d, approach.standoff_m)) stop;
//     d_m = *d;
//     std::optional<double> alpha = steer.Steer(lm);           // turn by alpha [rad], + toward +u
//     drive NextStep(d_m, approach) metres along the new heading;
//
// Conventions. x_i = u_i − cx is a landmark's horizontal offset from the
// principal point [px], positive to the right of the image centre. The
// steering angle α is positive for a turn toward +u: for a forward camera
// (x right, y down, z forward) on a rover whose body z is up, that is a
// turn to the right, i.e. clockwise seen from above and a DEcrease of the
// rover's counter-clockwise heading (DESIGN.md frames).
//
// The range D (MonocularRange). Under a pinhole, a point at camera-frame
// (X, Y, Z) images at x = fx · X / Z, so two points at one depth Z give
// x₂ − x₁ = fx (X₂ − X₁) / Z: the spread is inversely proportional to Z.
// With the range D₀ known at designation, C = D₀ · (x₂ − x₁)₀ and later
// D* = C / (x₂ − x₁). D is therefore the depth of the two landmarks along
// the camera's optical axis (the camera-frame z of their midpoint), and
// the estimate is exact only while both stay at one depth on a line
// parallel to the image plane and the camera does not roll. What biases it:
//  - A yaw ψ between the landmarks' line and the image plane at designation
//    makes the spread 1 / cos²ψ larger and the midpoint's depth cos ψ
//    smaller than for the same line seen square on: C is too large by
//    1 / cos ψ (0.4 % at 5°, 1.5 % at 10°), so a rover that then faces the
//    line squarely overestimates D by that factor and stops that much too
//    close. Designate facing the landmarks, or turn first.
//  - Landmarks at different depths (δ apart): the spread is the difference
//    of two perspective terms and D* is off by ~δ/2 · (X₁ + X₂)/(X₂ − X₁).
//  - A camera roll φ shrinks the horizontal spread by cos φ (D* too large
//    by 1 / cos φ: 0.06 % at 2°).
//  - Tracking noise: σ_x in px gives σ_D / D = √2 σ_x / (x₂ − x₁); the
//    spread grows as the rover approaches, so the estimate sharpens.
//  - Lens distortion: undistort the pixels first; the formula is pinhole.
#pragma once

#include <optional>
#include <vector>

#include "traverse/tracking/landmark_tracker.h"

namespace traverse {

struct SteeringControllerOptions {
  // k₁: the fraction of the centroid's bearing turned per step,
  // dimensionless, in (0, 2]; 1 turns the whole bearing at once, less
  // damps the tracking noise and the camera's roll on rough ground.
  double gain = 0.5;
  // |α| is clamped to this [rad], in (0, π/2]: a rover's largest turn per step.
  double max_steer_rad = 0.35;
  // Throws OptionError("SteeringControllerOptions", field, expectation).
  void Check() const;
};

// α = k₁ · k₂ · mean(x_i), x_i = u_i − cx over the tracked landmarks, with
// k₂ the angle per pixel: 1 / fx [rad/px] for a pinhole (the bearing of a
// small offset x is atan(x / fx) ≈ x / fx), clamped to ±max_steer_rad.
class SteeringController {
 public:
  // fx and cx of the camera [px] (fx > 0); throws Error / OptionError.
  SteeringController(double fx_px, double cx_px, const SteeringControllerOptions& options = {});

  // The steering angle [rad] (+ toward +u) from the tracked landmarks'
  // horizontal pixel coordinates; nullopt when none is tracked.
  std::optional<double> Steer(const std::vector<LandmarkState>& landmarks) const;
  // The same from horizontal pixel coordinates u_i (nullopt when empty).
  std::optional<double> Steer(const std::vector<double>& u_px) const;

  double angle_per_px() const { return k2_; }  // k₂ [rad/px]
  double gain() const { return options_.gain; }

 private:
  double k2_;
  double cx_;
  SteeringControllerOptions options_;
};

// D* ≈ C / (x₂ − x₁), C = D₀ · (x₂ − x₁)₀ (see the header comment for what
// D is and what biases it). Differences of u and of x = u − cx are the same,
// so the principal point is not needed.
class MonocularRange {
 public:
  // u1, u2: the two landmarks' horizontal pixels at designation; D₀ the
  // known range then [m], > 0. Throws Error("--landmarks", "", ...) when
  // |u2 − u1| < min_separation_px (too close in the image: the estimate's
  // relative error is √2 σ_x / |u2 − u1|), or Error naming initial_range_m.
  MonocularRange(double u1_px, double u2_px, double initial_range_m, double min_separation_px = 10.0);

  // D* [m] from the current horizontal pixels; nullopt when the spread has
  // collapsed or changed sign (a landmark lost its way: no range).
  std::optional<double> Range(double u1_px, double u2_px) const;
  // The same from two landmark states; nullopt when either is lost.
  std::optional<double> Range(const LandmarkState& a, const LandmarkState& b) const;
  // The landmarks' expected image scale at range D, D₀ / D (for
  // LandmarkTracker::Update), clamped to [0.1, 20].
  double Scale(double range_m) const;

  double constant() const { return c_; }  // C [m·px], signed as (u2 − u1)₀
  double initial_range() const { return d0_; }

 private:
  double c_;
  double d0_;
  double min_separation_px_;
};

// The stop rule: true once the range estimate has reached the commanded
// stand-off (D* <= standoff_m).
bool StandoffReached(double range_m, double standoff_m);

struct ApproachOptions {
  // The commanded stand-off distance, in the range estimate's D [m], > 0.
  double standoff_m = 1.0;
  // The forward step is `fraction` of the remaining D* − standoff,
  // clamped to [min_step_m, max_step_m] [m], 0 < min <= max; fraction in
  // (0, 1]. Below 1 the steps shrink toward the goal: the estimate cannot
  // overshoot by more than min_step_m, as long as a step shortens D by at
  // most its length (driving along the optical axis or at an angle to it).
  double max_step_m = 0.1;
  double min_step_m = 0.005;
  double fraction = 0.5;
  // Throws OptionError("ApproachOptions", field, expectation).
  void Check() const;
};

// The next forward step [m] from the range estimate: 0 when the stand-off
// is reached (StandoffReached), else clamp(fraction · (D* − standoff),
// min_step_m, max_step_m).
double NextStep(double range_m, const ApproachOptions& options);

}  // namespace traverse
