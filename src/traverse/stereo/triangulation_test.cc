#include "traverse/stereo/triangulation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "test_support.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

// The Devon Island rig (data/devon_island/calibration.json, rounded).
RectifiedGeometry DevonLikeGeometry() { return RectifiedGeometry{387.6, 387.6, 253.76, 185.11, 0.24}; }

TEST(Triangulation, ProjectedPointsAreRecoveredExactly) {
  const RectifiedGeometry g{400.0, 410.0, 320.5, 240.25, 0.3};  // fx ≠ fy on purpose
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> xy(-5.0, 5.0), depth(0.8, 60.0);
  TriangulationOptions options;
  options.min_disparity_px = 1e-3;
  for (int k = 0; k < 1000; ++k) {
    const Eigen::Vector3d p(xy(rng), 0.5 * xy(rng), depth(rng));
    const StereoObservation o = ProjectToStereo(g, p);
    const TriangulatedPoint t = Triangulate(g, o, options);
    ASSERT_TRUE(t.ok()) << TriangulationStatusName(t.status);
    EXPECT_LT((t.point - p).norm(), 1e-12 * p.norm()) << p.transpose();
    EXPECT_NEAR(t.disparity_px, g.fx_px * g.baseline_m / p.z(), 1e-10);
  }
}

TEST(Triangulation, AgreesWithTheCameraModulesRectifiedStereo) {
  // A horizontal rig, identical undistorted cameras: rectification is the
  // identity and both modules must triangulate the same point.
  const PinholeCamera cam(500.0, 500.0, 319.5, 239.5, 640, 480);
  const StereoRig rig{cam, cam, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.25, 0.0, 0.0))};
  const RectifiedStereo rect = rig.Rectify();
  const RectifiedGeometry g = RectifiedGeometry::FromRectifiedStereo(rect);
  EXPECT_NEAR(g.baseline_m, 0.25, 1e-12);
  TriangulationOptions options;
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(1.0, -0.5, 4.0), Eigen::Vector3d(-3.0, 1.0, 20.0)}) {
    const StereoObservation o = ProjectToStereo(g, p);
    const TriangulatedPoint mine = Triangulate(g, o, options);
    const std::optional<Eigen::Vector3d> theirs = rect.Triangulate(o.u_left, o.v_left, o.u_right);
    ASSERT_TRUE(mine.ok() && theirs.has_value());
    EXPECT_LT((mine.point - *theirs).norm(), 1e-12 * p.norm());
  }
}

TEST(Triangulation, JacobianMatchesFiniteDifferences) {
  const RectifiedGeometry g{400.0, 410.0, 320.5, 240.25, 0.3};
  TriangulationOptions options;
  options.min_disparity_px = 1e-3;
  options.max_row_difference_px = 10.0;
  StereoObservation o{350.0, 200.0, 331.0, 201.0};  // rows differ: exercises the v_R column
  for (const bool use_right_row : {true, false}) {
    options.use_right_row = use_right_row;
    const Eigen::Matrix<double, 3, 4> j = TriangulationJacobian(g, o, use_right_row);
    const double h = 1e-5;
    for (int c = 0; c < 4; ++c) {
      StereoObservation plus = o, minus = o;
      double* fp[4] = {&plus.u_left, &plus.v_left, &plus.u_right, &plus.v_right};
      double* fm[4] = {&minus.u_left, &minus.v_left, &minus.u_right, &minus.v_right};
      *fp[c] += h;
      *fm[c] -= h;
      const Eigen::Vector3d numeric = (Triangulate(g, plus, options).point - Triangulate(g, minus, options).point) / (2 * h);
      EXPECT_LT((numeric - j.col(c)).norm(), 1e-7 * (1.0 + j.col(c).norm())) << "column " << c << " right row " << use_right_row;
    }
  }
}

TEST(Triangulation, CovarianceMatchesMonteCarlo) {
  // A point at 8 m on the Devon rig: d ≈ 11.6 px, σ_d / d ≈ 6 %, where the
  // first-order model should hold to about 1 %.
  const RectifiedGeometry g = DevonLikeGeometry();
  TriangulationOptions options;
  options.pixel_sigma_px = 0.5;
  options.max_row_difference_px = 1e9;
  const Eigen::Vector3d p(1.5, 0.8, 8.0);
  const StereoObservation o = ProjectToStereo(g, p);
  const Eigen::Matrix3d predicted = Triangulate(g, o, options).covariance;

  std::mt19937_64 rng(42);
  std::normal_distribution<double> noise(0.0, options.pixel_sigma_px);
  const int n = 40000;
  std::vector<Eigen::Vector3d> samples;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int k = 0; k < n; ++k) {
    const StereoObservation z{o.u_left + noise(rng), o.v_left + noise(rng), o.u_right + noise(rng), o.v_right + noise(rng)};
    const TriangulatedPoint t = Triangulate(g, z, options);
    ASSERT_TRUE(t.ok());
    samples.push_back(t.point);
    mean += t.point;
  }
  mean /= n;
  Eigen::Matrix3d sample_cov = Eigen::Matrix3d::Zero();
  for (const auto& s : samples) sample_cov += (s - mean) * (s - mean).transpose();
  sample_cov /= (n - 1);
  for (int a = 0; a < 3; ++a) {
    const double sd_pred = std::sqrt(predicted(a, a)), sd_mc = std::sqrt(sample_cov(a, a));
    EXPECT_NEAR(sd_mc / sd_pred, 1.0, 0.03) << "axis " << a;
    for (int b = a + 1; b < 3; ++b) {
      const double r_pred = predicted(a, b) / std::sqrt(predicted(a, a) * predicted(b, b));
      const double r_mc = sample_cov(a, b) / std::sqrt(sample_cov(a, a) * sample_cov(b, b));
      EXPECT_NEAR(r_mc, r_pred, 0.02) << "correlation " << a << b;
    }
  }
  // Range is biased long at second order, E[z] ≈ z (1 + (σ_d/d)²) (Matthies & Shafer 1987).
  const double sd_d = std::sqrt(2.0) * options.pixel_sigma_px / (o.u_left - o.u_right);
  EXPECT_NEAR(mean.z() / p.z() - 1.0, sd_d * sd_d, 0.3 * sd_d * sd_d + 3.0 * std::sqrt(sample_cov(2, 2) / n) / p.z());
}

TEST(Triangulation, DepthStandardDeviationGrowsWithRangeSquared) {
  const RectifiedGeometry g = DevonLikeGeometry();
  TriangulationOptions options;
  options.pixel_sigma_px = 0.3;
  options.min_disparity_px = 0.1;
  for (const double z : {1.0, 2.0, 5.0, 10.0, 30.0, 80.0}) {
    const TriangulatedPoint t = Triangulate(g, ProjectToStereo(g, Eigen::Vector3d(0.7, -0.4, z)), options);
    ASSERT_TRUE(t.ok());
    const double expected = std::sqrt(2.0) * options.pixel_sigma_px * z * z / (g.fx_px * g.baseline_m);
    EXPECT_NEAR(std::sqrt(t.covariance(2, 2)), expected, 1e-12 * expected) << "z = " << z;
  }
  // And far points are needles along the ray: depth σ over lateral σ ≈ √2 z / b.
  const TriangulatedPoint far = Triangulate(g, ProjectToStereo(g, Eigen::Vector3d(0, 0, 40.0)), options);
  EXPECT_NEAR(std::sqrt(far.covariance(2, 2) / far.covariance(0, 0)), std::sqrt(2.0) * 40.0 / 0.24, 1e-9);
}

TEST(Triangulation, RightRowHalvesTheRowVariance) {
  const RectifiedGeometry g = DevonLikeGeometry();
  TriangulationOptions both, left_only;
  left_only.use_right_row = false;
  const StereoObservation o = ProjectToStereo(g, Eigen::Vector3d(0.0, 0.0, 6.0));  // on the axis: y ⟂ disparity
  const double var_both = Triangulate(g, o, both).covariance(1, 1);
  const double var_left = Triangulate(g, o, left_only).covariance(1, 1);
  EXPECT_NEAR(var_left / var_both, 2.0, 1e-12);
}

TEST(Triangulation, RejectsWithAReason) {
  const RectifiedGeometry g = DevonLikeGeometry();
  TriangulationOptions options;  // min disparity 1 px, rows within 2 px
  const StereoObservation obs[] = {
      {300.0, 100.0, 290.0, 100.5},                     // ok
      {300.0, 100.0, 300.0, 100.0},                     // d = 0
      {300.0, 100.0, 305.0, 100.0},                     // d < 0
      {300.0, 100.0, 299.5, 100.0},                     // 0 < d < 1
      {300.0, 100.0, 290.0, 103.0},                     // off the epipolar line
      {std::nan(""), 100.0, 290.0, 100.0},              // NaN
      {300.0, 100.0, std::numeric_limits<double>::infinity(), 100.0},
  };
  const TriangulationBatch batch = TriangulateAll(g, obs, options);
  ASSERT_EQ(batch.points.size(), 7u);
  EXPECT_EQ(batch.points[0].status, TriangulationStatus::kOk);
  EXPECT_EQ(batch.points[1].status, TriangulationStatus::kNonPositiveDisparity);
  EXPECT_EQ(batch.points[2].status, TriangulationStatus::kNonPositiveDisparity);
  EXPECT_EQ(batch.points[3].status, TriangulationStatus::kBelowMinDisparity);
  EXPECT_EQ(batch.points[4].status, TriangulationStatus::kRowMismatch);
  EXPECT_EQ(batch.points[5].status, TriangulationStatus::kNonFinite);
  EXPECT_EQ(batch.points[6].status, TriangulationStatus::kNonFinite);
  EXPECT_EQ(batch.num_ok(), 1);
  EXPECT_EQ(batch.counts[static_cast<int>(TriangulationStatus::kNonPositiveDisparity)], 2);
  EXPECT_STREQ(TriangulationStatusName(TriangulationStatus::kRowMismatch), "left and right rows differ");
  // Without the right row the epipolar test is off and v_R is never read.
  options.use_right_row = false;
  EXPECT_TRUE(Triangulate(g, {300.0, 100.0, 290.0, std::nan("")}, options).ok());
}

TEST(Triangulation, OptionsCheckNamesTheFieldAndTheFlagAtTheCommandLine) {
  TriangulationOptions o;
  o.Check();
  const std::vector<std::pair<std::function<void(TriangulationOptions&)>, std::pair<std::string, std::string>>> cases =
      {
          {[](TriangulationOptions& t) { t.pixel_sigma_px = 0.0; }, {"pixel_sigma_px", "--pixel-sigma"}},
          {[](TriangulationOptions& t) { t.min_disparity_px = -1.0; }, {"min_disparity_px", "--min-disparity"}},
          {[](TriangulationOptions& t) { t.max_row_difference_px = std::nan(""); },
           {"max_row_difference_px", "--max-row-difference"}},
      };
  for (const auto& [corrupt, names] : cases) {
    TriangulationOptions bad;
    corrupt(bad);
    EXPECT_NE(testing::ErrorMessage([&] { bad.Check(); }).find("TriangulationOptions: " + names.first + ": expected"),
              std::string::npos)
        << names.first;
    CLI::App app;
    OptionsBinder binder(&app);
    TriangulationOptions bound;
    bound.Bind(binder);
    corrupt(bound);
    EXPECT_EQ(testing::ErrorMessage([&] { bound.Check(); }).rfind(names.second + ": expected", 0), 0u) << names.second;
  }
  EXPECT_FALSE((RectifiedGeometry{400, 400, 0, 0, 0.0}).IsValid());
  EXPECT_TRUE(DevonLikeGeometry().IsValid());
}

}  // namespace
}  // namespace traverse
