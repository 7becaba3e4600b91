#include "traverse/geometry/ransac.h"

#include <fmt/format.h>

#include "traverse/util/error.h"

namespace traverse {

void RansacLoopOptions::Check() const {
  constexpr const char* kOwner = "RansacLoopOptions";
  if (std::isnan(inlier_threshold)) throw OptionError(kOwner, "inlier_threshold", "a number, got NaN");
  if (max_iterations < 1) {
    throw OptionError(kOwner, "max_iterations", fmt::format("at least 1, got {}", max_iterations));
  }
  if (min_iterations < 0 || min_iterations > max_iterations) {
    throw OptionError(kOwner, "min_iterations",
                      fmt::format("between 0 and max_iterations ({}), got {}", max_iterations, min_iterations));
  }
  if (!(confidence > 0.0 && confidence < 1.0)) {
    throw OptionError(kOwner, "confidence", fmt::format("a probability in (0, 1), got {}", confidence));
  }
  if (min_inliers < 0) throw OptionError(kOwner, "min_inliers", fmt::format("at least 0, got {}", min_inliers));
  if (local_optimization_rounds < 0) {
    throw OptionError(kOwner, "local_optimization_rounds",
                      fmt::format("at least 0, got {}", local_optimization_rounds));
  }
}

const char* RansacLoopStatusName(RansacLoopStatus status) {
  switch (status) {
    case RansacLoopStatus::kSuccess:
      return "success";
    case RansacLoopStatus::kTooFewData:
      return "too_few_data";
    case RansacLoopStatus::kNoValidSample:
      return "no_valid_sample";
    case RansacLoopStatus::kTooFewInliers:
      return "too_few_inliers";
  }
  return "unknown";
}

namespace ransac_internal {

std::string FailureReason(RansacLoopStatus status, int num_data, int min_sample_size, int num_iterations,
                          int num_degenerate, int num_rejected, int num_inliers, int min_inliers) {
  switch (status) {
    case RansacLoopStatus::kSuccess:
      return "";
    case RansacLoopStatus::kTooFewData:
      return fmt::format("too few data for RANSAC: {} (a sample needs {})", num_data, min_sample_size);
    case RansacLoopStatus::kNoValidSample:
      return fmt::format("no usable RANSAC sample among {} drawn: {} degenerate, {} rejected", num_iterations,
                         num_degenerate, num_rejected);
    case RansacLoopStatus::kTooFewInliers:
      return fmt::format("no RANSAC consensus: the best model has {} inliers of {} (need {})", num_inliers, num_data,
                         min_inliers);
  }
  return "unknown RANSAC status";
}

}  // namespace ransac_internal
}  // namespace traverse
