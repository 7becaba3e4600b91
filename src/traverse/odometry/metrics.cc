#include "traverse/odometry/metrics.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <map>
#include <queue>
#include <tuple>
#include <utility>

#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

nlohmann::json Num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

bool IsFinite(const Rigid3d& pose) { return pose.translation.allFinite() && pose.rotation.coeffs().allFinite(); }

// ---------------------------------------------------------------- association

// One estimated pose's search for a partner: the ground-truth indices still
// worth trying lie at `left` and below, and at `right` and above.
struct Cursor {
  int64_t left = -1;
  int64_t right = 0;
};

struct Candidate {
  double dt;
  size_t est;
  size_t gt;
  // Greedy order: smallest |Δt| first, then the earlier estimate, then the
  // earlier ground truth (std::priority_queue pops the largest, so inverted).
  bool operator<(const Candidate& o) const { return std::tie(dt, est, gt) > std::tie(o.dt, o.est, o.gt); }
};

std::string Span(const Trajectory& t) {
  if (t.empty()) return "0 poses";
  return fmt::format("{} poses, t in [{:.15g}, {:.15g}] s", t.size(), t.front().t, t.back().t);
}

void CheckFinite(const Trajectory& trajectory, const std::string& name) {
  for (size_t i = 0; i < trajectory.size(); ++i) {
    const StampedPose& p = trajectory[i];
    if (!std::isfinite(p.t) || !IsFinite(p.pose)) {
      throw Error(name, fmt::format("pose {} (t = {})", i, p.t),
                  "a finite time, position and orientation (a non-zero quaternion)");
    }
  }
}

// ------------------------------------------------------------------ alignment

struct Aligned {
  std::vector<Rigid3d> gt;   // matched ground-truth poses, as compared
  std::vector<Rigid3d> est;  // matched estimated poses, aligned (and scaled) onto gt
  Rigid3d gt_world_from_est_world;
  double scale = 1.0;
};

Aligned Align(const std::vector<Rigid3d>& gt, const std::vector<Rigid3d>& est, EvalOptions::Alignment alignment,
              const std::string& gt_name, const std::string& est_name) {
  const size_t n = gt.size();
  Aligned out;
  out.gt.reserve(n);
  out.est.reserve(n);
  switch (alignment) {
    case EvalOptions::Alignment::kStart: {
      // Both relative to their first pose rather than est mapped into the gt
      // frame: equal up to a rigid motion (which no metric sees), and
      // identical inputs then give bit-identical poses and exact zeros.
      const Rigid3d gt0_from_world = gt.front().Inverse();
      const Rigid3d est0_from_world = est.front().Inverse();
      for (size_t i = 0; i < n; ++i) {
        out.gt.push_back(gt0_from_world * gt[i]);
        out.est.push_back(est0_from_world * est[i]);
      }
      out.gt_world_from_est_world = gt.front() * est0_from_world;
      return out;
    }
    case EvalOptions::Alignment::kNone:
      out.gt = gt;
      out.est = est;
      return out;
    case EvalOptions::Alignment::kSe3:
    case EvalOptions::Alignment::kSim3: {
      const bool with_scale = alignment == EvalOptions::Alignment::kSim3;
      Eigen::Matrix3Xd src(3, n), dst(3, n);
      for (size_t i = 0; i < n; ++i) {
        src.col(static_cast<Eigen::Index>(i)) = est[i].translation;
        dst.col(static_cast<Eigen::Index>(i)) = gt[i].translation;
      }
      if (with_scale) {
        // Umeyama's scale is tr(DS)/σ²_src: undefined if either side has no spread.
        const auto spread = [](const Eigen::Matrix3Xd& m) { return (m.colwise() - m.rowwise().mean()).squaredNorm(); };
        if (!(spread(src) > 0.0)) {
          throw Error(est_name, "positions",
                      "at least two distinct matched positions for --align sim3 (the scale is undefined)");
        }
        if (!(spread(dst) > 0.0)) {
          throw Error(gt_name, "positions",
                      "at least two distinct matched positions for --align sim3 (the scale is undefined)");
        }
      }
      const Eigen::Matrix4d gt_from_est = Eigen::umeyama(src, dst, with_scale);
      const Eigen::Matrix3d sr = gt_from_est.topLeftCorner<3, 3>();
      // sR has orthogonal columns of norm s.
      const double scale = with_scale ? sr.col(0).norm() : 1.0;
      TRV_CHECK(std::isfinite(scale) && scale > 0.0) << "Umeyama scale " << scale;
      const Rigid3d rigid(Eigen::Matrix3d(sr / scale), gt_from_est.topRightCorner<3, 1>());
      out.gt = gt;
      for (const Rigid3d& e : est) {
        out.est.push_back(Rigid3d(rigid.rotation * e.rotation, rigid * (scale * e.translation)));
      }
      out.gt_world_from_est_world = rigid;
      out.scale = scale;
      return out;
    }
  }
  TRV_CHECK(false) << "unknown alignment " << static_cast<int>(alignment);
  return out;
}

// -------------------------------------------------------------------- metrics

struct Stats {
  double rmse = kNaN;
  double mean = kNaN;
};

Stats RmseAndMean(const std::vector<double>& v) {
  Stats s;
  if (v.empty()) return s;
  double sum = 0.0, sum_sq = 0.0;
  for (double x : v) {
    sum += x;
    sum_sq += x * x;
  }
  s.rmse = std::sqrt(sum_sq / static_cast<double>(v.size()));
  s.mean = sum / static_cast<double>(v.size());
  return s;
}

double Median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (v.size() % 2 == 1) return upper;
  const double lower = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

std::string FormatLength(double metres) { return fmt::format("{:g} m", metres); }

void ComputeKitti(const Aligned& a, const std::vector<double>& lengths, int step, EvalResult* r) {
  const size_t n = a.gt.size();
  // Cumulative ground-truth distance (the devkit's trajectoryDistances).
  std::vector<double> dist(n, 0.0);
  for (size_t i = 1; i < n; ++i) dist[i] = dist[i - 1] + (a.gt[i].translation - a.gt[i - 1].translation).norm();

  std::vector<double> t_sum(lengths.size(), 0.0), r_sum(lengths.size(), 0.0);
  std::vector<int> count(lengths.size(), 0);
  double t_total = 0.0, r_total = 0.0;
  size_t segments = 0;
  for (size_t first = 0; first < n; first += static_cast<size_t>(step)) {
    for (size_t k = 0; k < lengths.size(); ++k) {
      const double len = lengths[k];
      // The devkit's lastFrameFromSegmentLength scans forward from `first` for
      // dist[i] > dist[first] + len; dist is non-decreasing and len > 0, so the
      // first such index over the whole array is the same one.
      const auto it = std::upper_bound(dist.begin(), dist.end(), dist[first] + len);
      if (it == dist.end()) continue;
      const size_t last = static_cast<size_t>(it - dist.begin());
      const Rigid3d pose_delta_gt = a.gt[first].Inverse() * a.gt[last];
      const Rigid3d pose_delta_result = a.est[first].Inverse() * a.est[last];
      const Rigid3d pose_error = pose_delta_result.Inverse() * pose_delta_gt;
      const double t_err = pose_error.translation.norm() / len;
      const double r_err = RotationAngle(pose_error.rotation) / len;
      t_sum[k] += t_err;
      r_sum[k] += r_err;
      ++count[k];
      t_total += t_err;
      r_total += r_err;
      ++segments;
    }
  }

  r->kitti_segments = segments;
  if (segments > 0) {
    r->kitti_t_err_pct = 100.0 * t_total / static_cast<double>(segments);
    r->kitti_r_err_deg_per_m = kRadToDeg * r_total / static_cast<double>(segments);
  }
  std::vector<std::string> missing;
  for (size_t k = 0; k < lengths.size(); ++k) {
    KittiLengthError e;
    e.length_m = lengths[k];
    e.count = count[k];
    if (count[k] > 0) {
      e.t_err_pct = 100.0 * t_sum[k] / count[k];
      e.r_err_deg_per_m = kRadToDeg * r_sum[k] / count[k];
    } else {
      missing.push_back(FormatLength(lengths[k]));
    }
    r->kitti_per_length.push_back(e);
  }
  const double total = n > 0 ? dist.back() : 0.0;
  if (segments == 0) {
    const double shortest = *std::min_element(lengths.begin(), lengths.end());
    r->notes.push_back(fmt::format(
        "KITTI errors undefined: no segment fits, as the ground-truth path ({:.6g} m over the matched poses) is "
        "not longer than the shortest segment length ({}); choose shorter lengths, e.g. --segments 5,10,20,40",
        total, FormatLength(shortest)));
  } else if (!missing.empty()) {
    std::string list;
    for (const std::string& m : missing) list += (list.empty() ? "" : ", ") + m;
    r->notes.push_back(
        fmt::format("no KITTI segment of {} fits in the {:.6g} m ground-truth path; the KITTI averages cover the other "
                    "lengths only",
                    list, total));
  }
}

}  // namespace

// -------------------------------------------------------------------- options

std::string AlignmentName(EvalOptions::Alignment alignment) { return EnumName(alignment, kAlignmentNames); }

std::optional<EvalOptions::Alignment> ParseAlignment(std::string_view name) { return FindEnum(name, kAlignmentNames); }

void EvalOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "EvalOptions");
  b.AddEnum("align", &alignment, "alignment", kAlignmentNames,
            "alignment before measuring: start (both relative to their first matched pose), se3 / sim3 (Umeyama "
            "least squares over all matched positions, sim3 with scale), none");
  b.Add("max-time-diff", &max_time_diff, "max_time_diff", "timestamp association tolerance [s]");
  b.Add("segments", &segment_lengths, "segment_lengths",
        "KITTI segment lengths along the ground truth [m], comma-separated")
      ->delimiter(',');
  b.Add("segment-step", &segment_step_frames, "segment_step_frames",
        "start a KITTI segment every this many matched poses");
  b.Add("rpe-delta", &rpe_delta_frames, "rpe_delta_frames", "RPE pose spacing [matched poses]");
}

void EvalOptions::Check() const {
  constexpr const char* kOwner = "EvalOptions";
  if (!HasEnumName(alignment, kAlignmentNames)) {
    throw OptionError(
        kOwner, "alignment",
        fmt::format("one of {}, got value {}", EnumChoices(kAlignmentNames), static_cast<int>(alignment)));
  }
  if (!std::isfinite(max_time_diff) || max_time_diff < 0.0) {
    throw OptionError(kOwner, "max_time_diff", fmt::format("a finite number of seconds >= 0, got {}", max_time_diff));
  }
  if (segment_lengths.empty()) throw OptionError(kOwner, "segment_lengths", "at least one segment length in metres");
  for (size_t i = 0; i < segment_lengths.size(); ++i) {
    const double len = segment_lengths[i];
    if (!std::isfinite(len) || len <= 0.0) {
      throw OptionError(kOwner, "segment_lengths", fmt::format("positive segment lengths in metres, got {}", len));
    }
    for (size_t j = 0; j < i; ++j) {
      if (segment_lengths[j] == len) {
        throw OptionError(kOwner, "segment_lengths", fmt::format("distinct segment lengths, got {} twice", len));
      }
    }
  }
  if (segment_step_frames < 1) {
    throw OptionError(kOwner, "segment_step_frames",
                      fmt::format("a number of poses >= 1, got {}", segment_step_frames));
  }
  if (rpe_delta_frames < 1) {
    throw OptionError(kOwner, "rpe_delta_frames", fmt::format("a number of poses >= 1, got {}", rpe_delta_frames));
  }
}

// ---------------------------------------------------------------- association

std::vector<IndexPair> AssociateByTime(const Trajectory& gt, const Trajectory& est, double max_diff) {
  TRV_CHECK(max_diff >= 0.0) << "max_diff " << max_diff;
  const int64_t num_gt = static_cast<int64_t>(gt.size());
  if (gt.empty() || est.empty()) return {};

  // A lazy form of associate.py's "sort all candidate pairs by |Δt|, take
  // each whose poses are both free": every estimated pose keeps only its
  // nearest untried candidate in the queue. Accepting (est, gt) requires the
  // accepted neighbours in estimate order to have partners strictly before
  // and after gt; that both keeps pairs monotone and makes them unique (a
  // taken gt would be at or beyond a neighbour's partner). The allowed window
  // only shrinks as pairs are accepted, so a candidate skipped once stays
  // invalid, and the accepted pairs are those of the eager algorithm.
  std::vector<Cursor> cursors(est.size());
  std::priority_queue<Candidate> queue;
  std::map<size_t, size_t> accepted;  // est -> gt, monotone in both

  // Pushes est's nearest candidate within [lo, hi] and the tolerance, if any.
  const auto push_next = [&](size_t e, int64_t lo, int64_t hi) {
    Cursor& c = cursors[e];
    const double t = est[e].t;
    if (c.left > hi) c.left = hi;
    if (c.right < lo) c.right = lo;
    const bool left_ok = c.left >= lo && c.left >= 0 && t - gt[static_cast<size_t>(c.left)].t <= max_diff;
    const bool right_ok = c.right <= hi && c.right < num_gt && gt[static_cast<size_t>(c.right)].t - t <= max_diff;
    if (!left_ok) c.left = lo - 1;  // exhausted: further left is further away or out of the window
    if (!right_ok) c.right = hi + 1;
    if (!left_ok && !right_ok) return;
    const double dl = left_ok ? t - gt[static_cast<size_t>(c.left)].t : 0.0;
    const double dr = right_ok ? gt[static_cast<size_t>(c.right)].t - t : 0.0;
    if (left_ok && (!right_ok || dl <= dr)) {
      queue.push({dl, e, static_cast<size_t>(c.left)});
      --c.left;
    } else {
      queue.push({dr, e, static_cast<size_t>(c.right)});
      ++c.right;
    }
  };

  for (size_t e = 0; e < est.size(); ++e) {
    const double t = est[e].t;
    const auto it = std::lower_bound(gt.begin(), gt.end(), t, [](const StampedPose& p, double v) { return p.t < v; });
    cursors[e].right = it - gt.begin();
    cursors[e].left = cursors[e].right - 1;
    push_next(e, 0, num_gt - 1);
  }

  while (!queue.empty()) {
    const Candidate c = queue.top();
    queue.pop();
    // Window allowed by the accepted pairs around c.est (c.est is not accepted:
    // it has one candidate in the queue at a time and leaves when accepted).
    int64_t lo = 0, hi = num_gt - 1;
    const auto next = accepted.upper_bound(c.est);
    if (next != accepted.end()) hi = static_cast<int64_t>(next->second) - 1;
    if (next != accepted.begin()) lo = static_cast<int64_t>(std::prev(next)->second) + 1;
    const int64_t g = static_cast<int64_t>(c.gt);
    if (g >= lo && g <= hi) {
      accepted.emplace_hint(next, c.est, c.gt);
    } else {
      push_next(c.est, lo, hi);
    }
  }

  std::vector<IndexPair> pairs;
  pairs.reserve(accepted.size());
  for (const auto& [e, g] : accepted) pairs.push_back({g, e});
  return pairs;
}

// ----------------------------------------------------------------- evaluation

EvalResult Evaluate(const Trajectory& gt, const Trajectory& est, const EvalOptions& options, const std::string& gt_name,
                    const std::string& est_name) {
  options.Check();
  CheckFinite(gt, gt_name);
  CheckFinite(est, est_name);

  EvalResult r;
  r.alignment = options.alignment;
  r.gt_poses = gt.size();
  r.est_poses = est.size();
  r.rpe_delta_frames = options.rpe_delta_frames;
  r.kitti_segment_step_frames = options.segment_step_frames;
  r.matches = AssociateByTime(gt, est, options.max_time_diff);
  r.matched_poses = r.matches.size();
  const size_t n = r.matched_poses;
  if (n < 2) {
    std::string hint;
    for (const Trajectory* t : {&gt, &est}) {
      if (!t->empty() && std::max(std::abs(t->front().t), std::abs(t->back().t)) > 1e12) {
        hint = "; times above 1e12 s look like nanoseconds, and both must be seconds since the same epoch";
      }
    }
    throw Error(est_name, "timestamps",
                fmt::format("at least 2 poses within --max-time-diff {} s of a pose of {}, matched {} ({}: {}; {}: "
                            "{}){}",
                            options.max_time_diff, gt_name, n, gt_name, Span(gt), est_name, Span(est), hint));
  }

  std::vector<Rigid3d> gt_matched, est_matched;
  std::vector<StampedPose> gt_stamped;
  gt_matched.reserve(n);
  est_matched.reserve(n);
  gt_stamped.reserve(n);
  for (const IndexPair& m : r.matches) {
    gt_matched.push_back(gt[m.gt].pose);
    est_matched.push_back(est[m.est].pose);
    gt_stamped.push_back(gt[m.gt]);
  }
  const Trajectory gt_path(std::move(gt_stamped));
  r.gt_duration_s = gt_path.back().t - gt_path.front().t;
  r.distance_m = gt_path.PathLength();

  const Aligned a = Align(gt_matched, est_matched, options.alignment, gt_name, est_name);
  r.scale = a.scale;
  r.gt_world_from_est_world = a.gt_world_from_est_world;

  // ATE.
  r.ate_errors_m.resize(n);
  for (size_t i = 0; i < n; ++i) r.ate_errors_m[i] = (a.gt[i].translation - a.est[i].translation).norm();
  const Stats ate = RmseAndMean(r.ate_errors_m);
  r.ate_rmse_m = ate.rmse;
  r.ate_mean_m = ate.mean;
  r.ate_median_m = Median(r.ate_errors_m);
  r.ate_max_m = *std::max_element(r.ate_errors_m.begin(), r.ate_errors_m.end());

  // RPE.
  const size_t delta = static_cast<size_t>(options.rpe_delta_frames);
  std::vector<double> rpe_t, rpe_r;
  if (n > delta) {
    rpe_t.reserve(n - delta);
    rpe_r.reserve(n - delta);
    for (size_t i = 0; i + delta < n; ++i) {
      const size_t j = i + delta;
      const Rigid3d error = (a.gt[i].Inverse() * a.gt[j]).Inverse() * (a.est[i].Inverse() * a.est[j]);
      rpe_t.push_back(error.translation.norm());
      rpe_r.push_back(kRadToDeg * RotationAngle(error.rotation));
    }
  } else {
    r.notes.push_back(fmt::format("RPE undefined: {} matched poses leave no pair {} poses apart (--rpe-delta)", n,
                                  options.rpe_delta_frames));
  }
  r.rpe_pairs = rpe_t.size();
  const Stats rt = RmseAndMean(rpe_t), rr = RmseAndMean(rpe_r);
  r.rpe_trans_rmse_m = rt.rmse;
  r.rpe_trans_mean_m = rt.mean;
  r.rpe_rot_rmse_deg = rr.rmse;
  r.rpe_rot_mean_deg = rr.mean;

  // Final error.
  r.final_error_m = (a.gt.back().translation - a.est.back().translation).norm();
  if (r.distance_m > 0.0) {
    r.final_error_pct = 100.0 * r.final_error_m / r.distance_m;
  } else {
    r.notes.push_back(
        "final_error_pct undefined: the ground truth does not move over the matched poses (path length 0 m)");
  }

  ComputeKitti(a, options.segment_lengths, options.segment_step_frames, &r);
  return r;
}

// --------------------------------------------------------------------- output

nlohmann::json EvalResult::ToJson() const {
  nlohmann::json j;
  j["alignment"] = std::string(AlignmentName(alignment));
  j["scale"] = Num(scale);
  const Eigen::Quaterniond& q = gt_world_from_est_world.rotation;
  const Eigen::Vector3d& t = gt_world_from_est_world.translation;
  j["gt_world_from_est_world"] = {{"rotation_xyzw", {q.x(), q.y(), q.z(), q.w()}},
                                  {"translation_m", {t.x(), t.y(), t.z()}}};
  j["gt_poses"] = gt_poses;
  j["est_poses"] = est_poses;
  j["matched_poses"] = matched_poses;
  j["gt_duration_s"] = Num(gt_duration_s);
  j["distance_m"] = Num(distance_m);
  j["ate_rmse_m"] = Num(ate_rmse_m);
  j["ate_mean_m"] = Num(ate_mean_m);
  j["ate_median_m"] = Num(ate_median_m);
  j["ate_max_m"] = Num(ate_max_m);
  j["rpe_delta_frames"] = rpe_delta_frames;
  j["rpe_pairs"] = rpe_pairs;
  j["rpe_trans_m"] = Num(rpe_trans_rmse_m);
  j["rpe_trans_rmse_m"] = Num(rpe_trans_rmse_m);
  j["rpe_trans_mean_m"] = Num(rpe_trans_mean_m);
  j["rpe_rot_deg"] = Num(rpe_rot_rmse_deg);
  j["rpe_rot_rmse_deg"] = Num(rpe_rot_rmse_deg);
  j["rpe_rot_mean_deg"] = Num(rpe_rot_mean_deg);
  j["final_error_m"] = Num(final_error_m);
  j["final_error_pct"] = Num(final_error_pct);
  j["kitti_segment_step_frames"] = kitti_segment_step_frames;
  j["kitti_segments"] = kitti_segments;
  j["kitti_t_err_pct"] = Num(kitti_t_err_pct);
  j["kitti_r_err_deg_per_m"] = Num(kitti_r_err_deg_per_m);
  nlohmann::json per_length = nlohmann::json::array();
  for (const KittiLengthError& e : kitti_per_length) {
    per_length.push_back({{"length_m", e.length_m},
                          {"count", e.count},
                          {"t_err_pct", Num(e.t_err_pct)},
                          {"r_err_deg_per_m", Num(e.r_err_deg_per_m)}});
  }
  j["kitti_per_length"] = std::move(per_length);
  j["notes"] = notes;
  return j;
}

namespace {

std::string Value(double v) { return std::isfinite(v) ? fmt::format("{:.6g}", v) : "n/a"; }

}  // namespace

std::string FormatTable(const EvalResult& r) {
  std::string out = fmt::format("{} of {} estimated poses matched to {} ground-truth poses; alignment {}\n",
                                r.matched_poses, r.est_poses, r.gt_poses, AlignmentName(r.alignment));
  const std::string rpe = fmt::format("RPE (delta {}, {} pairs)", r.rpe_delta_frames, r.rpe_pairs);
  struct Row {
    std::string name, value, unit;
  };
  std::vector<Row> rows = {
      {"ATE RMSE", Value(r.ate_rmse_m), "m"},
      {"ATE mean", Value(r.ate_mean_m), "m"},
      {"ATE median", Value(r.ate_median_m), "m"},
      {"ATE max", Value(r.ate_max_m), "m"},
      {rpe + " translation RMSE", Value(r.rpe_trans_rmse_m), "m"},
      {rpe + " translation mean", Value(r.rpe_trans_mean_m), "m"},
      {rpe + " rotation RMSE", Value(r.rpe_rot_rmse_deg), "deg"},
      {rpe + " rotation mean", Value(r.rpe_rot_mean_deg), "deg"},
      {"ground-truth distance", Value(r.distance_m), "m"},
      {"ground-truth duration", Value(r.gt_duration_s), "s"},
      {"final position error", Value(r.final_error_m), "m"},
      {"final position error", Value(r.final_error_pct), "% of distance"},
      {fmt::format("KITTI translation error ({} segments)", r.kitti_segments), Value(r.kitti_t_err_pct), "%"},
      {fmt::format("KITTI rotation error ({} segments)", r.kitti_segments), Value(r.kitti_r_err_deg_per_m), "deg/m"},
  };
  if (r.alignment == EvalOptions::Alignment::kSim3) rows.push_back({"sim3 scale", Value(r.scale), "(gt / est)"});
  size_t name_width = std::string_view("metric").size(), value_width = std::string_view("value").size();
  for (const Row& row : rows) {
    name_width = std::max(name_width, row.name.size());
    value_width = std::max(value_width, row.value.size());
  }
  out += fmt::format("  {:<{}}  {:>{}}  {}\n", "metric", name_width, "value", value_width, "unit");
  for (const Row& row : rows) {
    out += fmt::format("  {:<{}}  {:>{}}  {}\n", row.name, name_width, row.value, value_width, row.unit);
  }

  out += fmt::format("KITTI segments, one starting every {} matched poses:\n", r.kitti_segment_step_frames);
  out += fmt::format("  {:>10}  {:>8}  {:>10}  {:>13}\n", "length [m]", "segments", "t_err [%]", "r_err [deg/m]");
  for (const KittiLengthError& e : r.kitti_per_length) {
    out += fmt::format("  {:>10}  {:>8}  {:>10}  {:>13}\n", fmt::format("{:g}", e.length_m), e.count,
                       Value(e.t_err_pct), Value(e.r_err_deg_per_m));
  }
  if (!r.notes.empty()) {
    out += "notes:\n";
    for (const std::string& note : r.notes) out += "  - " + note + "\n";
  }
  return out;
}

}  // namespace traverse
