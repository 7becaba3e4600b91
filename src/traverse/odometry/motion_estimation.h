// Stereo visual odometry motion estimation: the rigid motion between two
// stereo frames from 3D–3D correspondences of triangulated points with their
// 3×3 covariances — RANSAC with a minimal 3-point solver, then the
// maximum-likelihood weighted alignment of Matthies & Shafer (1987) as flown
// in the Mars Exploration Rovers' visual odometry (Cheng, Maimone & Matthies
// 2006, "Visual odometry on the Mars Exploration Rovers", IEEE Robotics &
// Automation Magazine 13(2); Maimone, Cheng & Matthies 2007, J. Field
// Robotics 24(3)).
//
// Per VO step, from the matched pixels of two rectified stereo frames:
//
//   StereoStepOptions options;                // σ = 0.5 px, RANSAC seed 0, ...
//   StereoStepResult step = EstimateStereoStep(geometry, frame1_obs, frame2_obs, options);
//   if (step.motion.success) {
//     // k_from_k1 with its 6×6 covariance, ready for geometry/covariance.h:
//     PoseWithCovariance k_from_k1{step.motion.cam1_from_cam2, step.motion.covariance};
//     world_from_cam = Compose(world_from_cam, k_from_k1);
//   } else {
//     log(step.motion.failure_reason);          // expected failure, never thrown
//   }
//
// or, with points already triangulated, EstimateStereoMotion(points1, cov1,
// points2, cov2, options).
//
// Model and conventions. Point i is seen at p₁ᵢ in camera frame 1 and at p₂ᵢ
// in camera frame 2 (the same static scene point), with covariances Σ₁ᵢ, Σ₂ᵢ.
// The motion is T = cam1_from_cam2 = (C, ρ): p₁ = C p₂ + ρ, so ρ is the
// position of camera 2's centre in camera 1's frame (+z = the camera moved
// forward). The residual is
//
//   εᵢ = p₁ᵢ − (C p₂ᵢ + ρ),   Cov(εᵢ) = Σ₁ᵢ + C Σ₂ᵢ Cᵀ = Wᵢ⁻¹.             (1)
//
// Eliminating the unknown true point positions from the joint Gaussian
// likelihood of (p₁ᵢ, p₂ᵢ) leaves exactly the cost (the profile likelihood;
// Matthies & Shafer 1987; the MER VO cost of Cheng et al. 2006)
//
//   J(C, ρ) = Σᵢ εᵢᵀ Wᵢ(C) εᵢ,                                               (2)
//
// minimised here by Gauss–Newton on SE(3) with left perturbations
// T ← ExpSE3(δ) T, δ = (δρ, δφ) (geometry/se3.h). Linearising (2) about T,
// with qᵢ = C p₂ᵢ + ρ, Aᵢ = [I₃, −[qᵢ]×] (so εᵢ(δ) ≈ εᵢ − Aᵢ δ),
// wᵢ = Wᵢ εᵢ and sᵢ = C Σ₂ᵢ Cᵀ wᵢ:
//
//   H = Σᵢ Aᵢᵀ Wᵢ Aᵢ,   g = Σᵢ Aᵢᵀ wᵢ + (0, Σᵢ sᵢ × wᵢ),   δ = H⁻¹ g.       (3)
//
// g is the exact (half, negated) gradient of (2), including the change of Wᵢ
// with C (the second term), so the fixed point is the true minimiser of (2)
// rather than that of a frozen-weight approximation; H is the Gauss–Newton
// information. Wᵢ is recomputed from the current C at every iteration. The
// iteration first runs without the second term of g (the classic iteratively
// reweighted form, robust from a distant start, converging quadratically for
// small residuals: 2–4 iterations from a RANSAC start), then with it once the
// steps are below 1 µm / 1 µrad; that term is O(σ / range) of the first, so
// the exact phase moves the estimate by a small fraction of its standard
// deviation, converging linearly (~1 digit per iteration) to step_tolerance.
// Every step is backtracked so that (2) never increases. At the solution,
// δ ~ N(0, H⁻¹) to first order:
//
//   StereoMotionResult::covariance = H⁻¹ is the covariance of the LEFT
//   perturbation of cam1_from_cam2, true = ExpSE3(δ) · estimate, with
//   δ = (ρ, φ) expressed in camera frame 1 — the convention of
//   geometry/covariance.h, so Compose(world_from_cam1, {cam1_from_cam2, cov})
//   propagates it along the trajectory unchanged.
//
// It is the covariance implied by the point covariances, not rescaled by the
// fit (see chi2_per_dof). It does not include the stereo range bias: E[z] of
// a triangulated point exceeds z by about (σ_d / d)² z, which biases the
// forward translation by about 3 (σ_d / d)² Δz (Sibley, Matthies & Sukhatme
// 2007); millimetres for points within ~10 m of the Devon rig.
//
// Robustness. RANSAC (Fischler & Bolles 1981) draws 3 correspondences, solves
// them in closed form (RigidFromPointPairs), and counts as inliers the points
// whose residual (1) passes the Mahalanobis gate εᵢᵀ Wᵢ εᵢ ≤ χ²₃(p): each
// point is judged by its own uncertainty, so a far point with a metre of depth
// uncertainty is not rejected for a 30 cm residual while a near point is.
// Samples that are degenerate (points closer than min_sample_separation_m or
// nearly collinear) or that violate the rigidity constraint — the three
// pairwise distances must agree between the frames within their propagated
// uncertainty, as in JPL's stereo ego-motion (Olson, Matthies, Schoppers &
// Maimone 2003, "Rover navigation using stereo ego-motion", Robotics and
// Autonomous Systems 43) — are skipped without scoring. Each hypothesis that
// beats the best raw inlier count is locally optimised (Chum, Matas & Kittler
// 2003): a few iterations of (3) on its inliers, re-gated, while the count
// grows. This matters on real data: a minimal sample of three noisy points is
// too rough a motion to gate the precise near points with, and on the Devon
// traverse plain RANSAC let a loose consensus of far points (whose
// covariances accept almost anything) win on 4 of 100 steps, with metre-level
// errors. Iterations stop adaptively once an all-inlier sample has been drawn
// with the requested confidence (N = log(1 − p) / log(1 − w³) for inlier
// ratio w). Everything is deterministic given the seed.
//
// The loop itself is the generic one of geometry/ransac.h (RansacLoop); this
// file supplies its estimator — the sample checks (degenerate → counted in
// num_degenerate_samples, rigidity → num_rigidity_rejected), the 3-point
// solver, the εᵀ W ε residuals gated at χ²₃, and the Gauss–Newton local
// optimisation — and maps RansacOptions / RansacReport onto it.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "traverse/geometry/ransac.h"
#include "traverse/geometry/rigid3.h"
#include "traverse/stereo/triangulation.h"

namespace traverse {

class OptionsBinder;

// ---------------------------------------------------------------------------
// Closed-form alignment.

// The rigid transform a_from_b minimising Σᵢ wᵢ |aᵢ − (R bᵢ + t)|², by the SVD
// of the weighted cross-covariance (Arun, Huang & Blostein 1987, "Least-squares
// fitting of two 3-D point sets", IEEE PAMI 9(5); with Umeyama's 1991
// correction so the result is a rotation, never a reflection). `weights` is
// empty (all 1) or one non-negative weight per pair. With exactly three pairs
// this is the minimal solver used by RANSAC.
//
// nullopt when the rotation is not unique: fewer than 3 pairs, zero total
// weight, or the points (with positive weight) collinear or coincident.
std::optional<Rigid3d> RigidFromPointPairs(std::span<const Eigen::Vector3d> points_a,
                                           std::span<const Eigen::Vector3d> points_b,
                                           std::span<const double> weights = {});

// ---------------------------------------------------------------------------
// Chi-square helpers for the Mahalanobis gates.

// P(X ≤ x) for X ~ χ²(dof), dof ≥ 1 (checked), x ≥ 0.
double ChiSquareCdf(double x, int dof);
// The x with ChiSquareCdf(x, dof) = p, 0 < p < 1 (checked); e.g. χ²₃(0.99) = 11.345.
double ChiSquareQuantile(double p, int dof);

// ---------------------------------------------------------------------------
// RANSAC.

struct RansacOptions {
  // The generic loop's settings (geometry/ransac.h): max_iterations (≥ 1;
  // degenerate and rigidity-rejected samples included), min_iterations drawn
  // before adaptive stopping (N = log(1 − p) / log(1 − w³), given the best
  // inlier ratio w so far), confidence p, local_optimization (Chum, Matas &
  // Kittler 2003, "Locally optimized RANSAC"; see the top of this file) and
  // random_seed. RansacRigidMotion sets its inlier_threshold (from
  // inlier_probability) and min_inliers itself.
  RansacLoopOptions loop{.min_iterations = 20};
  // Probability that a true correspondence passes the inlier gate under the
  // noise model; the gate is εᵀ W ε ≤ ChiSquareQuantile(p, 3) (11.34 for
  // 0.99). In (0, 1).
  double inlier_probability = 0.99;
  // Samples with two points closer than this (in either frame) are skipped,
  // metres (≥ 0).
  double min_sample_separation_m = 0.05;
  // Samples whose triangle is thinner than this — height over longest side,
  // in either frame — are skipped as nearly collinear; in [0, 0.866).
  double min_sample_aspect = 0.05;
  // Skip samples whose pairwise distances disagree between the frames by more
  // than the gate χ²₁(inlier_probability) allows under the points' covariances.
  bool rigidity_check = true;

  void Check() const;  // throws OptionError("RansacOptions" or "RansacLoopOptions", field, ...)
  // --ransac-max-iterations, --ransac-min-iterations, --ransac-confidence,
  // --ransac-inlier-probability, --ransac-seed.
  void Bind(OptionsBinder& binder);
};

struct RansacReport {
  bool success = false;
  std::string failure_reason;
  Rigid3d cam1_from_cam2;          // the best hypothesis (after local optimisation, if on)
  std::vector<bool> inlier_mask;   // under that hypothesis, one entry per correspondence
  int num_inliers = 0;
  int num_iterations = 0;          // samples drawn
  int num_degenerate_samples = 0;  // skipped: too close or nearly collinear
  int num_rigidity_rejected = 0;   // skipped: failed the rigidity check
  int num_local_optimizations = 0; // hypotheses refined by local optimisation
  double inlier_threshold = 0.0;   // the χ²₃ gate on εᵀ W ε
};

// RANSAC over correspondences (points1[i], points2[i]) with covariances.
// Requires equal sizes (checked). success = false (with a reason) when there
// are fewer than 3 correspondences, every sample was degenerate, or the best
// hypothesis has fewer than `min_inliers` inliers (≥ 3).
RansacReport RansacRigidMotion(std::span<const Eigen::Vector3d> points1, std::span<const Eigen::Matrix3d> covariances1,
                               std::span<const Eigen::Vector3d> points2, std::span<const Eigen::Matrix3d> covariances2,
                               const RansacOptions& options, int min_inliers = 3);

// ---------------------------------------------------------------------------
// Maximum-likelihood refinement.

struct MlRefinementOptions {
  // Gauss–Newton iterations at most, ≥ 1.
  int max_iterations = 30;
  // Converged when an update moves less than this: |δρ| in metres and |δφ|
  // in radians, both (> 0).
  double step_tolerance = 1e-10;

  void Check() const;
  // --ml-max-iterations.
  void Bind(OptionsBinder& binder);
};

struct MlRefinementReport {
  bool success = false;
  std::string failure_reason;
  Rigid3d cam1_from_cam2;
  Matrix6d covariance = Matrix6d::Zero();  // H⁻¹ of (3): left perturbation, (ρ, φ), frame 1
  int iterations = 0;
  bool converged = false;  // false: max_iterations reached (the estimate is still usable)
  double initial_cost = 0.0;  // J of (2) at the initial motion
  double final_cost = 0.0;    // J of (2) at the estimate
};

// Minimises (2) over the correspondences with inlier_mask[i] (empty: all)
// from `initial` by the iteration (3) with a backtracking step (the cost
// never increases). success = false when fewer than 3 correspondences are
// used, a covariance is not positive definite, or H is singular (the
// motion is unobservable, e.g. collinear points).
MlRefinementReport RefineMotionMaximumLikelihood(std::span<const Eigen::Vector3d> points1,
                                                 std::span<const Eigen::Matrix3d> covariances1,
                                                 std::span<const Eigen::Vector3d> points2,
                                                 std::span<const Eigen::Matrix3d> covariances2,
                                                 const std::vector<bool>& inlier_mask, const Rigid3d& initial,
                                                 const MlRefinementOptions& options);

// J of (2) at `cam1_from_cam2` over the masked correspondences (empty: all);
// +infinity if some Σ₁ᵢ + C Σ₂ᵢ Cᵀ is not positive definite.
double MotionCost(std::span<const Eigen::Vector3d> points1, std::span<const Eigen::Matrix3d> covariances1,
                  std::span<const Eigen::Vector3d> points2, std::span<const Eigen::Matrix3d> covariances2,
                  const std::vector<bool>& inlier_mask, const Rigid3d& cam1_from_cam2);

// ---------------------------------------------------------------------------
// RANSAC + maximum likelihood.

struct StereoMotionOptions {
  RansacOptions ransac;
  MlRefinementOptions refinement;
  // Fewest inliers for a motion to count as found, ≥ 3. Each inlier adds
  // three equations for six unknowns.
  int min_inliers = 10;
  // After refinement the inliers are re-gated under the refined motion and
  // the refinement repeated, until the set is stable or this many rounds, ≥ 1.
  int max_refinement_rounds = 3;

  void Check() const;
  // The RANSAC and refinement options plus --min-inliers.
  void Bind(OptionsBinder& binder);
};

struct StereoMotionResult {
  bool success = false;
  std::string failure_reason;         // empty on success
  Rigid3d cam1_from_cam2;             // p_in_cam1 = cam1_from_cam2 * p_in_cam2; identity on failure
  Matrix6d covariance = Matrix6d::Zero();  // left perturbation, (ρ, φ) in frame 1; see the top of this file
  int inliers = 0;
  std::vector<bool> inlier_mask;      // one entry per correspondence: used in the final refinement
  int ransac_iterations = 0;
  int refinement_iterations = 0;      // Gauss–Newton iterations summed over rounds
  double final_cost = 0.0;            // J of (2) over the inliers
  double rms_error_m = 0.0;           // sqrt(mean |εᵢ|²) over the inliers, metres
  // Diagnostics.
  int num_correspondences = 0;
  int refinement_rounds = 0;
  bool refinement_converged = false;
  // final_cost / (3 inliers − 6): ≈ 1 when the point covariances describe
  // the data (χ² per degree of freedom). A value well above 1 means the pixel
  // noise is underestimated and `covariance` is optimistic by that factor.
  double chi2_per_dof = 0.0;
  RansacReport ransac;                // the robust stage as it ended
};

// The motion between two frames from triangulated correspondences: RANSAC,
// then the maximum-likelihood refinement of (2) over its inliers — started
// from whichever has the lower cost (2), the RANSAC motion or the SVD
// alignment of its inliers with scalar weights 3 / tr(Σ₁ᵢ + Σ₂ᵢ) — re-gated
// and refined again up to max_refinement_rounds times. Requires equal sizes
// (checked). Only invalid options throw (Error, from options.Check()); every
// failure on the data is reported with a reason: too few correspondences,
// collinear points, non-finite points or covariances that are not positive
// definite, no RANSAC consensus, an unobservable motion.
StereoMotionResult EstimateStereoMotion(std::span<const Eigen::Vector3d> points1,
                                        std::span<const Eigen::Matrix3d> covariances1,
                                        std::span<const Eigen::Vector3d> points2,
                                        std::span<const Eigen::Matrix3d> covariances2,
                                        const StereoMotionOptions& options);

// ---------------------------------------------------------------------------
// One VO step from matched pixels.

struct StereoStepOptions {
  TriangulationOptions triangulation;
  StereoMotionOptions motion;
  // After EstimateStereoMotion, evaluate every point's covariance again at
  // the fused estimate of its position (the weighted mean of p₁ and C p₂ + ρ,
  // projected into each frame) instead of at its own noisy triangulation,
  // and refine once more over the same inliers. Covariances evaluated at the
  // measured points correlate with their noise: a point measured too near
  // gets too small a covariance (σ_Z ∝ Z²) and pulls the motion its way.
  // On the true correspondences of the first 99 steps of the simulated
  // mock-rover traverse with 0.2 px noise, that biases the pitch by 0.0009°
  // a step; fused: 0.00003°. Inliers whose two measurements disagree under
  // the fused covariances are dropped (far points with a near twin).
  bool fused_covariances = true;

  void Check() const;
  void Bind(OptionsBinder& binder);  // both
};

struct StereoStepResult {
  StereoMotionResult motion;  // inlier_mask indexes the triangulated pairs (see match_index)
  int num_matches = 0;
  int num_triangulated = 0;   // matches triangulated in both frames
  // Matches rejected in frame 1 / frame 2, by TriangulationStatus (index 0 unused).
  int rejected1[kNumTriangulationStatus] = {};
  int rejected2[kNumTriangulationStatus] = {};
  std::vector<int> match_index;     // motion correspondence k came from match match_index[k]
  std::vector<bool> match_inlier;   // one entry per input match
  double median_depth1_m = 0.0;     // of the inliers in frame 1 (0 if none)
};

// Triangulates matches frame1[i] ↔ frame2[i] (the same scene point in both
// stereo frames; equal sizes, checked) and estimates cam1_from_cam2.
StereoStepResult EstimateStereoStep(const RectifiedGeometry& geometry, std::span<const StereoObservation> frame1,
                                    std::span<const StereoObservation> frame2, const StereoStepOptions& options);

// Counts, motion (translation, rotation vector, 1σ of each), inliers, costs
// and iterations of a step, for odometry.json.
nlohmann::json StereoStepSummary(const StereoStepResult& step);

}  // namespace traverse
