#include "traverse/odometry/motion_estimation.h"

#include "traverse/odometry/devon_odometry.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <random>

#include "test_support.h"
#include "traverse/geometry/se3.h"
#include "traverse/io/devon.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

using Points = std::vector<Eigen::Vector3d>;
using Covariances = std::vector<Eigen::Matrix3d>;

// The Devon Island rig (data/devon_island/calibration.json, rounded).
const RectifiedGeometry kDevonRig{387.6, 387.6, 253.76, 185.11, 0.24};
constexpr int kWidth = 512, kHeight = 384;

double RotationError(const Rigid3d& a, const Rigid3d& b) { return RotationAngle(a.rotation * b.rotation.conjugate()); }
double TranslationError(const Rigid3d& a, const Rigid3d& b) { return (a.translation - b.translation).norm(); }

Rigid3d Motion(double rx, double ry, double rz, double tx, double ty, double tz) {
  return Rigid3d(ExpSO3(Eigen::Vector3d(rx, ry, rz)), Eigen::Vector3d(tx, ty, tz));
}

// A forward rover step: camera 2 is 0.3 m ahead of camera 1, slightly turned.
const Rigid3d kStep = Motion(0.01, 0.05, -0.02, 0.03, -0.01, 0.30);

bool InImage(const StereoObservation& o) {
  return o.u_left >= 0 && o.u_left < kWidth && o.u_right >= 0 && o.u_right < kWidth && o.v_left >= 0 &&
         o.v_left < kHeight;
}

// A static scene seen from both stereo frames: points in frame 2 at random
// pixels with depth uniform in [z_min, z_max], kept if frame 1 sees them too.
struct Scene {
  Points truth1, truth2;  // noise-free, in each camera frame
};
Scene MakeScene(const Rigid3d& cam1_from_cam2, int n, double z_min, double z_max, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, kWidth - 1.0), v(0.0, kHeight - 1.0), z(z_min, z_max);
  Scene s;
  while (static_cast<int>(s.truth2.size()) < n) {
    const double depth = z(rng);
    const Eigen::Vector3d p2((u(rng) - kDevonRig.cu_px) * depth / kDevonRig.fx_px,
                             (v(rng) - kDevonRig.cv_px) * depth / kDevonRig.fy_px, depth);
    const Eigen::Vector3d p1 = cam1_from_cam2 * p2;
    if (p1.z() < 0.5 || !InImage(ProjectToStereo(kDevonRig, p1)) || !InImage(ProjectToStereo(kDevonRig, p2))) continue;
    s.truth1.push_back(p1);
    s.truth2.push_back(p2);
  }
  return s;
}

// The triangulation covariance of a noise-free point (σ in pixels).
Eigen::Matrix3d StereoCovariance(const Eigen::Vector3d& p, double sigma) {
  TriangulationOptions o;
  o.pixel_sigma_px = sigma;
  o.min_disparity_px = 1e-6;
  return Triangulate(kDevonRig, ProjectToStereo(kDevonRig, p), o).covariance;
}

// Pixel noise on both images, then triangulation: what a real VO step sees.
struct NoisyPoints {
  Points p1, p2;
  Covariances c1, c2;
};
NoisyPoints Observe(const Scene& s, double sigma, std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0.0, sigma);
  TriangulationOptions o;
  o.pixel_sigma_px = sigma;
  o.min_disparity_px = 0.5;
  o.max_row_difference_px = 1e9;
  NoisyPoints out;
  auto observe = [&](const Eigen::Vector3d& p, Points* pts, Covariances* covs) {
    for (;;) {
      StereoObservation z = ProjectToStereo(kDevonRig, p);
      z.u_left += noise(rng);
      z.v_left += noise(rng);
      z.u_right += noise(rng);
      z.v_right += noise(rng);
      const TriangulatedPoint t = Triangulate(kDevonRig, z, o);
      if (!t.ok()) continue;  // (a far point whose noisy disparity fell below 0.5 px: re-observe)
      pts->push_back(t.point);
      covs->push_back(t.covariance);
      return;
    }
  };
  for (size_t i = 0; i < s.truth1.size(); ++i) {
    observe(s.truth1[i], &out.p1, &out.c1);
    observe(s.truth2[i], &out.p2, &out.c2);
  }
  return out;
}

// ---------------------------------------------------------------------------
// Closed form.

TEST(RigidFromPointPairs, RecoversAKnownMotionExactly) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> coord(-10.0, 10.0), weight(0.1, 5.0);
  for (const Rigid3d& truth : {kStep, Motion(0.3, -2.5, 1.0, 4.0, -3.0, 2.0), Motion(0.0, 3.1, 0.0, 0, 0, 0)}) {
    Points a, b;
    std::vector<double> w;
    for (int i = 0; i < 50; ++i) {
      b.emplace_back(coord(rng), coord(rng), coord(rng));
      a.push_back(truth * b.back());
      w.push_back(weight(rng));
    }
    for (const auto& weights : {std::vector<double>{}, w}) {
      const std::optional<Rigid3d> t = RigidFromPointPairs(a, b, weights);
      ASSERT_TRUE(t.has_value());
      EXPECT_LT(RotationError(*t, truth), 1e-9);
      EXPECT_LT(TranslationError(*t, truth), 1e-9);
    }
    // The minimal solver: three points.
    const std::optional<Rigid3d> t3 = RigidFromPointPairs(std::span(a).first(3), std::span(b).first(3));
    ASSERT_TRUE(t3.has_value());
    EXPECT_LT(RotationError(*t3, truth), 1e-9);
    EXPECT_LT(TranslationError(*t3, truth), 1e-9);
  }
}

TEST(RigidFromPointPairs, CoplanarPointsGiveARotationNotAReflection) {
  Points a, b;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) b.emplace_back(i, j, 0.0);  // a plane: H has rank 2
  }
  for (const auto& p : b) a.push_back(kStep * p);
  const std::optional<Rigid3d> t = RigidFromPointPairs(a, b);
  ASSERT_TRUE(t.has_value());
  EXPECT_NEAR(t->RotationMatrix().determinant(), 1.0, 1e-12);
  EXPECT_LT(RotationError(*t, kStep), 1e-9);
}

TEST(RigidFromPointPairs, DegenerateInputIsRefused) {
  const Points two = {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 1)};
  EXPECT_FALSE(RigidFromPointPairs(two, two).has_value());
  Points line;
  for (int i = 0; i < 10; ++i) line.emplace_back(0.5 * i, 0.1 * i, 2.0 + i);
  EXPECT_FALSE(RigidFromPointPairs(line, line).has_value());
  const Points same(5, Eigen::Vector3d(1, 2, 3));
  EXPECT_FALSE(RigidFromPointPairs(same, same).has_value());
  const Points tri = {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 1), Eigen::Vector3d(0, 1, 1)};
  EXPECT_FALSE(RigidFromPointPairs(tri, tri, std::vector<double>{1.0, 1.0, 0.0}).has_value());
}

TEST(ChiSquare, KnownQuantiles) {
  // Reference values: Abramowitz & Stegun table 26.8 / any statistics package.
  EXPECT_NEAR(ChiSquareQuantile(0.95, 1), 3.841459, 1e-6);
  EXPECT_NEAR(ChiSquareQuantile(0.99, 1), 6.634897, 1e-6);
  EXPECT_NEAR(ChiSquareQuantile(0.95, 3), 7.814728, 1e-6);
  EXPECT_NEAR(ChiSquareQuantile(0.99, 3), 11.344867, 1e-6);
  EXPECT_NEAR(ChiSquareQuantile(0.999, 6), 22.457744, 1e-6);
  // Closed form for 3 dof: F(x) = erf(√(x/2)) − √(2x/π) e^(−x/2).
  for (double x : {0.1, 1.0, 5.0, 20.0}) {
    EXPECT_NEAR(ChiSquareCdf(x, 3),
                std::erf(std::sqrt(x / 2)) - std::sqrt(2 * x / std::numbers::pi) * std::exp(-x / 2), 1e-14);
  }
  EXPECT_EQ(ChiSquareCdf(0.0, 3), 0.0);
  EXPECT_EQ(ChiSquareCdf(1e6, 3), 1.0);
}

// ---------------------------------------------------------------------------
// Maximum likelihood.

TEST(MlRefinement, RecoversAKnownMotionExactlyFromAPerturbedStart) {
  std::mt19937_64 rng(2);
  const Scene s = MakeScene(kStep, 80, 2.0, 30.0, rng);
  Covariances c1, c2;
  for (size_t i = 0; i < s.truth1.size(); ++i) {
    c1.push_back(StereoCovariance(s.truth1[i], 0.5));
    c2.push_back(StereoCovariance(s.truth2[i], 0.5));
  }
  const Rigid3d start = ExpSE3((Vector6d() << 0.2, -0.1, 0.3, 0.05, -0.08, 0.1).finished()) * kStep;
  const MlRefinementReport r =
      RefineMotionMaximumLikelihood(s.truth1, c1, s.truth2, c2, {}, start, MlRefinementOptions());
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_TRUE(r.converged);
  EXPECT_LE(r.iterations, 10);
  EXPECT_LT(RotationError(r.cam1_from_cam2, kStep), 1e-9);
  EXPECT_LT(TranslationError(r.cam1_from_cam2, kStep), 1e-9);
  EXPECT_LT(r.final_cost, 1e-12);
  EXPECT_GT(r.initial_cost, 1.0);
  // A symmetric positive definite covariance.
  EXPECT_LT((r.covariance - r.covariance.transpose()).norm(), 1e-15 * r.covariance.norm());
  EXPECT_EQ(Eigen::LLT<Matrix6d>(r.covariance).info(), Eigen::Success);
}

TEST(MlRefinement, ConvergesToTheTrueMinimumOfTheWeightedCost) {
  // On noisy data the solution must be a stationary point of
  // J(T) = Σ εᵀ (Σ₁ + C Σ₂ Cᵀ)⁻¹ ε with W varying with C, checked by central
  // differences of MotionCost along the six left-perturbation directions.
  std::mt19937_64 rng(3);
  const Scene s = MakeScene(kStep, 120, 1.5, 25.0, rng);
  const NoisyPoints z = Observe(s, 0.5, rng);
  const MlRefinementReport r = RefineMotionMaximumLikelihood(z.p1, z.c1, z.p2, z.c2, {}, kStep, MlRefinementOptions());
  ASSERT_TRUE(r.success);
  EXPECT_TRUE(r.converged);
  auto gradient = [&](const Rigid3d& t) {
    Vector6d g;
    for (int k = 0; k < 6; ++k) {
      Vector6d h = Vector6d::Zero();
      h(k) = 1e-6;
      g(k) = (MotionCost(z.p1, z.c1, z.p2, z.c2, {}, ExpSE3(h) * t) - MotionCost(z.p1, z.c1, z.p2, z.c2, {}, ExpSE3(-h) * t)) / 2e-6;
    }
    return g;
  };
  // Scale: the gradient one standard deviation away from the solution.
  const Vector6d sigma = r.covariance.diagonal().cwiseSqrt();
  for (int k = 0; k < 6; ++k) {
    Vector6d step = Vector6d::Zero();
    step(k) = sigma(k);
    const double scale = std::abs(gradient(ExpSE3(step) * r.cam1_from_cam2)(k));
    EXPECT_LT(std::abs(gradient(r.cam1_from_cam2)(k)), 1e-4 * scale) << "direction " << k;
  }
}

TEST(MlRefinement, CollinearPointsAreReportedNotThrown) {
  Points line1, line2;
  Covariances c;
  for (int i = 0; i < 20; ++i) {
    line2.emplace_back(0.1 * i, 0.0, 2.0 + i);
    line1.push_back(kStep * line2.back());
    c.push_back(StereoCovariance(line2.back(), 0.5));
  }
  const MlRefinementReport r = RefineMotionMaximumLikelihood(line1, c, line2, c, {}, kStep, MlRefinementOptions());
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure_reason.find("not observable"), std::string::npos) << r.failure_reason;
}

// ---------------------------------------------------------------------------
// RANSAC + ML.

TEST(EstimateStereoMotion, RecoversAKnownMotionExactly) {
  std::mt19937_64 rng(4);
  const Scene s = MakeScene(kStep, 150, 1.5, 40.0, rng);
  Covariances c1, c2;
  for (size_t i = 0; i < s.truth1.size(); ++i) {
    c1.push_back(StereoCovariance(s.truth1[i], 0.5));
    c2.push_back(StereoCovariance(s.truth2[i], 0.5));
  }
  const StereoMotionResult r = EstimateStereoMotion(s.truth1, c1, s.truth2, c2, StereoMotionOptions());
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_LT(RotationError(r.cam1_from_cam2, kStep), 1e-9);
  EXPECT_LT(TranslationError(r.cam1_from_cam2, kStep), 1e-9);
  EXPECT_EQ(r.inliers, 150);
  EXPECT_LT(r.rms_error_m, 1e-9);
  // All inliers: the adaptive stop ends RANSAC at min_iterations.
  EXPECT_EQ(r.ransac_iterations, StereoMotionOptions().ransac.loop.min_iterations);
}

// Replaces a fraction of the correspondences by gross mismatches: frame-1
// points elsewhere in the scene, each far outside its own inlier gate under
// the true motion (so "no outlier accepted" is well defined).
std::vector<bool> InjectOutliers(double fraction, const Rigid3d& truth, Points* p1, const Covariances& c1,
                                 const Points& p2, const Covariances& c2, std::mt19937_64& rng) {
  const size_t n = p1->size();
  std::vector<bool> outlier(n, false);
  std::vector<size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  std::normal_distribution<double> jitter(0.0, 0.5);
  const Eigen::Matrix3d r = truth.RotationMatrix();
  for (size_t k = 0; k < static_cast<size_t>(fraction * n); ++k) {
    const size_t i = order[k];
    outlier[i] = true;
    for (;;) {
      const Eigen::Vector3d candidate = (*p1)[pick(rng)] + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
      const Eigen::Vector3d e = candidate - truth * p2[i];
      const Eigen::Matrix3d s = c1[i] + r * c2[i] * r.transpose();
      if (e.dot(s.llt().solve(e)) > 100.0) {
        (*p1)[i] = candidate;
        break;
      }
    }
  }
  return outlier;
}

TEST(EstimateStereoMotion, RansacRejectsFortyPercentOutliers) {
  std::mt19937_64 rng(5);
  const Scene s = MakeScene(kStep, 200, 1.5, 30.0, rng);
  Covariances c1, c2;
  for (size_t i = 0; i < s.truth1.size(); ++i) {
    c1.push_back(StereoCovariance(s.truth1[i], 0.5));
    c2.push_back(StereoCovariance(s.truth2[i], 0.5));
  }
  {
    // Exact inliers: every one is found, no outlier accepted, motion to 1e-9.
    Points p1 = s.truth1;
    const std::vector<bool> outlier = InjectOutliers(0.4, kStep, &p1, c1, s.truth2, c2, rng);
    const StereoMotionResult r = EstimateStereoMotion(p1, c1, s.truth2, c2, StereoMotionOptions());
    ASSERT_TRUE(r.success) << r.failure_reason;
    for (size_t i = 0; i < p1.size(); ++i) EXPECT_EQ(r.inlier_mask[i], !outlier[i]) << "point " << i;
    EXPECT_EQ(r.inliers, 120);
    EXPECT_LT(RotationError(r.cam1_from_cam2, kStep), 1e-9);
    EXPECT_LT(TranslationError(r.cam1_from_cam2, kStep), 1e-9);
    EXPECT_LT(r.ransac_iterations, 200);  // adaptive: ~ log(0.001) / log(1 − 0.6³) ≈ 28
  }
  {
    // Noisy inliers (pixel noise, re-triangulated): no outlier accepted, and
    // inliers lost only at about the gate's 1 % rate.
    const NoisyPoints z = Observe(s, 0.5, rng);
    Points p1 = z.p1;
    const std::vector<bool> outlier = InjectOutliers(0.4, kStep, &p1, z.c1, z.p2, z.c2, rng);
    const StereoMotionResult r = EstimateStereoMotion(p1, z.c1, z.p2, z.c2, StereoMotionOptions());
    ASSERT_TRUE(r.success) << r.failure_reason;
    int found = 0;
    for (size_t i = 0; i < p1.size(); ++i) {
      if (outlier[i]) {
        EXPECT_FALSE(r.inlier_mask[i]) << "outlier " << i << " accepted";
      }
      if (!outlier[i] && r.inlier_mask[i]) ++found;
    }
    EXPECT_GE(found, 114);  // of 120
    // The error is consistent with the reported covariance (6-dof NEES below χ²₆(0.999)).
    const Vector6d d = LogSE3(kStep * r.cam1_from_cam2.Inverse());
    EXPECT_LT(d.dot(r.covariance.ldlt().solve(d)), 22.46);
  }
}

TEST(EstimateStereoMotion, IsDeterministicGivenTheSeed) {
  std::mt19937_64 rng(6);
  const Scene s = MakeScene(kStep, 100, 1.5, 30.0, rng);
  NoisyPoints z = Observe(s, 0.5, rng);
  InjectOutliers(0.3, kStep, &z.p1, z.c1, z.p2, z.c2, rng);
  StereoMotionOptions options;
  options.ransac.loop.random_seed = 99;
  const StereoMotionResult a = EstimateStereoMotion(z.p1, z.c1, z.p2, z.c2, options);
  const StereoMotionResult b = EstimateStereoMotion(z.p1, z.c1, z.p2, z.c2, options);
  ASSERT_TRUE(a.success && b.success);
  EXPECT_EQ(a.cam1_from_cam2.translation, b.cam1_from_cam2.translation);
  EXPECT_EQ(a.cam1_from_cam2.rotation.coeffs(), b.cam1_from_cam2.rotation.coeffs());
  EXPECT_EQ(a.covariance, b.covariance);
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.ransac_iterations, b.ransac_iterations);
}

TEST(EstimateStereoMotion, WeightedIsMoreAccurateThanUnweightedWhenFarPointsAreNoisier) {
  // Realistic stereo: points 1.5–40 m on the Devon rig, 0.5 px noise, so a
  // 40 m point's depth is uncertain by ~12 m and a 2 m point's by ~3 cm.
  // The unweighted SVD treats them alike; the ML estimate weights each by
  // its inverse covariance. No outliers: this compares the estimators only.
  std::mt19937_64 rng(7);
  const int trials = 60;
  double svd_t = 0, svd_r = 0, ml_t = 0, ml_r = 0;
  for (int k = 0; k < trials; ++k) {
    const Scene s = MakeScene(kStep, 150, 1.5, 40.0, rng);
    const NoisyPoints z = Observe(s, 0.5, rng);
    const std::optional<Rigid3d> svd = RigidFromPointPairs(z.p1, z.p2);
    ASSERT_TRUE(svd.has_value());
    const StereoMotionResult ml = EstimateStereoMotion(z.p1, z.c1, z.p2, z.c2, StereoMotionOptions());
    ASSERT_TRUE(ml.success) << ml.failure_reason;
    svd_t += TranslationError(*svd, kStep) / trials;
    svd_r += RotationError(*svd, kStep) / trials;
    ml_t += TranslationError(ml.cam1_from_cam2, kStep) / trials;
    ml_r += RotationError(ml.cam1_from_cam2, kStep) / trials;
  }
  RecordProperty("mean_translation_error_svd_m", std::to_string(svd_t));
  RecordProperty("mean_translation_error_ml_m", std::to_string(ml_t));
  std::printf("mean error over %d trials: SVD %.4f m %.5f rad, ML %.4f m %.5f rad\n", trials, svd_t, svd_r, ml_t, ml_r);
  EXPECT_LT(ml_t, 0.1 * svd_t);
  EXPECT_LT(ml_r, 0.2 * svd_r);
}

// Monte Carlo on one scene: the spread of the estimates against the reported
// covariance. Pixel noise runs the whole EstimateStereoMotion; Gaussian 3D
// noise (exactly model (1)) runs the ML refinement alone, from the truth.
struct MonteCarlo {
  Vector6d mean = Vector6d::Zero();      // of δ, truth = ExpSE3(δ) * estimate
  Matrix6d sample = Matrix6d::Zero();    // covariance of δ about its mean
  Matrix6d predicted = Matrix6d::Zero(); // mean reported covariance
  double nees = 0.0;                     // mean δᵀ Σ⁻¹ δ (6 if consistent and unbiased)
};
enum class Noise { kGaussian3d, kPixels };
MonteCarlo RunMonteCarlo(const Rigid3d& truth, const Scene& s, Noise noise, int trials, std::mt19937_64& rng) {
  std::vector<Vector6d> errors;
  MonteCarlo mc;
  std::normal_distribution<double> unit(0.0, 1.0);
  for (int k = 0; k < trials; ++k) {
    NoisyPoints z;
    if (noise == Noise::kPixels) {
      z = Observe(s, 0.5, rng);
    } else {
      // Exactly the model of (1): Gaussian points with the stereo covariances.
      for (size_t i = 0; i < s.truth1.size(); ++i) {
        for (int f = 0; f < 2; ++f) {
          const Eigen::Vector3d& p = f == 0 ? s.truth1[i] : s.truth2[i];
          const Eigen::Matrix3d c = StereoCovariance(p, 0.5);
          const Eigen::Vector3d draw = p + c.llt().matrixL() * Eigen::Vector3d(unit(rng), unit(rng), unit(rng));
          (f == 0 ? z.p1 : z.p2).push_back(draw);
          (f == 0 ? z.c1 : z.c2).push_back(c);
        }
      }
    }
    Rigid3d estimate;
    Matrix6d covariance;
    if (noise == Noise::kPixels) {  // the whole pipeline, as a VO step runs it
      const StereoMotionResult r = EstimateStereoMotion(z.p1, z.c1, z.p2, z.c2, StereoMotionOptions());
      EXPECT_TRUE(r.success) << r.failure_reason;
      if (!r.success) continue;
      estimate = r.cam1_from_cam2;
      covariance = r.covariance;
    } else {  // the estimator whose covariance this is, on every point (no outliers to find)
      const MlRefinementReport r =
          RefineMotionMaximumLikelihood(z.p1, z.c1, z.p2, z.c2, {}, truth, MlRefinementOptions());
      EXPECT_TRUE(r.success) << r.failure_reason;
      if (!r.success) continue;
      estimate = r.cam1_from_cam2;
      covariance = r.covariance;
    }
    const Vector6d d = LogSE3(truth * estimate.Inverse());
    errors.push_back(d);
    mc.predicted += covariance;
    mc.nees += d.dot(covariance.ldlt().solve(d));
  }
  const double n = static_cast<double>(errors.size());
  mc.predicted /= n;
  mc.nees /= n;
  for (const auto& d : errors) mc.mean += d / n;
  for (const auto& d : errors) mc.sample += (d - mc.mean) * (d - mc.mean).transpose() / (n - 1);
  std::printf("%s: sample σ / predicted σ (ρx ρy ρz φx φy φz) =", noise == Noise::kPixels ? "pixel noise" : "3D model noise");
  for (int a = 0; a < 6; ++a) std::printf(" %.3f", std::sqrt(mc.sample(a, a) / mc.predicted(a, a)));
  std::printf(", NEES / 6 = %.3f\n", mc.nees / 6.0);
  return mc;
}

// A 20° turn makes the frame of the covariance matter: left perturbations
// (frame 1) and right ones (frame 2) differ by Ad(T), which moves ~0.1 m·rad
// between ρ and φ.
const Rigid3d kTurn = Motion(0.02, 0.35, 0.01, 0.1, -0.02, 0.4);

TEST(EstimateStereoMotion, CovarianceAgreesWithMonteCarloUnderTheModel) {
  std::mt19937_64 rng(8);
  const Scene s = MakeScene(kTurn, 100, 2.0, 12.0, rng);
  const int trials = 400;
  const MonteCarlo mc = RunMonteCarlo(kTurn, s, Noise::kGaussian3d, trials, rng);
  for (int a = 0; a < 6; ++a) {
    EXPECT_NEAR(std::sqrt(mc.sample(a, a) / mc.predicted(a, a)), 1.0, 0.2) << "axis " << a;
    EXPECT_LT(std::abs(mc.mean(a)), 4.0 * std::sqrt(mc.predicted(a, a) / trials)) << "unbiased, axis " << a;
  }
  EXPECT_NEAR(mc.nees / 6.0, 1.0, 0.2);
  // The covariance is of the left perturbation (frame 1): the same matrix
  // read as a right perturbation (frame 2), i.e. mapped by Ad(T⁻¹), describes
  // the spread clearly worse. Measured by the Gaussian KL divergence
  // ½ [tr(P⁻¹S) − 6 − ln det(P⁻¹S)] of the sample covariance S from P.
  auto kl = [&](const Matrix6d& p) {
    const Matrix6d m = p.ldlt().solve(mc.sample);
    return 0.5 * (m.trace() - 6.0 - std::log(m.determinant()));
  };
  const Matrix6d ad_inv = Adjoint(kTurn.Inverse());
  const double kl_left = kl(mc.predicted);
  const double kl_right = kl(ad_inv * mc.predicted * ad_inv.transpose());
  std::printf("KL(sample || predicted): as left perturbation %.4f, as right perturbation %.4f\n", kl_left, kl_right);
  // Sampling alone gives E[KL] ≈ 6·7 / (4·400) = 0.026.
  EXPECT_LT(kl_left, 0.1);
  EXPECT_GT(kl_right, 5.0 * kl_left);
}

TEST(EstimateStereoMotion, CovarianceAgreesWithMonteCarloFromPixelNoise) {
  // Pixel noise through triangulation: the spread still matches the
  // first-order covariance, but the estimate carries the known stereo range
  // bias — E[z] exceeds z by (σ_d/d)² z, and its change with range between
  // the two frames biases the forward translation by about 3 (σ_d/d)² Δz
  // (Sibley, Matthies & Sukhatme 2007, "Bias reduction and filter
  // convergence for long range stereo"). Here that is ~2 mm, under one
  // standard deviation of a single estimate.
  std::mt19937_64 rng(8);
  const Scene s = MakeScene(kTurn, 100, 2.0, 12.0, rng);
  const MonteCarlo mc = RunMonteCarlo(kTurn, s, Noise::kPixels, 300, rng);
  for (int a = 0; a < 6; ++a) {
    EXPECT_NEAR(std::sqrt(mc.sample(a, a) / mc.predicted(a, a)), 1.0, 0.2) << "axis " << a;
    EXPECT_LT(std::abs(mc.mean(a)), std::sqrt(mc.predicted(a, a))) << "bias, axis " << a;
  }
  EXPECT_NEAR(mc.nees / 6.0, 1.0, 0.35);  // bias² adds to the spread
}

TEST(EstimateStereoMotion, FailuresAreReportedWithAReason) {
  StereoMotionOptions options;
  {
    const Points p = {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 1)};
    const Covariances c(2, Eigen::Matrix3d::Identity() * 1e-4);
    const StereoMotionResult r = EstimateStereoMotion(p, c, p, c, options);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure_reason.find("too few correspondences"), std::string::npos) << r.failure_reason;
  }
  {
    Points line1, line2;
    Covariances c;
    for (int i = 0; i < 30; ++i) {
      line2.emplace_back(0.1 * i, 0.02 * i, 2.0 + 0.5 * i);
      line1.push_back(kStep * line2.back());
      c.push_back(StereoCovariance(line2.back(), 0.5));
    }
    const StereoMotionResult r = EstimateStereoMotion(line1, c, line2, c, options);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure_reason.find("collinear"), std::string::npos) << r.failure_reason;
    EXPECT_EQ(r.cam1_from_cam2.translation, Eigen::Vector3d::Zero());
    // RANSAC alone reports the degenerate samples.
    const RansacReport rr = RansacRigidMotion(line1, c, line2, c, options.ransac);
    EXPECT_FALSE(rr.success);
    EXPECT_EQ(rr.num_degenerate_samples, rr.num_iterations);
    EXPECT_NE(rr.failure_reason.find("degenerate"), std::string::npos) << rr.failure_reason;
  }
  {
    // No consistent motion at all: independent random points.
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> xy(-5, 5), z(2, 20);
    Points p1, p2;
    Covariances c;
    for (int i = 0; i < 60; ++i) {
      p1.emplace_back(xy(rng), xy(rng), z(rng));
      p2.emplace_back(xy(rng), xy(rng), z(rng));
      c.push_back(Eigen::Matrix3d::Identity() * 1e-4);
    }
    // Every sample fails the rigidity check ...
    const StereoMotionResult r = EstimateStereoMotion(p1, c, p2, c, options);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure_reason.find("failed the rigidity check"), std::string::npos) << r.failure_reason;
    // ... and without it the best hypothesis explains too few points.
    StereoMotionOptions no_rigidity = options;
    no_rigidity.ransac.rigidity_check = false;
    const StereoMotionResult r2 = EstimateStereoMotion(p1, c, p2, c, no_rigidity);
    EXPECT_FALSE(r2.success);
    EXPECT_NE(r2.failure_reason.find("no RANSAC consensus"), std::string::npos) << r2.failure_reason;
  }
  {
    std::mt19937_64 rng(10);
    const Scene s = MakeScene(kStep, 20, 2.0, 10.0, rng);
    Covariances c(20, Eigen::Matrix3d::Identity() * 1e-4);
    c[7](2, 2) = -1.0;
    const StereoMotionResult r = EstimateStereoMotion(s.truth1, c, s.truth2, c, options);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure_reason.find("correspondence 7"), std::string::npos) << r.failure_reason;
  }
}

TEST(EstimateStereoMotion, OptionsCheckNamesTheOption) {
  StereoMotionOptions o;
  o.Check();
  o.ransac.loop.confidence = 1.0;
  EXPECT_NE(testing::ErrorMessage([&] { o.Check(); }).find("RansacLoopOptions: confidence: expected"),
            std::string::npos);
  o = StereoMotionOptions();
  o.ransac.inlier_probability = 0.0;
  EXPECT_NE(testing::ErrorMessage([&] { o.Check(); }).find("RansacOptions: inlier_probability: expected"),
            std::string::npos);
  o = StereoMotionOptions();
  o.min_inliers = 2;
  EXPECT_NE(testing::ErrorMessage([&] { o.Check(); }).find("StereoMotionOptions: min_inliers: expected"),
            std::string::npos);
  o = StereoMotionOptions();
  o.refinement.max_iterations = 0;
  EXPECT_NE(testing::ErrorMessage([&] { o.Check(); }).find("MlRefinementOptions: max_iterations: expected"),
            std::string::npos);
}

TEST(RansacOptions, EmbedsTheLoopsOptionsAndNamesEachField) {
  // The generic loop's settings, with the VO's own lower bound on samples.
  const RansacOptions defaults;
  EXPECT_EQ(defaults.loop.max_iterations, 1000);
  EXPECT_EQ(defaults.loop.min_iterations, 20);
  EXPECT_EQ(defaults.loop.confidence, 0.999);
  EXPECT_TRUE(defaults.loop.local_optimization);
  EXPECT_EQ(defaults.loop.random_seed, 0u);
  using testing::OptionErrorField;
  const auto field = [](auto edit) {
    RansacOptions o;
    edit(o);
    return OptionErrorField([&] { o.Check(); });
  };
  EXPECT_EQ(field([](RansacOptions& o) { o.loop.max_iterations = 0; }), "RansacLoopOptions.max_iterations");
  EXPECT_EQ(field([](RansacOptions& o) { o.loop.min_iterations = 2000; }), "RansacLoopOptions.min_iterations");
  EXPECT_EQ(field([](RansacOptions& o) { o.inlier_probability = 1.0; }), "RansacOptions.inlier_probability");
  EXPECT_EQ(field([](RansacOptions& o) { o.min_sample_separation_m = -1.0; }), "RansacOptions.min_sample_separation_m");
  EXPECT_EQ(field([](RansacOptions& o) { o.min_sample_aspect = 0.9; }), "RansacOptions.min_sample_aspect");
  EXPECT_EQ(OptionErrorField([] {
              StereoMotionOptions o;
              o.max_refinement_rounds = 0;
              o.Check();
            }),
            "StereoMotionOptions.max_refinement_rounds");
  EXPECT_EQ(OptionErrorField([] {
              MlRefinementOptions o;
              o.step_tolerance = 0.0;
              o.Check();
            }),
            "MlRefinementOptions.step_tolerance");

  // The flags keep their names; the loop's fields are bound under its type.
  CLI::App app;
  OptionsBinder binder(&app);
  RansacOptions bound;
  bound.Bind(binder);
  std::vector<std::string> args = {"3", "--ransac-seed", "0.99", "--ransac-confidence", "5",
                                   "--ransac-min-iterations", "300", "--ransac-max-iterations"};
  app.parse(args);  // CLI11 takes the arguments in reverse order
  EXPECT_EQ(bound.loop.max_iterations, 300);
  EXPECT_EQ(bound.loop.min_iterations, 5);
  EXPECT_EQ(bound.loop.confidence, 0.99);
  EXPECT_EQ(bound.loop.random_seed, 3u);
  const nlohmann::json settings = binder.Settings();
  for (const char* key : {"ransac-max-iterations", "ransac-min-iterations", "ransac-confidence",
                          "ransac-inlier-probability", "ransac-seed"}) {
    EXPECT_TRUE(settings.contains(key)) << key;
  }
  EXPECT_EQ(settings.size(), 5u);
  EXPECT_EQ(binder.FlagFor("RansacLoopOptions", "max_iterations"), "--ransac-max-iterations");
  EXPECT_EQ(binder.FlagFor("RansacOptions", "inlier_probability"), "--ransac-inlier-probability");
  bound.loop.min_iterations = 400;
  EXPECT_EQ(testing::ErrorMessage([&] { bound.Check(); }).rfind("--ransac-min-iterations: expected", 0), 0u);
}

TEST(StereoStepOptions, BindParsesTheCommandLine) {
  CLI::App app;
  OptionsBinder binder(&app);
  StereoStepOptions options;
  options.Bind(binder);  // triangulation and motion options share one namespace: no clash
  const char* argv[] = {"traverse", "--pixel-sigma", "0.3", "--min-disparity", "2", "--ransac-seed", "7",
                        "--ransac-inlier-probability", "0.95", "--min-inliers", "12", "--ml-max-iterations", "5"};
  app.parse(static_cast<int>(std::size(argv)), argv);
  options.Check();
  EXPECT_EQ(options.triangulation.pixel_sigma_px, 0.3);
  EXPECT_EQ(options.triangulation.min_disparity_px, 2.0);
  EXPECT_EQ(options.motion.ransac.loop.random_seed, 7u);
  EXPECT_EQ(options.motion.ransac.inlier_probability, 0.95);
  EXPECT_EQ(options.motion.min_inliers, 12);
  EXPECT_EQ(options.motion.refinement.max_iterations, 5);
  EXPECT_EQ(binder.Settings()["pixel-sigma"], 0.3);
  // While the binder lives, a field's error names its flag.
  options.motion.ransac.loop.confidence = 2.0;
  EXPECT_EQ(testing::ErrorMessage([&] { options.Check(); }).rfind("--ransac-confidence: expected", 0), 0u);
  options.motion.ransac.loop.confidence = 0.99;
  options.motion.refinement.max_iterations = 0;
  EXPECT_EQ(testing::ErrorMessage([&] { options.Check(); }).rfind("--ml-max-iterations: expected", 0), 0u);
}

// ---------------------------------------------------------------------------
// A VO step from pixels.

TEST(EstimateStereoStep, FromMatchedPixelsWithMismatches) {
  std::mt19937_64 rng(11);
  const Scene s = MakeScene(kStep, 300, 1.5, 40.0, rng);
  std::normal_distribution<double> noise(0.0, 0.5);
  std::uniform_real_distribution<double> u(0.0, kWidth - 1.0), v(0.0, kHeight - 1.0), d(-5.0, 60.0);
  std::vector<StereoObservation> f1, f2;
  std::vector<bool> mismatch;
  for (size_t i = 0; i < s.truth1.size(); ++i) {
    StereoObservation a = ProjectToStereo(kDevonRig, s.truth1[i]), b = ProjectToStereo(kDevonRig, s.truth2[i]);
    for (StereoObservation* o : {&a, &b}) {
      o->u_left += noise(rng), o->v_left += noise(rng), o->u_right += noise(rng), o->v_right += noise(rng);
    }
    const bool bad = i % 5 == 0;  // 20 % temporal mismatches: frame-2 pixels from anywhere
    if (bad) {
      b.u_left = u(rng);
      b.v_left = v(rng);
      b.u_right = b.u_left - d(rng);
      b.v_right = b.v_left + noise(rng);
    }
    f1.push_back(a);
    f2.push_back(b);
    mismatch.push_back(bad);
  }
  const StereoStepResult step = EstimateStereoStep(kDevonRig, f1, f2, StereoStepOptions());
  ASSERT_TRUE(step.motion.success) << step.motion.failure_reason;
  EXPECT_EQ(step.num_matches, 300);
  EXPECT_LT(step.num_triangulated, 300);  // some mismatches have d < 1 px
  EXPECT_GT(step.rejected2[static_cast<int>(TriangulationStatus::kNonPositiveDisparity)] +
                step.rejected2[static_cast<int>(TriangulationStatus::kBelowMinDisparity)],
            0);
  int accepted_mismatches = 0;
  for (size_t i = 0; i < mismatch.size(); ++i) accepted_mismatches += mismatch[i] && step.match_inlier[i];
  EXPECT_LE(accepted_mismatches, 1);  // a random pixel can land near the true one by chance
  EXPECT_LT(TranslationError(step.motion.cam1_from_cam2, kStep), 0.05);
  EXPECT_LT(RotationError(step.motion.cam1_from_cam2, kStep), 0.005);
  EXPECT_NEAR(step.motion.chi2_per_dof, 1.0, 0.25);
  const nlohmann::json summary = StereoStepSummary(step);
  EXPECT_EQ(summary["inliers"], step.motion.inliers);
  EXPECT_EQ(summary["translation_m"].size(), 3u);
}

// Ground ahead of a head 1 m up, tilted 25° down, over 25 cm steps with a
// 1° pitch: covariances evaluated at each noisy triangulation correlate
// with its noise (a point measured too near gets too small a covariance and
// pulls harder), which biases the motion; evaluated at the fused position
// of each point (StereoStepOptions::fused_covariances) they do not.
TEST(EstimateStereoStep, FusedCovariancesRemoveTheBiasOfNoisyWeights) {
  const double tilt = 25.0 * std::numbers::pi / 180.0;
  const Eigen::Vector3d up(0.0, -std::cos(tilt), -std::sin(tilt)), forward(0.0, -std::sin(tilt), std::cos(tilt));
  const Rigid3d step(ExpSO3(0.0175 * Eigen::Vector3d::UnitX()), 0.25 * forward);
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> u(0.0, kWidth - 1.0), v(0.0, kHeight - 1.0);
  Points truth1, truth2;
  while (truth2.size() < 400) {
    // A ground point seen by camera 2 at a random pixel, if camera 1 sees it too.
    const Eigen::Vector3d ray((u(rng) - kDevonRig.cu_px) / kDevonRig.fx_px, (v(rng) - kDevonRig.cv_px) / kDevonRig.fy_px,
                              1.0);
    if (!(up.dot(ray) < -0.01)) continue;  // at or above the horizon
    const Eigen::Vector3d p2 = (-1.0 / up.dot(ray)) * ray;
    const Eigen::Vector3d p1 = step * p2;
    if (p2.z() > 80.0 || !InImage(ProjectToStereo(kDevonRig, p1)) || !InImage(ProjectToStereo(kDevonRig, p2))) continue;
    truth1.push_back(p1);
    truth2.push_back(p2);
  }
  std::normal_distribution<double> noise(0.0, 0.3);
  auto observe = [&](const Eigen::Vector3d& p) {
    StereoObservation o = ProjectToStereo(kDevonRig, p);
    o.u_left += noise(rng);
    o.v_left += noise(rng);
    o.u_right += noise(rng);
    o.v_right = o.v_left;
    return o;
  };
  StereoStepOptions measured, fused;
  measured.triangulation.pixel_sigma_px = fused.triangulation.pixel_sigma_px = 0.3;
  measured.fused_covariances = false;
  fused.fused_covariances = true;
  constexpr int kDraws = 300;
  Eigen::Vector3d sum_measured = Eigen::Vector3d::Zero(), sum_fused = Eigen::Vector3d::Zero();
  Eigen::Vector3d sq_fused = Eigen::Vector3d::Zero(), sum_difference = Eigen::Vector3d::Zero(),
                  sq_difference = Eigen::Vector3d::Zero();
  for (int draw = 0; draw < kDraws; ++draw) {
    std::vector<StereoObservation> f1, f2;
    for (size_t i = 0; i < truth1.size(); ++i) {
      f1.push_back(observe(truth1[i]));
      f2.push_back(observe(truth2[i]));
    }
    const StereoStepResult a = EstimateStereoStep(kDevonRig, f1, f2, measured);
    const StereoStepResult b = EstimateStereoStep(kDevonRig, f1, f2, fused);
    ASSERT_TRUE(a.motion.success && b.motion.success);
    const Eigen::Vector3d ea = LogSO3(step.rotation.conjugate() * a.motion.cam1_from_cam2.rotation);
    const Eigen::Vector3d eb = LogSO3(step.rotation.conjugate() * b.motion.cam1_from_cam2.rotation);
    sum_measured += ea;
    sum_fused += eb;
    sq_fused += eb.cwiseAbs2();
    sum_difference += ea - eb;
    sq_difference += (ea - eb).cwiseAbs2();
  }
  const Eigen::Vector3d bias_measured = sum_measured / kDraws, bias_fused = sum_fused / kDraws;
  const Eigen::Vector3d difference = sum_difference / kDraws;
  // Standard errors of the means; the two estimates share each draw's data,
  // so their difference is far less noisy than either.
  const Eigen::Vector3d se_fused = (sq_fused / kDraws - bias_fused.cwiseAbs2()).cwiseSqrt() / std::sqrt(kDraws);
  const Eigen::Vector3d se_difference =
      (sq_difference / kDraws - difference.cwiseAbs2()).cwiseSqrt() / std::sqrt(kDraws);
  constexpr double kMdeg = 180e3 / std::numbers::pi;
  std::printf("pitch bias [mdeg]: measured covariances %.2f, fused %.2f (se %.2f); difference %.2f (se %.2f)\n",
              bias_measured.x() * kMdeg, bias_fused.x() * kMdeg, se_fused.x() * kMdeg, difference.x() * kMdeg,
              se_difference.x() * kMdeg);
  // The pitch (about the camera's x axis, across the ground's depth
  // gradient) carries the bias: the two estimates differ well outside the
  // noise of their difference (about 5-7 standard errors here; 3 would occur
  // by chance once in a thousand runs), towards zero, and the fused one is
  // unbiased within the noise of its own mean.
  EXPECT_GT(std::abs(difference.x()), 3.0 * se_difference.x());
  EXPECT_GT(difference.x() * bias_measured.x(), 0.0);
  EXPECT_LT(std::abs(bias_fused.x()), 2.5 * se_fused.x());
}

// ---------------------------------------------------------------------------
// Real data: the Devon Island traverse.

// Independent of the estimator: the motion of one step from its raw
// matches, by two textbook shortcuts.
//  - Rotation from points at infinity: far matches (|d| < 1.5 px in both
//    frames, beyond ~60 m) move in the image by the rotation alone, to within
//    t f / z < 1 px of parallax. With normalised coordinates x = (u − cu)/f,
//    y = (v − cv)/f and r₁ = R r₂ ≈ r₂ + θ × r₂ for cam1_from_cam2 = R,
//      x₁ − x₂ = θ_y (1 + x²) − θ_x x y − θ_z y
//      y₁ − y₂ = −θ_x (1 + y²) + θ_y x y + θ_z x,
//    linear in θ: least squares, then again without the residuals beyond
//    3 MAD (mismatches).
//  - Forward motion from depth change: a near static point (d ≥ 15 px in both
//    frames, z ≤ 6 m) comes closer by z₁ − z₂ = t_z + θ_x y₂ − θ_y x₂ (z from
//    z = f b / d, x, y in metres); the median of z₁ − z₂ − (θ_x y₂ − θ_y x₂)
//    with the far-point θ estimates t_z.
struct RawStepEstimate {
  Eigen::Vector3d theta = Eigen::Vector3d::Zero();  // rotation vector of cam1_from_cam2, rad
  int num_far = 0;
  double forward_m = 0.0;
  double forward_se_m = 0.0;  // robust standard error of the median
  int num_near = 0;
};
double Median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}
RawStepEstimate RawEstimate(const DevonCalibration& c, const std::vector<MatchQuad>& matches) {
  RawStepEstimate e;
  const double f = c.focal_px, fb = c.focal_px * c.baseline_m;
  std::vector<Eigen::Matrix<double, 2, 3>> rows;
  std::vector<Eigen::Vector2d> flows;
  for (const MatchQuad& m : matches) {
    const double d1 = m.u_left1 - m.u_right1, d2 = m.u_left2 - m.u_right2;
    if (std::abs(d1) >= 1.5 || std::abs(d2) >= 1.5) continue;
    const double x = (m.u_left2 - c.cu_px) / f, y = (m.v_left2 - c.cv_px) / f;
    Eigen::Matrix<double, 2, 3> a;
    a << -x * y, 1 + x * x, -y,  //
        -(1 + y * y), x * y, x;
    rows.push_back(a);
    flows.emplace_back((m.u_left1 - m.u_left2) / f, (m.v_left1 - m.v_left2) / f);
  }
  std::vector<bool> keep(rows.size(), true);
  for (int pass = 0; pass < 3; ++pass) {
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < rows.size(); ++i) {
      if (!keep[i]) continue;
      ata += rows[i].transpose() * rows[i];
      atb += rows[i].transpose() * flows[i];
    }
    e.theta = ata.ldlt().solve(atb);
    std::vector<double> res(rows.size());
    for (size_t i = 0; i < rows.size(); ++i) res[i] = (rows[i] * e.theta - flows[i]).norm();
    const double mad = Median(res);
    for (size_t i = 0; i < rows.size(); ++i) keep[i] = res[i] <= 3.0 * 1.4826 * mad;
  }
  e.num_far = static_cast<int>(std::count(keep.begin(), keep.end(), true));
  std::vector<double> dz;
  for (const MatchQuad& m : matches) {
    const double d1 = m.u_left1 - m.u_right1, d2 = m.u_left2 - m.u_right2;
    if (d1 < 15.0 || d2 < 15.0) continue;
    const double z2 = fb / d2;
    const double x2 = (m.u_left2 - c.cu_px) * z2 / f, y2 = (m.v_left2 - c.cv_px) * z2 / f;
    dz.push_back(fb / d1 - z2 - (e.theta.x() * y2 - e.theta.y() * x2));
  }
  e.num_near = static_cast<int>(dz.size());
  if (!dz.empty()) {
    e.forward_m = Median(dz);
    std::vector<double> dev;
    for (double x : dz) dev.push_back(std::abs(x - e.forward_m));
    // MAD → σ (×1.4826); the standard error of a median is ≈ 1.2533 σ / √n.
    e.forward_se_m = 1.2533 * 1.4826 * Median(dev) / std::sqrt(static_cast<double>(dz.size()));
  }
  return e;
}

// A Devon step's match quads as the two frames' stereo observations.
StereoStepResult EstimateDevonStep(const RectifiedGeometry& geometry, const std::vector<MatchQuad>& matches,
                                   const StereoStepOptions& options) {
  std::vector<StereoObservation> frame1, frame2;
  SplitMatchQuads(matches, &frame1, &frame2);
  return EstimateStereoStep(geometry, frame1, frame2, options);
}

// Every step of the real traverse, triangulated at σ = 0.5 px, against what
// the raw matches say independently of the estimator (RawEstimate) and what
// a pushcart can do.
TEST(DevonIsland, EveryStepAgreesWithTheRawMatchesAndTheVehicle) {
  TRV_REQUIRE_DATA("devon_island");
  const DevonSequence seq = ReadDevonSequence(testing::DataDir() / "devon_island");
  const DevonCalibration& c = seq.calibration;
  const RectifiedGeometry geometry{c.focal_px, c.focal_px, c.cu_px, c.cv_px, c.baseline_m};
  StereoStepOptions options;  // σ = 0.5 px, d ≥ 1 px, 99 % gate, seed 0
  const bool table = std::getenv("TRAVERSE_DEVON_TABLE") != nullptr;
  const double deg = 180.0 / std::numbers::pi;

  Rigid3d cam0_from_cam;
  double distance = 0.0;
  std::vector<double> inlier_ratio, tilt, chi2, step_length;
  for (const StepMatches& step : seq.steps) {
    SCOPED_TRACE(step.file.filename().string());
    const StereoStepResult r = EstimateDevonStep(geometry, step.matches, options);
    ASSERT_TRUE(r.motion.success) << r.motion.failure_reason;
    const Rigid3d& t = r.motion.cam1_from_cam2;
    const Eigen::Vector3d phi = LogSO3(t.rotation);
    const RawStepEstimate raw = RawEstimate(c, step.matches);
    ASSERT_GE(raw.num_near, 10);
    ASSERT_GE(raw.num_far, 20);

    // Consensus: the match files are a filtered front end's output, so the
    // triangulated matches should be mostly consistent — at least two thirds
    // and at least 50 of them (observed: 84–97 %).
    const double ratio = static_cast<double>(r.motion.inliers) / r.num_triangulated;
    EXPECT_GE(ratio, 2.0 / 3.0);
    EXPECT_GE(r.motion.inliers, 50);

    // A pushcart: it moves forward every frame (camera +z), by a few
    // centimetres to half a metre, and turns by a few degrees — under 10°,
    // which would sweep a sixth of the 67° field of view in one frame.
    EXPECT_GT(t.translation.z(), 0.02);
    EXPECT_LT(t.translation.norm(), 0.5);
    EXPECT_LT(RotationAngle(t.rotation), 10.0 / deg);

    // Rotation as the far points' flow shows it, per axis. The far points'
    // residual parallax is t / z < 0.5 m / 62 m = 0.46° at worst, 0.2° for a
    // typical 0.2 m step; 0.25° allows for that.
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(phi(a), raw.theta(a), 0.25 / deg) << "axis " << a;
    // Forward motion as the near points' depth change shows it: within three
    // standard errors of that median plus 2 cm for its first-order rotation
    // correction and the stereo range bias (E[z] > z by (σ_d / d)² z).
    EXPECT_NEAR(t.translation.z(), raw.forward_m, 0.02 + 3.0 * raw.forward_se_m);

    // The covariance: millimetres and hundredths of a degree per step for
    // ~100 well-spread points — and a positive definite matrix.
    EXPECT_EQ(Eigen::LLT<Matrix6d>(r.motion.covariance).info(), Eigen::Success);
    EXPECT_LT(std::sqrt(r.motion.covariance.topLeftCorner<3, 3>().trace()), 0.01);

    inlier_ratio.push_back(ratio);
    tilt.push_back(std::atan2(-t.translation.y(), t.translation.z()));
    chi2.push_back(r.motion.chi2_per_dof);
    step_length.push_back(t.translation.norm());
    cam0_from_cam = cam0_from_cam * t;
    distance += t.translation.norm();
    if (table) {
      const Vector6d sd = r.motion.covariance.diagonal().cwiseSqrt();
      std::printf("%s matches %3d triangulated %3d inliers %3d (%.0f %%)  t %+.3f %+.3f %+.3f m (raw t_z %.3f±%.3f)  "
                  "rot %+.2f %+.2f %+.2f deg (raw %+.2f %+.2f %+.2f)  1σ t %.1f %.1f %.1f mm, rot %.3f %.3f %.3f deg  "
                  "χ²/dof %.2f  iterations %d/%d\n",
                  step.file.stem().string().c_str(), r.num_matches, r.num_triangulated, r.motion.inliers, 100 * ratio,
                  t.translation.x(), t.translation.y(), t.translation.z(), raw.forward_m, raw.forward_se_m,
                  phi.x() * deg, phi.y() * deg, phi.z() * deg, raw.theta.x() * deg, raw.theta.y() * deg,
                  raw.theta.z() * deg, 1e3 * sd(0), 1e3 * sd(1), 1e3 * sd(2), sd(3) * deg, sd(4) * deg, sd(5) * deg,
                  r.motion.chi2_per_dof, r.motion.ransac_iterations, r.motion.refinement_iterations);
    }
  }
  // (Reported, not asserted: the direction of travel seen from the camera,
  // tilted ~16° below the optical axis — the camera looks down at the ground
  // ahead — and varying by a few degrees as the cart pitches and turns.)
  const double median_tilt = Median(tilt);
  // σ = 0.5 px is, if anything, conservative for these matches.
  EXPECT_LT(Median(chi2), 1.0);

  const Eigen::Vector3d axis = cam0_from_cam.rotation * Eigen::Vector3d::UnitZ();
  std::printf("Devon Island, %zu steps: distance %.2f m (step median %.3f m, min %.3f, max %.3f), end (%.2f, %.2f, %.2f) m "
              "in the first camera frame, heading change %.2f deg, travel tilt %.1f deg below the optical axis, "
              "inliers/triangulated median %.0f %% (min %.0f %%), median chi2/dof %.2f\n",
              seq.steps.size(), distance, Median(step_length), *std::min_element(step_length.begin(), step_length.end()),
              *std::max_element(step_length.begin(), step_length.end()), cam0_from_cam.translation.x(),
              cam0_from_cam.translation.y(), cam0_from_cam.translation.z(), std::atan2(axis.x(), axis.z()) * deg,
              median_tilt * deg, 100 * Median(inlier_ratio),
              100 * *std::min_element(inlier_ratio.begin(), inlier_ratio.end()), Median(chi2));
}

}  // namespace
}  // namespace traverse
