#include "traverse/features/matching.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/thread_pool.h"

namespace traverse {

void MatchOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "MatchOptions");
  b.Add("match-ratio", &max_ratio, "max_ratio", "matching: Lowe's ratio test, best < ratio · second best (1 = off)");
  b.Add("match-mutual", &mutual, "mutual", "matching: require mutual best matches");
  b.Add("match-max-distance", &max_distance, "max_distance", "matching: maximum descriptor distance");
  b.Add("match-laplacian-sign", &use_laplacian_sign, "use_laplacian_sign",
        "matching: never pair opposite Laplacian signs (SURF)");
  b.Add("match-threads", &num_threads, "num_threads", "matching: threads (<= 0: all cores)");
}

void MatchOptions::Check() const {
  constexpr const char* kOwner = "MatchOptions";
  if (!(max_ratio > 0.0f && max_ratio <= 1.0f)) {
    throw OptionError(kOwner, "max_ratio", fmt::format("a ratio in (0, 1], got {}", max_ratio));
  }
  if (!(max_distance > 0.0f)) {  // +inf allowed
    throw OptionError(kOwner, "max_distance", fmt::format("a positive distance, got {}", max_distance));
  }
}

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

void CheckCompatible(const Features& query, const Features& train) {
  query.CheckConsistent();
  train.CheckConsistent();
  TRV_CHECK(query.descriptor_type == train.descriptor_type)
      << "matching " << DescriptorTypeName(query.descriptor_type) << " against "
      << DescriptorTypeName(train.descriptor_type) << " descriptors";
  if (!query.empty() && !train.empty()) {
    TRV_CHECK_EQ(query.descriptors.cols, train.descriptors.cols);
  }
}

// Best two candidates of a query and best query of a train feature, in
// "cost" units: squared L2 for float descriptors, bits for binary ones.
// Candidates are offered in increasing index order, so strict comparisons
// keep the lower index on ties; a tie with the best becomes the second.
struct QueryBest {
  float c1 = kInf, c2 = kInf;
  int t1 = -1;
  void Offer(float c, int t) {
    if (c < c1) {
      c2 = c1;
      c1 = c;
      t1 = t;
    } else if (c < c2) {
      c2 = c;
    }
  }
};

struct TrainBest {
  float c = kInf;
  int q = -1;
  void Offer(float cost, int query) {
    if (cost < c) {
      c = cost;
      q = query;
    }
  }
};

std::vector<int8_t> Signs(const Features& f, bool use) {
  std::vector<int8_t> signs(f.keypoints.size(), 0);
  if (!use) return signs;
  for (size_t i = 0; i < f.keypoints.size(); ++i) signs[i] = static_cast<int8_t>(f.keypoints[i].laplacian_sign);
  return signs;
}

bool AnySign(const std::vector<int8_t>& signs) {
  return std::any_of(signs.begin(), signs.end(), [](int8_t s) { return s != 0; });
}

inline bool Opposite(int8_t a, int8_t b) { return a != 0 && b != 0 && a != b; }

// ----------------------------------------------------------------------------
// Distances

inline float SquaredL2(const float* a, const float* b, int d) {
  if (d == 64) {
    using V = Eigen::Matrix<float, 64, 1>;
    return (Eigen::Map<const V>(a) - Eigen::Map<const V>(b)).squaredNorm();
  }
  if (d == 128) {
    using V = Eigen::Matrix<float, 128, 1>;
    return (Eigen::Map<const V>(a) - Eigen::Map<const V>(b)).squaredNorm();
  }
  return (Eigen::Map<const Eigen::VectorXf>(a, d) - Eigen::Map<const Eigen::VectorXf>(b, d)).squaredNorm();
}

// Hamming distances by 64-bit popcounts. The loops are compiled twice: with
// the POPCNT instruction (chosen at run time where the CPU has it: every
// x86-64 since 2008) and portable; dispatch is per row of train features, so
// the per-pair work stays inlined.
inline uint32_t HammingBits(const uint8_t* a, const uint8_t* b, int bytes) {
  uint32_t bits = 0;
  int k = 0;
  for (; k + 8 <= bytes; k += 8) {
    uint64_t x, y;
    std::memcpy(&x, a + k, 8);
    std::memcpy(&y, b + k, 8);
    bits += static_cast<uint32_t>(__builtin_popcountll(x ^ y));
  }
  for (; k < bytes; ++k) bits += static_cast<uint32_t>(__builtin_popcount(static_cast<unsigned>(a[k] ^ b[k])));
  return bits;
}

// costs[j] = Hamming(query, train row j) for j < m (rows `stride` bytes apart).
__attribute__((always_inline)) inline void HammingRowImpl(const uint8_t* query, const uint8_t* train, size_t stride,
                                                          int m, int bytes, float* costs) {
  if (bytes == 32) {  // ORB: four words, unrolled
    uint64_t q[4];
    std::memcpy(q, query, 32);
    for (int j = 0; j < m; ++j) {
      uint64_t t[4];
      std::memcpy(t, train + static_cast<size_t>(j) * stride, 32);
      costs[j] = static_cast<float>(__builtin_popcountll(q[0] ^ t[0]) + __builtin_popcountll(q[1] ^ t[1]) +
                                    __builtin_popcountll(q[2] ^ t[2]) + __builtin_popcountll(q[3] ^ t[3]));
    }
    return;
  }
  for (int j = 0; j < m; ++j) costs[j] = static_cast<float>(HammingBits(query, train + static_cast<size_t>(j) * stride, bytes));
}

using HammingRowFn = void (*)(const uint8_t*, const uint8_t*, size_t, int, int, float*);

void HammingRowPortable(const uint8_t* query, const uint8_t* train, size_t stride, int m, int bytes, float* costs) {
  HammingRowImpl(query, train, stride, m, bytes, costs);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define TRV_HAVE_POPCNT_DISPATCH 1
__attribute__((target("popcnt"))) void HammingRowPopcnt(const uint8_t* query, const uint8_t* train, size_t stride,
                                                        int m, int bytes, float* costs) {
  HammingRowImpl(query, train, stride, m, bytes, costs);
}
#endif

HammingRowFn SelectHammingRow() {
#ifdef TRV_HAVE_POPCNT_DISPATCH
  if (__builtin_cpu_supports("popcnt")) return HammingRowPopcnt;
#endif
  return HammingRowPortable;
}

const HammingRowFn kHammingRow = SelectHammingRow();

// Cost of one pair (squared L2 or bits).
inline float PairCost(const Features& q, int qi, const Features& t, int ti) {
  const int d = q.descriptors.cols;
  if (q.descriptor_type == DescriptorType::kFloatL2) {
    return SquaredL2(q.descriptors.ptr<float>(qi), t.descriptors.ptr<float>(ti), d);
  }
  float bits;
  kHammingRow(q.descriptors.ptr<uint8_t>(qi), t.descriptors.ptr<uint8_t>(ti), 0, 1, d, &bits);
  return bits;
}

float CostToDistance(DescriptorType type, float cost) {
  return type == DescriptorType::kFloatL2 ? std::sqrt(std::max(cost, 0.0f)) : cost;
}

// Applies the ratio, distance and mutual tests. `exact_cost(q, t)` gives the
// reported distance's cost (the float GEMM costs are recomputed exactly).
template <typename ExactCost>
std::vector<Match> Finalise(DescriptorType type, const std::vector<QueryBest>& query_best,
                            const std::vector<TrainBest>& train_best, const MatchOptions& options,
                            ExactCost&& exact_cost) {
  std::vector<Match> matches;
  for (int q = 0; q < static_cast<int>(query_best.size()); ++q) {
    const QueryBest& b = query_best[static_cast<size_t>(q)];
    if (b.t1 < 0) continue;
    if (options.mutual && train_best[static_cast<size_t>(b.t1)].q != q) continue;
    const float d1 = CostToDistance(type, b.c1);
    const float d2 = CostToDistance(type, b.c2);
    if (options.max_ratio < 1.0f && !(d1 < options.max_ratio * d2)) continue;
    Match m;
    m.query = q;
    m.train = b.t1;
    m.distance = CostToDistance(type, exact_cost(q, b.t1));
    m.second_distance = d2;
    if (!(m.distance <= options.max_distance)) continue;
    matches.push_back(m);
  }
  return matches;
}

// ----------------------------------------------------------------------------
// Unconstrained

constexpr int kQueryBlock = 256;

std::vector<Match> MatchFloatAll(const Features& query, const Features& train, const MatchOptions& options) {
  const int n = query.size(), m = train.size(), d = query.descriptors.cols;
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::Map<const RowMajor> Q(query.descriptors.ptr<float>(), n, d);
  const Eigen::Map<const RowMajor> T(train.descriptors.ptr<float>(), m, d);
  const Eigen::VectorXf qn = Q.rowwise().squaredNorm();
  const Eigen::VectorXf tn = T.rowwise().squaredNorm();
  const std::vector<int8_t> qs = Signs(query, options.use_laplacian_sign);
  const std::vector<int8_t> ts = Signs(train, options.use_laplacian_sign);
  const bool gate = AnySign(qs) && AnySign(ts);
  std::vector<float> train_sign(static_cast<size_t>(m));
  for (int j = 0; j < m; ++j) train_sign[static_cast<size_t>(j)] = ts[static_cast<size_t>(j)];

  const int num_blocks = (n + kQueryBlock - 1) / kQueryBlock;
  std::vector<QueryBest> query_best(static_cast<size_t>(n));
  // Per block, the best query of every train feature (structure of arrays,
  // so that the update below vectorises).
  std::vector<std::vector<float>> block_cost(static_cast<size_t>(num_blocks));
  std::vector<std::vector<int>> block_query(static_cast<size_t>(num_blocks));
  ParallelFor(0, num_blocks, options.num_threads, [&](int64_t block) {
    const int q0 = static_cast<int>(block) * kQueryBlock;
    const int b = std::min(kQueryBlock, n - q0);
    // dots(j, i) = t_j · q_{q0+i}: one column per query, contiguous.
    Eigen::MatrixXf dots(m, b);
    dots.noalias() = T * Q.middleRows(q0, b).transpose();
    std::vector<float>& best_cost = block_cost[static_cast<size_t>(block)];
    std::vector<int>& best_query = block_query[static_cast<size_t>(block)];
    best_cost.assign(static_cast<size_t>(m), kInf);
    best_query.assign(static_cast<size_t>(m), -1);
    std::vector<float> cost(static_cast<size_t>(m));
    float* c = cost.data();
    const float* tnp = tn.data();
    const float* tsp = train_sign.data();
    float* bc = best_cost.data();
    int* bq = best_query.data();
    for (int i = 0; i < b; ++i) {
      const int q = q0 + i;
      const float* col = dots.data() + static_cast<ptrdiff_t>(i) * m;
      const float qq = qn[q];
      for (int j = 0; j < m; ++j) c[j] = std::max(qq + tnp[j] - 2.0f * col[j], 0.0f);
      if (gate && qs[static_cast<size_t>(q)] != 0) {
        const float sq = qs[static_cast<size_t>(q)];
        for (int j = 0; j < m; ++j) c[j] = sq * tsp[j] < 0.0f ? kInf : c[j];
      }
      QueryBest best;
      for (int j = 0; j < m; ++j) {
        if (c[j] < best.c2) best.Offer(c[j], j);
      }
      query_best[static_cast<size_t>(q)] = best;
      for (int j = 0; j < m; ++j) {
        const bool better = c[j] < bc[j];
        bc[j] = better ? c[j] : bc[j];
        bq[j] = better ? q : bq[j];
      }
    }
  });
  // Blocks hold increasing query indices: merging in order with strict
  // comparisons keeps the lower index on ties, as a sequential scan would.
  std::vector<TrainBest> train_best(static_cast<size_t>(m));
  for (int blk = 0; blk < num_blocks; ++blk) {
    for (int j = 0; j < m; ++j) {
      train_best[static_cast<size_t>(j)].Offer(block_cost[static_cast<size_t>(blk)][static_cast<size_t>(j)],
                                               block_query[static_cast<size_t>(blk)][static_cast<size_t>(j)]);
    }
  }
  return Finalise(DescriptorType::kFloatL2, query_best, train_best, options,
                  [&](int q, int t) { return SquaredL2(Q.row(q).data(), T.row(t).data(), d); });
}

std::vector<Match> MatchBinaryAll(const Features& query, const Features& train, const MatchOptions& options) {
  const int n = query.size(), m = train.size(), bytes = query.descriptors.cols;
  const std::vector<int8_t> qs = Signs(query, options.use_laplacian_sign);
  const std::vector<int8_t> ts = Signs(train, options.use_laplacian_sign);
  const bool gate = AnySign(qs) && AnySign(ts);
  const int num_blocks = (n + kQueryBlock - 1) / kQueryBlock;
  std::vector<QueryBest> query_best(static_cast<size_t>(n));
  std::vector<std::vector<TrainBest>> block_train_best(static_cast<size_t>(num_blocks));
  ParallelFor(0, num_blocks, options.num_threads, [&](int64_t block) {
    const int q0 = static_cast<int>(block) * kQueryBlock;
    const int q1 = std::min(n, q0 + kQueryBlock);
    std::vector<TrainBest>& tb = block_train_best[static_cast<size_t>(block)];
    tb.assign(static_cast<size_t>(m), TrainBest{});
    std::vector<float> cost(static_cast<size_t>(m));
    for (int q = q0; q < q1; ++q) {
      kHammingRow(query.descriptors.ptr<uint8_t>(q), train.descriptors.ptr<uint8_t>(), train.descriptors.step[0], m, bytes,
                  cost.data());
      QueryBest best;
      for (int j = 0; j < m; ++j) {
        if (gate && Opposite(qs[static_cast<size_t>(q)], ts[static_cast<size_t>(j)])) continue;
        const float c = cost[static_cast<size_t>(j)];
        if (c < best.c2) best.Offer(c, j);
        tb[static_cast<size_t>(j)].Offer(c, q);
      }
      query_best[static_cast<size_t>(q)] = best;
    }
  });
  std::vector<TrainBest> train_best(static_cast<size_t>(m));
  for (const std::vector<TrainBest>& tb : block_train_best) {
    for (int j = 0; j < m; ++j) train_best[static_cast<size_t>(j)].Offer(tb[static_cast<size_t>(j)].c, tb[static_cast<size_t>(j)].q);
  }
  return Finalise(DescriptorType::kBinaryHamming, query_best, train_best, options,
                  [&](int q, int t) { return PairCost(query, q, train, t); });
}

// ----------------------------------------------------------------------------
// Constrained

// Uniform grid over the train keypoints for rectangle queries.
class KeypointGrid {
 public:
  explicit KeypointGrid(const std::vector<Keypoint>& keypoints) {
    float x0 = kInf, y0 = kInf, x1 = -kInf, y1 = -kInf;
    int finite = 0;
    for (const Keypoint& kp : keypoints) {
      if (!std::isfinite(kp.pt.x) || !std::isfinite(kp.pt.y)) continue;
      x0 = std::min(x0, kp.pt.x);
      y0 = std::min(y0, kp.pt.y);
      x1 = std::max(x1, kp.pt.x);
      y1 = std::max(y1, kp.pt.y);
      ++finite;
    }
    if (finite == 0) return;
    // About four keypoints per cell.
    const float area = std::max((x1 - x0) * (y1 - y0), 1.0f);
    cell_ = std::clamp(2.0f * std::sqrt(area / static_cast<float>(finite)), 4.0f, 256.0f);
    origin_ = {x0, y0};
    nx_ = static_cast<int>((x1 - x0) / cell_) + 1;
    ny_ = static_cast<int>((y1 - y0) / cell_) + 1;
    std::vector<int> count(static_cast<size_t>(nx_) * ny_ + 1, 0);
    std::vector<int> cell_of(keypoints.size(), -1);
    for (size_t i = 0; i < keypoints.size(); ++i) {
      const cv::Point2f& p = keypoints[i].pt;
      if (!std::isfinite(p.x) || !std::isfinite(p.y)) continue;
      cell_of[i] = CellY(p.y) * nx_ + CellX(p.x);
      ++count[static_cast<size_t>(cell_of[i]) + 1];
    }
    for (size_t c = 1; c < count.size(); ++c) count[c] += count[c - 1];
    begin_ = count;
    index_.resize(static_cast<size_t>(finite));
    for (size_t i = 0; i < keypoints.size(); ++i) {  // increasing index within each cell
      if (cell_of[i] >= 0) index_[static_cast<size_t>(count[static_cast<size_t>(cell_of[i])]++)] = static_cast<int>(i);
    }
    points_.reserve(keypoints.size());
    for (const Keypoint& kp : keypoints) points_.push_back(kp.pt);
  }

  // Calls fn(i) for every keypoint with x0 <= u <= x1 and y0 <= v <= y1.
  template <typename Fn>
  void ForEachIn(float x0, float y0, float x1, float y1, Fn&& fn) const {
    if (index_.empty() || !(x0 <= x1) || !(y0 <= y1)) return;
    const int cx0 = CellX(x0), cx1 = CellX(x1), cy0 = CellY(y0), cy1 = CellY(y1);
    for (int cy = cy0; cy <= cy1; ++cy) {
      for (int cx = cx0; cx <= cx1; ++cx) {
        const int c = cy * nx_ + cx;
        for (int k = begin_[static_cast<size_t>(c)]; k < begin_[static_cast<size_t>(c) + 1]; ++k) {
          const int i = index_[static_cast<size_t>(k)];
          const cv::Point2f& p = points_[static_cast<size_t>(i)];
          if (p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1) fn(i);
        }
      }
    }
  }

 private:
  int CellX(float x) const {
    return std::clamp(static_cast<int>(std::floor((x - origin_.x) / cell_)), 0, nx_ - 1);
  }
  int CellY(float y) const {
    return std::clamp(static_cast<int>(std::floor((y - origin_.y) / cell_)), 0, ny_ - 1);
  }

  float cell_ = 1.0f;
  cv::Point2f origin_;
  int nx_ = 0, ny_ = 0;
  std::vector<int> begin_;  // per cell, into index_
  std::vector<int> index_;
  std::vector<cv::Point2f> points_;
};

// Candidate rectangle of a query (for the grid) and the exact test the
// candidates must pass.
struct Rect {
  float x0, y0, x1, y1;
};

template <typename RectOf, typename Accept>
std::vector<Match> MatchConstrained(const Features& query, const Features& train, const MatchOptions& options,
                                    RectOf&& rect_of, Accept&& accept) {
  options.Check();
  CheckCompatible(query, train);
  const int n = query.size(), m = train.size();
  if (n == 0 || m == 0) return {};
  const KeypointGrid grid(train.keypoints);
  const std::vector<int8_t> qs = Signs(query, options.use_laplacian_sign);
  const std::vector<int8_t> ts = Signs(train, options.use_laplacian_sign);

  // Candidates and their costs, per query (in increasing train index).
  std::vector<std::vector<int>> candidates(static_cast<size_t>(n));
  std::vector<std::vector<float>> costs(static_cast<size_t>(n));
  ParallelFor(0, n, options.num_threads, [&](int64_t qi) {
    const int q = static_cast<int>(qi);
    const Rect r = rect_of(q);
    std::vector<int>& cand = candidates[static_cast<size_t>(q)];
    grid.ForEachIn(r.x0, r.y0, r.x1, r.y1, [&](int t) {
      if (!Opposite(qs[static_cast<size_t>(q)], ts[static_cast<size_t>(t)]) && accept(q, t)) cand.push_back(t);
    });
    std::sort(cand.begin(), cand.end());
    std::vector<float>& cost = costs[static_cast<size_t>(q)];
    cost.resize(cand.size());
    for (size_t k = 0; k < cand.size(); ++k) cost[k] = PairCost(query, q, train, cand[k]);
  });
  std::vector<QueryBest> query_best(static_cast<size_t>(n));
  std::vector<TrainBest> train_best(static_cast<size_t>(m));
  for (int q = 0; q < n; ++q) {
    const std::vector<int>& cand = candidates[static_cast<size_t>(q)];
    for (size_t k = 0; k < cand.size(); ++k) {
      const float c = costs[static_cast<size_t>(q)][k];
      query_best[static_cast<size_t>(q)].Offer(c, cand[k]);
      train_best[static_cast<size_t>(cand[k])].Offer(c, q);
    }
  }
  return Finalise(query.descriptor_type, query_best, train_best, options,
                  [&](int q, int t) { return PairCost(query, q, train, t); });
}

// Grid rectangles are widened by this much so that rounding in the
// rectangle arithmetic never drops a candidate the exact test accepts.
constexpr float kSlack = 1e-3f;

}  // namespace

std::vector<Match> MatchDescriptors(const Features& query, const Features& train, const MatchOptions& options) {
  options.Check();
  CheckCompatible(query, train);
  if (query.empty() || train.empty()) return {};
  return query.descriptor_type == DescriptorType::kFloatL2 ? MatchFloatAll(query, train, options)
                                                           : MatchBinaryAll(query, train, options);
}

std::vector<Match> MatchStereo(const Features& left, const Features& right, const StereoMatchConstraint& c,
                               const MatchOptions& options) {
  TRV_CHECK(c.max_row_difference >= 0.0f && c.min_disparity <= c.max_disparity)
      << "stereo constraint: row difference " << c.max_row_difference << ", disparity [" << c.min_disparity << ", "
      << c.max_disparity << "]";
  return MatchConstrained(
      left, right, options,
      [&](int q) {
        const cv::Point2f& p = left.keypoints[static_cast<size_t>(q)].pt;
        return Rect{p.x - c.max_disparity - kSlack, p.y - c.max_row_difference - kSlack,
                    p.x - c.min_disparity + kSlack, p.y + c.max_row_difference + kSlack};
      },
      [&](int q, int t) {
        const cv::Point2f& l = left.keypoints[static_cast<size_t>(q)].pt;
        const cv::Point2f& r = right.keypoints[static_cast<size_t>(t)].pt;
        const float disparity = l.x - r.x;
        return std::fabs(l.y - r.y) <= c.max_row_difference && disparity >= c.min_disparity &&
               disparity <= c.max_disparity;
      });
}

std::vector<Match> MatchWithPrior(const Features& query, const Features& train,
                                  const std::vector<cv::Point2f>& predicted, float radius,
                                  const MatchOptions& options) {
  TRV_CHECK_EQ(predicted.size(), query.keypoints.size());
  TRV_CHECK(radius >= 0.0f) << "search radius " << radius;
  const float r2 = radius * radius;
  return MatchConstrained(
      query, train, options,
      [&](int q) {
        const cv::Point2f& p = predicted[static_cast<size_t>(q)];
        if (!std::isfinite(p.x) || !std::isfinite(p.y)) return Rect{1.0f, 1.0f, 0.0f, 0.0f};  // empty
        return Rect{p.x - radius - kSlack, p.y - radius - kSlack, p.x + radius + kSlack, p.y + radius + kSlack};
      },
      [&](int q, int t) {
        const cv::Point2f d = train.keypoints[static_cast<size_t>(t)].pt - predicted[static_cast<size_t>(q)];
        return d.x * d.x + d.y * d.y <= r2;
      });
}

std::vector<Match> MatchInRegions(const Features& query, const Features& train, const std::vector<cv::Rect2f>& regions,
                                  const MatchOptions& options, const std::function<bool(int, int)>& accept) {
  TRV_CHECK_EQ(regions.size(), query.keypoints.size());
  const auto valid = [](const cv::Rect2f& r) {
    return std::isfinite(r.x) && std::isfinite(r.y) && std::isfinite(r.width) && std::isfinite(r.height) &&
           r.width >= 0.0f && r.height >= 0.0f;
  };
  return MatchConstrained(
      query, train, options,
      [&](int q) {
        const cv::Rect2f& r = regions[static_cast<size_t>(q)];
        if (!valid(r)) return Rect{1.0f, 1.0f, 0.0f, 0.0f};
        return Rect{r.x - kSlack, r.y - kSlack, r.x + r.width + kSlack, r.y + r.height + kSlack};
      },
      [&](int q, int t) {
        const cv::Rect2f& r = regions[static_cast<size_t>(q)];
        const cv::Point2f& p = train.keypoints[static_cast<size_t>(t)].pt;
        const bool inside = p.x >= r.x && p.x <= r.x + r.width && p.y >= r.y && p.y <= r.y + r.height;
        return inside && (!accept || accept(q, t));
      });
}

}  // namespace traverse
