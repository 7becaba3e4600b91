// A generic RANSAC loop (Fischler & Bolles 1981, "Random sample consensus",
// CACM 24(6)) with local optimisation of each new best hypothesis (LO-RANSAC:
// Chum, Matas & Kittler 2003, "Locally optimized RANSAC", DAGM) and adaptive
// stopping, over any model an `Estimator` can fit from a minimal sample — as
// COLMAP's `RANSAC<Estimator>` / `LORANSAC<Estimator, LocalEstimator>`. The
// stereo VO's 3-point rigid motion (odometry/motion_estimation.cc) runs on it;
// so can polynomial warps fitted to orbital tie points (6 per axis) or the
// affine / homography models of a target tracker.
//
// An estimator is a small class over its data, indexed 0 … NumData() − 1:
//
//   struct LineEstimator {                        // y = a x + b through 2-D points
//     using Model = Eigen::Vector2d;              // (a, b)
//     static constexpr int kMinSampleSize = 2;
//     std::span<const Eigen::Vector2d> points;
//
//     size_t NumData() const { return points.size(); }
//     // Optional: kDegenerate / kRejected samples are skipped (and counted) before Estimate.
//     SampleValidity CheckSample(std::span<const size_t> s) const {
//       return points[s[0]].x() == points[s[1]].x() ? SampleValidity::kDegenerate : SampleValidity::kValid;
//     }
//     std::optional<Model> Estimate(std::span<const size_t> s) const { ... }
//     // One residual per datum; an inlier has residual ≤ RansacLoopOptions::inlier_threshold.
//     void Residuals(const Model& m, std::span<double> r) const {
//       for (size_t i = 0; i < points.size(); ++i) r[i] = std::abs(points[i].y() - (m(0) * points[i].x() + m(1)));
//     }
//     // Optional: a better model from the inliers of `m` (e.g. least squares over them).
//     std::optional<Model> LocalOptimize(const Model& m, const std::vector<bool>& inliers) const { ... }
//   };
//
//   RansacLoopOptions options;
//   options.inlier_threshold = 0.05;              // in the unit of Residuals: here metres
//   options.min_inliers = 20;
//   const RansacLoopReport<Eigen::Vector2d> report = RansacLoop(LineEstimator{points}, options);
//   if (report.success) Use(*report.model, report.inlier_mask);
//   else log(report.failure_reason);              // expected failure, never thrown
//
// The loop, per iteration (one iteration = one sample drawn, whatever
// becomes of it):
//   1. Draw kMinSampleSize distinct indices uniformly (SampleIndices below).
//   2. CheckSample, if the estimator has it: skip degenerate samples and
//      samples the estimator rejects on other grounds (e.g. a rigidity test),
//      counted apart. Estimate returning nullopt counts as degenerate.
//   3. Score the hypothesis over all data: support = (inliers, sum of their
//      residuals); more inliers win, equal counts go to the smaller sum
//      (COLMAP's InlierSupportMeasurer).
//   4. If local optimisation is on, the estimator has LocalOptimize, and the
//      hypothesis has more raw inliers than any before it (at least
//      kMinSampleSize), refine it up to local_optimization_rounds times:
//      each refinement is re-scored and kept only if its support is better,
//      and the rounds stop once the inlier count stops growing. Refining
//      only new raw bests costs O(log N) refinements per run (Chum et al.).
//   5. If the (refined) hypothesis beats the best so far, it becomes the best,
//      and the number of samples needed is updated (Hartley & Zisserman
//      2004, §4.7.1): N = log(1 − confidence) / log(1 − w^s), with w the best
//      inlier ratio and s = kMinSampleSize — the probability that no drawn
//      sample was all inliers is then below 1 − confidence. The loop runs
//      while iterations < max_iterations and < max(min_iterations, N).
//
// Determinism: the samples come from std::mt19937_64 seeded with
// random_seed, mapped to indices by Lemire's method, whose output (unlike
// std::uniform_int_distribution's) is the same on every standard library;
// so the same data, estimator and seed give the same report everywhere.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "traverse/util/random.h"

namespace traverse {

// What an estimator's CheckSample says of a minimal sample.
enum class SampleValidity {
  kValid,
  kDegenerate,  // cannot fix a unique model (coincident, collinear, ...)
  kRejected,    // fixes one, but fails a consistency test (e.g. rigidity); counted apart
};

// The required part of an estimator (see the top of this file).
template <typename E>
concept RansacEstimator =
    requires { typename E::Model; } && std::convertible_to<decltype(E::kMinSampleSize), int> &&
    requires(const E& estimator, std::span<const size_t> sample, const typename E::Model& model,
             std::span<double> residuals) {
      requires E::kMinSampleSize >= 1;
      { estimator.NumData() } -> std::convertible_to<size_t>;
      { estimator.Estimate(sample) } -> std::same_as<std::optional<typename E::Model>>;
      estimator.Residuals(model, residuals);
    };

// Optional: samples are screened before Estimate.
template <typename E>
concept RansacSampleChecker = RansacEstimator<E> && requires(const E& estimator, std::span<const size_t> sample) {
  { estimator.CheckSample(sample) } -> std::same_as<SampleValidity>;
};

// Optional: new best hypotheses are refined from their inliers (LO-RANSAC).
template <typename E>
concept RansacLocalOptimizer =
    RansacEstimator<E> && requires(const E& estimator, const typename E::Model& model, const std::vector<bool>& mask) {
      { estimator.LocalOptimize(model, mask) } -> std::same_as<std::optional<typename E::Model>>;
    };

struct RansacLoopOptions {
  // A datum is an inlier of a model iff its residual (Estimator::Residuals)
  // is ≤ this, in the residual's unit; NaN residuals never are. Not NaN.
  double inlier_threshold = 1.0;
  // Upper bound on samples drawn (degenerate and rejected ones included), ≥ 1.
  int max_iterations = 1000;
  // Lower bound on samples drawn before adaptive stopping may end the loop,
  // in [0, max_iterations].
  int min_iterations = 0;
  // Stop once the probability that some drawn sample was all inliers reaches
  // this: N = log(1 − p) / log(1 − w^kMinSampleSize). In (0, 1).
  double confidence = 0.999;
  // success needs at least max(min_inliers, kMinSampleSize) inliers, ≥ 0.
  int min_inliers = 0;
  // Local optimisation of each new best raw hypothesis, when the estimator
  // has LocalOptimize (ignored otherwise); at most this many refinements
  // each, ≥ 0.
  bool local_optimization = true;
  int local_optimization_rounds = 4;
  uint64_t random_seed = 0;

  void Check() const;  // throws OptionError("RansacLoopOptions", field, ...)
};

enum class RansacLoopStatus {
  kSuccess,
  kTooFewData,      // fewer data than kMinSampleSize: nothing was drawn
  kNoValidSample,   // every sample drawn was degenerate or rejected: no model
  kTooFewInliers,   // the best model has fewer than the inliers required (it is reported)
};
const char* RansacLoopStatusName(RansacLoopStatus status);

template <typename Model>
struct RansacLoopReport {
  bool success = false;
  RansacLoopStatus status = RansacLoopStatus::kTooFewData;
  std::string failure_reason;      // empty on success
  std::optional<Model> model;      // the best hypothesis (after local optimisation); also on kTooFewInliers
  std::vector<bool> inlier_mask;   // under `model`, one entry per datum (all false without a model)
  int num_inliers = 0;
  double residual_sum = 0.0;       // over the inliers of `model`
  int num_data = 0;
  int num_iterations = 0;          // samples drawn
  int num_degenerate_samples = 0;  // skipped: CheckSample said kDegenerate, or Estimate gave nullopt
  int num_rejected_samples = 0;    // skipped: CheckSample said kRejected
  int num_local_optimizations = 0; // hypotheses given to local optimisation
};

namespace ransac_internal {

// sample.size() distinct indices in [0, n) (n ≥ sample.size(), unchecked):
// each drawn by UniformIndex (util/random.h: Lemire's multiply-and-reject,
// the same on every standard library; the call sequence on the generator
// must stay this one, or every seeded result changes) and drawn again while it repeats an earlier one,
// in order — so a sample is uniform over the ordered distinct tuples.
inline void SampleIndices(std::mt19937_64& rng, size_t n, std::span<size_t> sample) {
  for (size_t k = 0; k < sample.size(); ++k) {
    bool repeated = true;
    while (repeated) {
      sample[k] = static_cast<size_t>(UniformIndex(rng, n));
      repeated = false;
      for (size_t j = 0; j < k && !repeated; ++j) repeated = sample[j] == sample[k];
    }
  }
}

// Inliers of a model and the sum of their residuals; compares as the support
// of step 3 at the top of this file.
struct Support {
  int count = -1;
  double residual_sum = std::numeric_limits<double>::infinity();

  bool BetterThan(const Support& other) const {
    return count > other.count || (count == other.count && residual_sum < other.residual_sum);
  }
};

template <typename E>
Support Score(const E& estimator, const typename E::Model& model, double threshold, std::vector<double>* residuals,
              std::vector<bool>* mask) {
  const std::span<double> r(*residuals);
  estimator.Residuals(model, r);
  std::vector<bool>& m = *mask;
  m.assign(r.size(), false);
  int count = 0;
  double sum = 0.0;
  for (size_t i = 0; i < r.size(); ++i) {
    if (r[i] <= threshold) {
      m[i] = true;
      ++count;
      sum += r[i];
    }
  }
  return Support{count, sum};
}

std::string FailureReason(RansacLoopStatus status, int num_data, int min_sample_size, int num_iterations,
                          int num_degenerate, int num_rejected, int num_inliers, int min_inliers);

}  // namespace ransac_internal

// Runs the loop at the top of this file. Invalid options throw (Error, from
// options.Check()); every failure on the data is a report with a reason.
template <RansacEstimator E>
RansacLoopReport<typename E::Model> RansacLoop(const E& estimator, const RansacLoopOptions& options) {
  using Model = typename E::Model;
  using ransac_internal::Support;
  constexpr int kSampleSize = E::kMinSampleSize;
  options.Check();
  RansacLoopReport<Model> report;
  const size_t n = estimator.NumData();
  report.num_data = static_cast<int>(n);
  report.inlier_mask.assign(n, false);
  const int min_inliers = std::max(options.min_inliers, kSampleSize);
  auto finish = [&](RansacLoopStatus status) {
    report.status = status;
    report.success = status == RansacLoopStatus::kSuccess;
    if (!report.success) {
      report.failure_reason = ransac_internal::FailureReason(
          status, report.num_data, kSampleSize, report.num_iterations, report.num_degenerate_samples,
          report.num_rejected_samples, report.num_inliers, min_inliers);
    }
    return report;
  };
  if (n < static_cast<size_t>(kSampleSize)) return finish(RansacLoopStatus::kTooFewData);

  const double log_failure = std::log(1.0 - options.confidence);
  std::mt19937_64 rng(options.random_seed);
  std::array<size_t, kSampleSize> sample;
  std::vector<double> residuals(n);
  std::vector<bool> mask, lo_mask;
  Support best;
  int best_raw_count = -1;  // the largest raw (unrefined) inlier count so far: triggers local optimisation
  int needed = options.max_iterations;
  while (report.num_iterations < options.max_iterations &&
         report.num_iterations < std::max(options.min_iterations, needed)) {
    ++report.num_iterations;
    ransac_internal::SampleIndices(rng, n, sample);
    if constexpr (RansacSampleChecker<E>) {
      const SampleValidity validity = estimator.CheckSample(std::span<const size_t>(sample));
      if (validity == SampleValidity::kDegenerate) {
        ++report.num_degenerate_samples;
        continue;
      }
      if (validity == SampleValidity::kRejected) {
        ++report.num_rejected_samples;
        continue;
      }
    }
    std::optional<Model> hypothesis = estimator.Estimate(std::span<const size_t>(sample));
    if (!hypothesis) {
      ++report.num_degenerate_samples;
      continue;
    }
    Support support = ransac_internal::Score(estimator, *hypothesis, options.inlier_threshold, &residuals, &mask);
    if constexpr (RansacLocalOptimizer<E>) {
      if (options.local_optimization && support.count > best_raw_count && support.count >= kSampleSize) {
        best_raw_count = support.count;
        ++report.num_local_optimizations;
        for (int round = 0; round < options.local_optimization_rounds; ++round) {
          std::optional<Model> refined = estimator.LocalOptimize(*hypothesis, mask);
          if (!refined) break;
          const Support lo =
              ransac_internal::Score(estimator, *refined, options.inlier_threshold, &residuals, &lo_mask);
          if (!lo.BetterThan(support)) break;
          const bool grew = lo.count > support.count;
          hypothesis = std::move(refined);
          support = lo;
          mask.swap(lo_mask);
          if (!grew) break;
        }
      }
    }
    if (support.BetterThan(best)) {
      best = support;
      report.model = std::move(hypothesis);
      report.inlier_mask = mask;
      report.num_inliers = support.count;
      report.residual_sum = support.residual_sum;
      // w^s by repeated products, as (w·w)·w for s = 3: bit for bit the
      // expression the rigid-motion RANSAC used before this loop existed.
      const double w = static_cast<double>(support.count) / static_cast<double>(n);
      double w_s = 1.0;
      for (int k = 0; k < kSampleSize; ++k) w_s *= w;
      const double log_miss = std::log1p(-w_s);  // log P(a sample is not all inliers)
      if (w >= 1.0) {
        needed = 0;
      } else if (log_miss < 0.0) {
        needed = static_cast<int>(std::min<double>(options.max_iterations, std::ceil(log_failure / log_miss)));
      }
    }
  }
  if (!report.model) return finish(RansacLoopStatus::kNoValidSample);
  if (report.num_inliers < min_inliers) return finish(RansacLoopStatus::kTooFewInliers);
  return finish(RansacLoopStatus::kSuccess);
}

}  // namespace traverse
