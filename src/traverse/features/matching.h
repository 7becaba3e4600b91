// Descriptor matching: nearest neighbours by L2 (float descriptors) or
// Hamming distance (binary), with Lowe's ratio test, mutual consistency and
// SURF's Laplacian-sign gating; unconstrained, or restricted to candidates
// a geometric constraint allows (rectified stereo, a motion prior, any
// region per feature).
//
//   MatchOptions options;                               // ratio 0.8, mutual
//   std::vector<Match> m = MatchDescriptors(a, b, options);
//   // Rectified stereo: same row ± 1 px, disparity 0..128 px.
//   std::vector<Match> s = MatchStereo(left, right, {.max_row_difference = 1.0f}, options);
//   // Frame to frame, within 20 px of where the motion prior puts each feature.
//   std::vector<Match> t = MatchWithPrior(prev, cur, predicted_in_cur, 20.0f, options);
//
// Every variant computes the same thing on its candidate set C ⊆ query ×
// train: for query q, the best and second-best train features among its
// candidates; the ratio test accepts when best < max_ratio · second (a query
// with a single candidate has no second and passes); the mutual test accepts
// when q is also the best query for that train feature among the queries
// that have it as a candidate. Equal distances resolve to the lower index.
// A constrained match is therefore the unconstrained match with every pair
// outside C removed (up to the rounding of the float distances); the
// constrained variants find C through a grid over the train keypoints, in
// time proportional to |C| (plus the grid cells the regions touch).
//
// Unconstrained float matching computes the distances blockwise through one
// matrix product, |q - t|² = |q|² + |t|² - 2 q·t (Eigen's GEMM, vectorised),
// and reports exact distances for the accepted matches; binary matching uses
// 64-bit popcounts (the POPCNT instruction where the CPU has it).
#pragma once

#include <functional>
#include <limits>
#include <vector>

#include <opencv2/core/types.hpp>

#include "traverse/features/feature.h"

namespace traverse {

struct Match {
  int query = -1;  // index into the query features
  int train = -1;  // index into the train features
  // L2 distance (float descriptors) or number of differing bits (binary).
  float distance = 0.0f;
  // Distance of the query's second-best candidate; infinity if it had one.
  float second_distance = std::numeric_limits<float>::infinity();
};

struct MatchOptions {
  // Lowe's ratio test on distances (not squared): keep a match only if
  // best < max_ratio · second best. In (0, 1]; 1 disables the test.
  float max_ratio = 0.8f;
  // Mutual (cross) consistency, see the header comment.
  bool mutual = true;
  // Reject matches farther than this (L2 units or bits; > 0, infinity = no limit).
  float max_distance = std::numeric_limits<float>::infinity();
  // Never pair keypoints whose Laplacian signs are both known and differ (SURF).
  bool use_laplacian_sign = true;
  // Threads (<= 0: hardware); the result is identical for every count.
  int num_threads = 1;

  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("MatchOptions", field, ...)
};

// Matches of every query feature against every train feature. Query and
// train must have the same descriptor type and length (checked). Sorted by
// query index.
std::vector<Match> MatchDescriptors(const Features& query, const Features& train, const MatchOptions& options);

// Rectified stereo pair, query = left, train = right: candidates satisfy
// |v_L - v_R| <= max_row_difference and min_disparity <= u_L - u_R <= max_disparity.
struct StereoMatchConstraint {
  float max_row_difference = 1.0f;  // [px] (>= 0)
  float min_disparity = 0.0f;       // [px]
  float max_disparity = 128.0f;     // [px] (>= min_disparity)
};
std::vector<Match> MatchStereo(const Features& left, const Features& right, const StereoMatchConstraint& constraint,
                               const MatchOptions& options);

// Temporal matching with a motion prior: the candidates of query q are the
// train keypoints within `radius` px (Euclidean) of predicted[q], one
// prediction per query (non-finite: no candidates).
std::vector<Match> MatchWithPrior(const Features& query, const Features& train,
                                  const std::vector<cv::Point2f>& predicted, float radius,
                                  const MatchOptions& options);

// General form: the candidates of query q are the train keypoints inside
// regions[q] (x <= u <= x + width, y <= v <= y + height; a negative or
// non-finite region has none) for which accept(q, t) holds, if given.
// With num_threads > 1, accept is called from several threads at once.
std::vector<Match> MatchInRegions(const Features& query, const Features& train,
                                  const std::vector<cv::Rect2f>& regions, const MatchOptions& options,
                                  const std::function<bool(int query, int train)>& accept = {});

}  // namespace traverse
