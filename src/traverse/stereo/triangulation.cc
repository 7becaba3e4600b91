#include "traverse/stereo/triangulation.h"

#include <fmt/format.h>

#include <cmath>

#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {

RectifiedGeometry RectifiedGeometry::FromRectifiedStereo(const RectifiedStereo& rect) {
  return RectifiedGeometry{rect.left.fx(), rect.left.fy(), rect.left.cx(), rect.left.cy(), rect.baseline};
}

bool RectifiedGeometry::IsValid() const {
  return std::isfinite(fx_px) && fx_px > 0.0 && std::isfinite(fy_px) && fy_px > 0.0 && std::isfinite(cu_px) &&
         std::isfinite(cv_px) && std::isfinite(baseline_m) && baseline_m > 0.0;
}

void TriangulationOptions::Check() const {
  constexpr const char* kOwner = "TriangulationOptions";
  if (!(std::isfinite(pixel_sigma_px) && pixel_sigma_px > 0.0)) {
    throw OptionError(kOwner, "pixel_sigma_px",
                      fmt::format("a positive pixel noise in pixels, got {}", pixel_sigma_px));
  }
  if (!(std::isfinite(min_disparity_px) && min_disparity_px > 0.0)) {
    throw OptionError(kOwner, "min_disparity_px",
                      fmt::format("a positive disparity in pixels, got {}", min_disparity_px));
  }
  if (!(max_row_difference_px > 0.0)) {  // +inf allowed: no epipolar test
    throw OptionError(kOwner, "max_row_difference_px",
                      fmt::format("a positive row difference in pixels, got {}", max_row_difference_px));
  }
}

void TriangulationOptions::Bind(OptionsBinder& binder) {
  OptionsBinder::Scope scope(binder, "TriangulationOptions");
  binder.Add("pixel-sigma", &pixel_sigma_px, "pixel_sigma_px",
             "stereo: pixel noise standard deviation on every image coordinate [px]");
  binder.Add("min-disparity", &min_disparity_px, "min_disparity_px",
             "stereo: reject matches with a smaller disparity [px]");
  binder.Add("max-row-difference", &max_row_difference_px, "max_row_difference_px",
             "stereo: reject matches whose left and right rows differ by more [px]");
}

const char* TriangulationStatusName(TriangulationStatus status) {
  switch (status) {
    case TriangulationStatus::kOk: return "ok";
    case TriangulationStatus::kNonFinite: return "non-finite coordinate";
    case TriangulationStatus::kNonPositiveDisparity: return "non-positive disparity";
    case TriangulationStatus::kBelowMinDisparity: return "disparity below the minimum";
    case TriangulationStatus::kRowMismatch: return "left and right rows differ";
  }
  return "unknown";
}

Eigen::Matrix<double, 3, 4> TriangulationJacobian(const RectifiedGeometry& g, const StereoObservation& o,
                                                  bool use_right_row) {
  const double d = o.u_left - o.u_right;
  TRV_CHECK_GT(d, 0.0) << "triangulation Jacobian at non-positive disparity";
  const double inv_d = 1.0 / d;
  const double b_d2 = g.baseline_m * inv_d * inv_d;
  const double z = g.fx_px * g.baseline_m * inv_d;
  const double v = use_right_row ? 0.5 * (o.v_left + o.v_right) : o.v_left;
  const double y = (v - g.cv_px) * z / g.fy_px;
  Eigen::Matrix<double, 3, 4> j;
  // Columns: u_L, v_L, u_R, v_R.
  j(0, 0) = -b_d2 * (o.u_right - g.cu_px);
  j(0, 1) = 0.0;
  j(0, 2) = b_d2 * (o.u_left - g.cu_px);
  j(0, 3) = 0.0;
  j(1, 0) = -y * inv_d;
  j(1, 1) = use_right_row ? 0.5 * z / g.fy_px : z / g.fy_px;
  j(1, 2) = y * inv_d;
  j(1, 3) = use_right_row ? 0.5 * z / g.fy_px : 0.0;
  j(2, 0) = -g.fx_px * b_d2;
  j(2, 1) = 0.0;
  j(2, 2) = g.fx_px * b_d2;
  j(2, 3) = 0.0;
  return j;
}

TriangulatedPoint Triangulate(const RectifiedGeometry& g, const StereoObservation& o,
                              const TriangulationOptions& options) {
  TRV_CHECK(g.IsValid()) << "rectified geometry fx " << g.fx_px << " fy " << g.fy_px << " baseline " << g.baseline_m;
  TRV_CHECK(options.pixel_sigma_px > 0.0 && options.min_disparity_px > 0.0 && options.max_row_difference_px > 0.0)
      << "TriangulationOptions not checked";
  TriangulatedPoint out;
  const bool finite = std::isfinite(o.u_left) && std::isfinite(o.v_left) && std::isfinite(o.u_right) &&
                      (!options.use_right_row || std::isfinite(o.v_right));
  if (!finite) {
    out.status = TriangulationStatus::kNonFinite;
    return out;
  }
  const double d = o.u_left - o.u_right;
  out.disparity_px = d;
  if (!(d > 0.0)) {
    out.status = TriangulationStatus::kNonPositiveDisparity;
    return out;
  }
  if (d < options.min_disparity_px) {
    out.status = TriangulationStatus::kBelowMinDisparity;
    return out;
  }
  if (options.use_right_row && std::abs(o.v_left - o.v_right) > options.max_row_difference_px) {
    out.status = TriangulationStatus::kRowMismatch;
    return out;
  }
  // Equation (1), written so that every term is a ratio of O(1) pixel
  // quantities to d (no cancellation beyond the disparity itself).
  const double v = options.use_right_row ? 0.5 * (o.v_left + o.v_right) : o.v_left;
  const double b_d = g.baseline_m / d;
  out.point = Eigen::Vector3d(b_d * (o.u_left - g.cu_px), b_d * (g.fx_px / g.fy_px) * (v - g.cv_px), b_d * g.fx_px);
  const Eigen::Matrix<double, 3, 4> j = TriangulationJacobian(g, o, options.use_right_row);
  const double var = options.pixel_sigma_px * options.pixel_sigma_px;
  out.covariance = var * (j * j.transpose());
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  out.status = TriangulationStatus::kOk;
  return out;
}

StereoObservation ProjectToStereo(const RectifiedGeometry& g, const Eigen::Vector3d& p) {
  TRV_CHECK_GT(p.z(), 0.0) << "projecting a point behind the rig";
  StereoObservation o;
  o.u_left = g.fx_px * p.x() / p.z() + g.cu_px;
  o.u_right = g.fx_px * (p.x() - g.baseline_m) / p.z() + g.cu_px;
  o.v_left = g.fy_px * p.y() / p.z() + g.cv_px;
  o.v_right = o.v_left;
  return o;
}

TriangulationBatch TriangulateAll(const RectifiedGeometry& g, std::span<const StereoObservation> observations,
                                  const TriangulationOptions& options) {
  TriangulationBatch batch;
  batch.points.reserve(observations.size());
  for (const StereoObservation& o : observations) {
    batch.points.push_back(Triangulate(g, o, options));
    ++batch.counts[static_cast<int>(batch.points.back().status)];
  }
  return batch;
}

}  // namespace traverse
