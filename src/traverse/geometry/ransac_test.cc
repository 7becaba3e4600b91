// The generic RANSAC loop on toy estimators whose answer is known: a 2-D line
// and a 1-D location among gross outliers.
#include "traverse/geometry/ransac.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <set>
#include <vector>

#include "test_support.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

// y = a x + b, Model = (a, b); residual |y − (a x + b)|.
struct LineEstimator {
  using Model = Eigen::Vector2d;
  static constexpr int kMinSampleSize = 2;

  std::span<const Eigen::Vector2d> points;
  // Samples whose abscissae differ by less than this are degenerate.
  double min_dx = 1e-9;
  // Samples whose slope exceeds this are rejected (a stand-in for a
  // consistency test like the rigidity check of the VO).
  double max_slope = std::numeric_limits<double>::infinity();

  size_t NumData() const { return points.size(); }

  SampleValidity CheckSample(std::span<const size_t> s) const {
    const Eigen::Vector2d d = points[s[1]] - points[s[0]];
    if (std::abs(d.x()) < min_dx) return SampleValidity::kDegenerate;
    if (std::abs(d.y() / d.x()) > max_slope) return SampleValidity::kRejected;
    return SampleValidity::kValid;
  }

  std::optional<Model> Estimate(std::span<const size_t> s) const {
    const Eigen::Vector2d p = points[s[0]], q = points[s[1]];
    if (p.x() == q.x()) return std::nullopt;
    const double a = (q.y() - p.y()) / (q.x() - p.x());
    return Model(a, p.y() - a * p.x());
  }

  void Residuals(const Model& m, std::span<double> r) const {
    for (size_t i = 0; i < points.size(); ++i) r[i] = std::abs(points[i].y() - (m(0) * points[i].x() + m(1)));
  }
};

// The same with least squares over the inliers as local optimisation.
struct LineEstimatorLo : LineEstimator {
  mutable int calls = 0;

  std::optional<Model> LocalOptimize(const Model&, const std::vector<bool>& inliers) const {
    ++calls;
    Eigen::Matrix2d ata = Eigen::Matrix2d::Zero();
    Eigen::Vector2d aty = Eigen::Vector2d::Zero();
    for (size_t i = 0; i < points.size(); ++i) {
      if (!inliers[i]) continue;
      const Eigen::Vector2d a(points[i].x(), 1.0);
      ata += a * a.transpose();
      aty += a * points[i].y();
    }
    if (std::abs(ata.determinant()) < 1e-12) return std::nullopt;
    return Model(ata.ldlt().solve(aty));
  }
};

static_assert(RansacEstimator<LineEstimator>);
static_assert(RansacSampleChecker<LineEstimator>);
static_assert(!RansacLocalOptimizer<LineEstimator>);
static_assert(RansacLocalOptimizer<LineEstimatorLo>);

// A location on the line, Model = x; residual |xᵢ − x|; local optimisation:
// the mean of the inliers. No CheckSample.
struct LocationEstimator {
  using Model = double;
  static constexpr int kMinSampleSize = 1;
  std::span<const double> values;

  size_t NumData() const { return values.size(); }
  std::optional<Model> Estimate(std::span<const size_t> s) const { return values[s[0]]; }
  void Residuals(const Model& m, std::span<double> r) const {
    for (size_t i = 0; i < values.size(); ++i) r[i] = std::abs(values[i] - m);
  }
  std::optional<Model> LocalOptimize(const Model&, const std::vector<bool>& inliers) const {
    double sum = 0.0;
    int count = 0;
    for (size_t i = 0; i < values.size(); ++i) {
      if (inliers[i]) sum += values[i], ++count;
    }
    if (count == 0) return std::nullopt;
    return sum / count;
  }
};

static_assert(RansacEstimator<LocationEstimator>);
static_assert(!RansacSampleChecker<LocationEstimator>);

struct NotAnEstimator {
  using Model = double;
  size_t NumData() const { return 0; }
};
static_assert(!RansacEstimator<NotAnEstimator>);

const Eigen::Vector2d kLine(0.7, -1.5);  // y = 0.7 x − 1.5

// n points on kLine with x in [−10, 10] and uniform noise of ±noise in y;
// a fraction `outlier_fraction` of them, evenly spread (every one with
// is_outlier set), moved by 1 to 5 in y, so each misses the line by ≥ 1 − noise.
struct LineData {
  std::vector<Eigen::Vector2d> points;
  std::vector<bool> is_outlier;
};

LineData MakeLine(int n, double outlier_fraction, double noise, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> x(-10.0, 10.0), e(-noise, noise), jump(1.0, 5.0), unit(0.0, 1.0);
  LineData d;
  for (int i = 0; i < n; ++i) {
    const double xi = x(rng);
    Eigen::Vector2d p(xi, kLine(0) * xi + kLine(1) + e(rng));
    const bool outlier = std::floor((i + 1) * outlier_fraction) > std::floor(i * outlier_fraction);
    if (outlier) p.y() += (unit(rng) < 0.5 ? -1.0 : 1.0) * jump(rng);
    d.points.push_back(p);
    d.is_outlier.push_back(outlier);
  }
  return d;
}

TEST(RansacLoop, ExactLineAmongGrossOutliers) {
  const LineData d = MakeLine(200, 0.4, 0.0, 1);
  const int outliers = static_cast<int>(std::count(d.is_outlier.begin(), d.is_outlier.end(), true));
  ASSERT_EQ(outliers, 80);
  RansacLoopOptions options;
  options.inlier_threshold = 1e-9;
  options.min_inliers = 50;
  const RansacLoopReport<Eigen::Vector2d> r = RansacLoop(LineEstimator{d.points}, options);
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_EQ(r.status, RansacLoopStatus::kSuccess);
  EXPECT_TRUE(r.failure_reason.empty());
  ASSERT_TRUE(r.model.has_value());
  EXPECT_LT((*r.model - kLine).norm(), 1e-12);
  EXPECT_EQ(r.num_data, 200);
  EXPECT_EQ(r.num_inliers, 200 - outliers);
  for (size_t i = 0; i < d.points.size(); ++i) EXPECT_EQ(r.inlier_mask[i], !d.is_outlier[i]) << "point " << i;
  EXPECT_EQ(r.num_local_optimizations, 0);  // LineEstimator has no LocalOptimize
}

TEST(RansacLoop, NoisyLineWithLocalOptimization) {
  constexpr double kNoise = 0.05;
  const LineData d = MakeLine(400, 0.3, kNoise, 2);
  RansacLoopOptions options;
  options.inlier_threshold = 0.2;  // 4 × the noise bound; outliers miss by ≥ 0.95
  options.min_inliers = 100;
  LineEstimator plain{d.points};
  const LineEstimatorLo lo{plain};
  const RansacLoopReport<Eigen::Vector2d> without = RansacLoop(plain, options);
  const RansacLoopReport<Eigen::Vector2d> with = RansacLoop(lo, options);
  for (const auto* r : {&without, &with}) {
    ASSERT_TRUE(r->success) << r->failure_reason;
    for (size_t i = 0; i < d.points.size(); ++i) EXPECT_EQ(r->inlier_mask[i], !d.is_outlier[i]) << "point " << i;
  }
  // Least squares over ~280 inliers: the slope to ≈ σ / (√n · σ_x) ≈ 5e-4, far
  // better than a line through two noisy points.
  EXPECT_LT(std::abs((*with.model)(0) - kLine(0)), 2e-3);
  EXPECT_LT(std::abs((*with.model)(1) - kLine(1)), 1e-2);
  EXPECT_LT((*with.model - kLine).norm(), (*without.model - kLine).norm());
  // Only new raw bests are refined: a handful, not one per sample.
  EXPECT_GE(with.num_local_optimizations, 1);
  EXPECT_LT(with.num_local_optimizations, with.num_iterations);
  EXPECT_LE(lo.calls, options.local_optimization_rounds * with.num_local_optimizations);
  // Switched off, it is not called.
  options.local_optimization = false;
  const LineEstimatorLo lo_off{plain};
  const RansacLoopReport<Eigen::Vector2d> off = RansacLoop(lo_off, options);
  EXPECT_EQ(off.num_local_optimizations, 0);
  EXPECT_EQ(lo_off.calls, 0);
  EXPECT_EQ(*off.model, *without.model);
}

TEST(RansacLoop, LocationAmongGrossOutliersByLocalOptimization) {
  // 60 values at 3 ± 0.01, 40 scattered over [10, 100].
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> noise(-0.01, 0.01), far(10.0, 100.0);
  std::vector<double> values;
  double inlier_mean = 0.0;
  for (int i = 0; i < 100; ++i) {
    if (i % 5 < 3) {
      values.push_back(3.0 + noise(rng));
      inlier_mean += values.back() / 60.0;
    } else {
      values.push_back(far(rng));
    }
  }
  RansacLoopOptions options;
  options.inlier_threshold = 0.05;
  const RansacLoopReport<double> r = RansacLoop(LocationEstimator{values}, options);
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_EQ(r.num_inliers, 60);
  for (size_t i = 0; i < values.size(); ++i) EXPECT_EQ(r.inlier_mask[i], i % 5 < 3) << "value " << i;
  EXPECT_NEAR(*r.model, inlier_mean, 1e-12);  // the refined model is the mean of the inliers
}

TEST(RansacLoop, AdaptiveStoppingStopsEarlierAtAHighInlierRatio) {
  RansacLoopOptions options;
  options.inlier_threshold = 0.2;
  options.max_iterations = 100000;
  options.min_iterations = 0;
  options.confidence = 0.999;
  auto iterations = [&](double outlier_fraction) {
    const LineData d = MakeLine(500, outlier_fraction, 0.05, 4);
    const RansacLoopReport<Eigen::Vector2d> r = RansacLoop(LineEstimator{d.points}, options);
    EXPECT_TRUE(r.success) << r.failure_reason;
    // Stopped by N = log(1 − p) / log(1 − w²) of the best inlier ratio, not by max_iterations.
    const double w = static_cast<double>(r.num_inliers) / r.num_data;
    const double n = std::log(1.0 - options.confidence) / std::log(1.0 - w * w);
    EXPECT_LE(r.num_iterations, std::ceil(n));
    return r.num_iterations;
  };
  const int high = iterations(0.05);  // w ≈ 0.95: N ≈ 4
  const int low = iterations(0.7);    // w ≈ 0.3: N ≈ 73
  EXPECT_LE(high, 6);
  EXPECT_GE(low, 30);
  EXPECT_LT(high, low);
  // min_iterations is a floor on adaptive stopping.
  options.min_iterations = 50;
  const LineData d = MakeLine(500, 0.05, 0.05, 4);
  EXPECT_EQ(RansacLoop(LineEstimator{d.points}, options).num_iterations, 50);
}

TEST(RansacLoop, AllInliersStopsAfterTheFirstSample) {
  const LineData d = MakeLine(50, 0.0, 0.0, 5);
  RansacLoopOptions options;
  options.inlier_threshold = 1e-9;
  const RansacLoopReport<Eigen::Vector2d> r = RansacLoop(LineEstimator{d.points}, options);
  ASSERT_TRUE(r.success);
  EXPECT_EQ(r.num_iterations, 1);  // w = 1: N = 0
  EXPECT_EQ(r.num_inliers, 50);
}

TEST(RansacLoop, SameSeedSameResultOtherSeedOtherSamples) {
  const LineData d = MakeLine(300, 0.5, 0.05, 6);
  RansacLoopOptions options;
  options.inlier_threshold = 0.2;
  options.random_seed = 42;
  const LineEstimatorLo estimator{LineEstimator{d.points}};
  const RansacLoopReport<Eigen::Vector2d> a = RansacLoop(estimator, options);
  const RansacLoopReport<Eigen::Vector2d> b = RansacLoop(estimator, options);
  ASSERT_TRUE(a.success);
  EXPECT_EQ(*a.model, *b.model);  // bit for bit
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.num_iterations, b.num_iterations);
  EXPECT_EQ(a.num_local_optimizations, b.num_local_optimizations);
  EXPECT_EQ(a.residual_sum, b.residual_sum);
  // Another seed draws other samples (so other minimal models before refinement).
  options.random_seed = 43;
  options.local_optimization = false;
  const RansacLoopReport<Eigen::Vector2d> c = RansacLoop(estimator, options);
  options.random_seed = 42;
  const RansacLoopReport<Eigen::Vector2d> e = RansacLoop(estimator, options);
  EXPECT_NE(*c.model, *e.model);
}

TEST(RansacLoop, AllDegenerateReportsFailureWithAReason) {
  std::vector<Eigen::Vector2d> points(30, Eigen::Vector2d(1.0, 2.0));  // one point, 30 times
  RansacLoopOptions options;
  options.max_iterations = 200;
  options.min_iterations = 10;
  const RansacLoopReport<Eigen::Vector2d> r = RansacLoop(LineEstimator{points}, options);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.status, RansacLoopStatus::kNoValidSample);
  EXPECT_FALSE(r.model.has_value());
  EXPECT_EQ(r.num_iterations, 200);  // no model: nothing to stop adaptively on
  EXPECT_EQ(r.num_degenerate_samples, 200);
  EXPECT_EQ(r.num_rejected_samples, 0);
  EXPECT_EQ(r.num_inliers, 0);
  EXPECT_EQ(r.inlier_mask, std::vector<bool>(30, false));
  EXPECT_NE(r.failure_reason.find("no usable RANSAC sample among 200 drawn: 200 degenerate"), std::string::npos)
      << r.failure_reason;
  EXPECT_STREQ(RansacLoopStatusName(r.status), "no_valid_sample");
}

TEST(RansacLoop, RejectedSamplesAreCountedApartFromDegenerateOnes) {
  // x ∈ {0, 1, 2}, y = 10 x: every non-degenerate sample has slope 10.
  std::vector<Eigen::Vector2d> points;
  for (int i = 0; i < 30; ++i) points.emplace_back(i % 3, 10.0 * (i % 3));
  LineEstimator estimator{points};
  estimator.max_slope = 5.0;
  RansacLoopOptions options;
  options.max_iterations = 300;
  const RansacLoopReport<Eigen::Vector2d> r = RansacLoop(estimator, options);
  EXPECT_EQ(r.status, RansacLoopStatus::kNoValidSample);
  EXPECT_EQ(r.num_degenerate_samples + r.num_rejected_samples, 300);
  EXPECT_GT(r.num_degenerate_samples, 50);  // same x: P = 1/3 minus the repeats
  EXPECT_GT(r.num_rejected_samples, 150);
  estimator.max_slope = 20.0;
  const RansacLoopReport<Eigen::Vector2d> ok = RansacLoop(estimator, options);
  ASSERT_TRUE(ok.success) << ok.failure_reason;
  EXPECT_EQ(ok.num_rejected_samples, 0);
  EXPECT_LT((*ok.model - Eigen::Vector2d(10.0, 0.0)).norm(), 1e-12);
}

TEST(RansacLoop, TooFewDataAndTooFewInliers) {
  const std::vector<Eigen::Vector2d> one{{0.0, 0.0}};
  const RansacLoopReport<Eigen::Vector2d> r = RansacLoop(LineEstimator{one}, RansacLoopOptions());
  EXPECT_EQ(r.status, RansacLoopStatus::kTooFewData);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.num_iterations, 0);
  EXPECT_EQ(r.failure_reason, "too few data for RANSAC: 1 (a sample needs 2)");

  const LineData d = MakeLine(100, 0.5, 0.0, 7);
  RansacLoopOptions options;
  options.inlier_threshold = 1e-9;
  options.min_inliers = 90;
  const RansacLoopReport<Eigen::Vector2d> few = RansacLoop(LineEstimator{d.points}, options);
  EXPECT_EQ(few.status, RansacLoopStatus::kTooFewInliers);
  EXPECT_FALSE(few.success);
  ASSERT_TRUE(few.model.has_value());  // the best model is still reported
  EXPECT_LT((*few.model - kLine).norm(), 1e-12);
  EXPECT_LT(few.num_inliers, 90);
  EXPECT_NE(few.failure_reason.find("(need 90)"), std::string::npos) << few.failure_reason;
}

TEST(RansacLoop, InvalidOptionsThrow) {
  const LineData d = MakeLine(10, 0.0, 0.0, 8);
  auto run = [&](auto edit) {
    RansacLoopOptions options;
    edit(options);
    RansacLoop(LineEstimator{d.points}, options);
  };
  // Each names its field (OptionError).
  using testing::OptionErrorField;
  EXPECT_EQ(OptionErrorField([&] { run([](RansacLoopOptions& o) { o.max_iterations = 0; }); }),
            "RansacLoopOptions.max_iterations");
  EXPECT_EQ(OptionErrorField([&] { run([](RansacLoopOptions& o) { o.min_iterations = 2000; }); }),
            "RansacLoopOptions.min_iterations");
  EXPECT_EQ(OptionErrorField([&] { run([](RansacLoopOptions& o) { o.confidence = 1.0; }); }),
            "RansacLoopOptions.confidence");
  EXPECT_EQ(OptionErrorField([&] { run([](RansacLoopOptions& o) { o.inlier_threshold = std::nan(""); }); }),
            "RansacLoopOptions.inlier_threshold");
  EXPECT_EQ(OptionErrorField([&] { run([](RansacLoopOptions& o) { o.min_inliers = -1; }); }),
            "RansacLoopOptions.min_inliers");
  EXPECT_EQ(OptionErrorField([&] { run([](RansacLoopOptions& o) { o.local_optimization_rounds = -1; }); }),
            "RansacLoopOptions.local_optimization_rounds");
}

TEST(RansacSampling, DistinctIndicesInRangeAndAFixedSequence) {
  std::mt19937_64 rng(0);
  std::array<size_t, 6> sample;
  std::vector<int> histogram(10, 0);
  for (int k = 0; k < 10000; ++k) {
    ransac_internal::SampleIndices(rng, 10, sample);
    EXPECT_EQ(std::set<size_t>(sample.begin(), sample.end()).size(), 6u);
    for (size_t i : sample) {
      ASSERT_LT(i, 10u);
      ++histogram[i];
    }
  }
  for (int h : histogram) EXPECT_NEAR(h, 6000, 300);  // 6 of 10 per draw, ±4σ
  // The sequence itself is pinned: seeded RANSAC results everywhere depend on it.
  std::mt19937_64 fixed(0);
  std::vector<uint64_t> first;
  for (int k = 0; k < 8; ++k) first.push_back(UniformIndex(fixed, 1000));
  EXPECT_EQ(first, (std::vector<uint64_t>{159, 992, 39, 597, 542, 57, 631, 423}));
}

}  // namespace
}  // namespace traverse
