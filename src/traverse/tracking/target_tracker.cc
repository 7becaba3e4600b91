#include "traverse/tracking/target_tracker.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "traverse/tracking/designation.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// The 3D refinement's stereo (and the designation image's disparities it
// tests visibility against): small windows, so a pixel's match is its own
// neighbourhood's, at this minimum NCC.
constexpr int kRefineStereoWindowPx = 7;
constexpr double kRefineStereoMinNcc = 0.7;
using Warp = Eigen::Matrix<double, 2, 3>;  // y = A x + b: [A | b]

void Require(bool ok, const char* field, const std::string& expectation) {
  if (!ok) throw OptionError("TargetTrackerOptions", field, expectation);
}

// Bilinear sample of a CV_32F image; NaN outside [0, w-1] × [0, h-1].
inline double Sample(const cv::Mat& img, double x, double y) {
  if (!(x >= 0.0 && y >= 0.0 && x <= img.cols - 1 && y <= img.rows - 1)) return kNaN;
  const int x0 = std::min(static_cast<int>(x), img.cols - 2 < 0 ? 0 : img.cols - 2);
  const int y0 = std::min(static_cast<int>(y), img.rows - 2 < 0 ? 0 : img.rows - 2);
  const double fx = x - x0, fy = y - y0;
  const float* r0 = img.ptr<float>(y0);
  const float* r1 = img.ptr<float>(std::min(y0 + 1, img.rows - 1));
  const int x1 = std::min(x0 + 1, img.cols - 1);
  return (r0[x0] * (1 - fx) + r0[x1] * fx) * (1 - fy) + (r1[x0] * (1 - fx) + r1[x1] * fx) * fy;
}

// Full-resolution pixel <-> pyramid level L pixel (pyrDown halves about
// pixel centres: level pixel k covers full pixels 2^L k ... 2^L (k + 1) − 1).
inline double ToLevel(double full, int level) { return (full + 0.5) / std::ldexp(1.0, level) - 0.5; }
inline double ToFull(double lev, int level) { return (lev + 0.5) * std::ldexp(1.0, level) - 0.5; }

Warp WarpToLevel(const Warp& w, int level) {
  Warp out;
  const double s = std::ldexp(1.0, -level);
  out.leftCols<2>() = w.leftCols<2>() * s;
  out(0, 2) = ToLevel(w(0, 2), level);
  out(1, 2) = ToLevel(w(1, 2), level);
  return out;
}

Warp WarpToFull(const Warp& w, int level) {
  Warp out;
  const double s = std::ldexp(1.0, level);
  out.leftCols<2>() = w.leftCols<2>() * s;
  out(0, 2) = ToFull(w(0, 2), level);
  out(1, 2) = ToFull(w(1, 2), level);
  return out;
}

// The corners of a template of side `size` through the warp.
std::vector<Eigen::Vector2d> Outline(const Warp& w, int size) {
  const double h = size / 2.0;
  std::vector<Eigen::Vector2d> out;
  for (const auto& c : {Eigen::Vector2d(-h, -h), Eigen::Vector2d(h, -h), Eigen::Vector2d(h, h), Eigen::Vector2d(-h, h)}) {
    out.push_back(w.leftCols<2>() * c + w.col(2));
  }
  return out;
}

double WarpScale(const Warp& w) { return std::sqrt(std::abs(w.leftCols<2>().determinant())); }

// Sub-pixel offset of a peak from three samples (parabola), in [-0.5, 0.5].
inline double Parabola(double a, double b, double c) {
  const double d = a - 2.0 * b + c;
  if (!(d < 0.0)) return 0.0;
  return std::clamp(0.5 * (a - c) / d, -0.5, 0.5);
}

// Weighted normalised cross-correlation of two equally long sample vectors.
double Ncc(const std::vector<double>& a, const std::vector<float>& b, const std::vector<float>& w) {
  double sw = 0, ma = 0, mb = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    sw += w[k];
    ma += w[k] * a[k];
    mb += w[k] * b[k];
  }
  if (!(sw > 0)) return 0.0;
  ma /= sw;
  mb /= sw;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    const double da = a[k] - ma, db = b[k] - mb;
    sab += w[k] * da * db;
    saa += w[k] * da * da;
    sbb += w[k] * db * db;
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0.0;
}

// The disparity of `pixel` of `left` along its row of `right`, searched in
// [d_min, d_max] (NCC of a window_px window, sub-pixel), when the best score
// reaches min_ncc and the window stays inside both images.
std::optional<double> MatchAlongRow(const cv::Mat& left, const cv::Mat& right, const Eigen::Vector2d& pixel,
                                    double d_min, double d_max, int window_px, double min_ncc, double* score) {
  if (score != nullptr) *score = kNaN;
  const int w = window_px, h = w / 2;
  d_min = std::max(d_min, 0.0);
  if (!(d_max > d_min)) return std::nullopt;
  const double u = pixel.x(), v = pixel.y();
  if (u - h < 0 || v - h < 0 || u + h > left.cols - 1 || v + h > left.rows - 1) return std::nullopt;
  // The right strip covers the window at every disparity in [d_min, d_max];
  // it is clipped to the image (large disparities may leave it).
  const double strip_lo = std::max(u - d_max - h, 0.0), strip_hi = std::min(u - d_min + h, right.cols - 1.0);
  const int strip_w = static_cast<int>(std::floor(strip_hi - strip_lo));
  if (strip_w < w + 2) return std::nullopt;
  cv::Mat patch, strip;
  cv::getRectSubPix(left, cv::Size(w, w), cv::Point2f(static_cast<float>(u), static_cast<float>(v)), patch, CV_32F);
  // Strip columns sample right-image columns strip_lo + k (a fractional start
  // keeps the template's sub-pixel position).
  const double strip_cx = strip_lo + 0.5 * (strip_w - 1);
  cv::getRectSubPix(right, cv::Size(strip_w, w), cv::Point2f(static_cast<float>(strip_cx), static_cast<float>(v)),
                    strip, CV_32F);
  cv::Mat result;
  cv::matchTemplate(strip, patch, result, cv::TM_CCOEFF_NORMED);
  cv::Point best;
  double best_score = 0;
  cv::minMaxLoc(result, nullptr, &best_score, nullptr, &best);
  if (score != nullptr) *score = best_score;
  if (!(best_score >= min_ncc)) return std::nullopt;
  double off = 0.0;
  if (best.x > 0 && best.x + 1 < result.cols) {
    const float* r = result.ptr<float>(0);
    off = Parabola(r[best.x - 1], r[best.x], r[best.x + 1]);
  }
  const double u_right = strip_lo + best.x + off + h;
  const double d = u - u_right;
  if (!(d > d_min - 0.5 && d < d_max + 0.5) || !(d > 0)) return std::nullopt;
  return d;
}

}  // namespace

// One original template and the inverse compositional data of its affine
// alignment (Baker & Matthews 2004, section 3.2): the steepest-descent
// images ∇T ∂W/∂p and the inverse Gauss–Newton Hessian, computed once.
struct TargetTracker::Template {
  int size = 0;
  std::vector<Eigen::Vector2d> x;  // template coordinates (offsets from the designated pixel)
  std::vector<float> t;            // intensities, zero weighted mean
  // 1 where stereo puts the pixel on the target's surface (its disparity
  // within the tolerance of the designated point's), else 0: parallax
  // between the target and the ground before or behind it would bias the
  // affine fit as the view changes.
  std::vector<float> w;
  double t_std = 0.0;
  std::vector<Eigen::Matrix<double, 6, 1>> sd;
  Eigen::Matrix<double, 6, 6> h_inv = Eigen::Matrix<double, 6, 6>::Zero();
};

void TargetTrackerOptions::Check() const {
  Require(!template_sizes_px.empty() && template_sizes_px.size() <= 8, "template_sizes_px", "1 to 8 template sizes");
  for (size_t k = 0; k < template_sizes_px.size(); ++k) {
    const int s = template_sizes_px[k];
    Require(s >= 7 && s <= 255 && s % 2 == 1, "template_sizes_px", fmt::format("odd sizes in [7, 255] px, got {}", s));
    Require(k == 0 || s < template_sizes_px[k - 1], "template_sizes_px", "strictly decreasing sizes");
  }
  Require(search_radius_px >= 1 && search_radius_px <= 4096, "search_radius_px",
          fmt::format("a radius in [1, 4096] px, got {}", search_radius_px));
  Require(min_ncc > -1 && min_ncc < 1, "min_ncc", fmt::format("a score in (-1, 1), got {}", min_ncc));
  Require(min_affine_ncc > -1 && min_affine_ncc < 1, "min_affine_ncc",
          fmt::format("a score in (-1, 1), got {}", min_affine_ncc));
  Require(max_affine_shift_px > 0 && std::isfinite(max_affine_shift_px), "max_affine_shift_px",
          fmt::format("a positive shift [px], got {}", max_affine_shift_px));
  Require(affine_iterations >= 1 && affine_iterations <= 1000, "affine_iterations",
          fmt::format("1 to 1000 iterations, got {}", affine_iterations));
  Require(affine_epsilon_px > 0 && std::isfinite(affine_epsilon_px), "affine_epsilon_px",
          fmt::format("a positive step [px], got {}", affine_epsilon_px));
  Require(min_texture_dn > 0 && std::isfinite(min_texture_dn), "min_texture_dn",
          fmt::format("a positive standard deviation [DN], got {}", min_texture_dn));
  Require(stereo_window_px >= 5 && stereo_window_px <= 255 && stereo_window_px % 2 == 1, "stereo_window_px",
          fmt::format("an odd window in [5, 255] px, got {}", stereo_window_px));
  Require(min_stereo_ncc > -1 && min_stereo_ncc < 1, "min_stereo_ncc",
          fmt::format("a score in (-1, 1), got {}", min_stereo_ncc));
  Require(min_range_m > 0 && max_range_m > min_range_m && std::isfinite(max_range_m), "min_range_m/max_range_m",
          fmt::format("0 < min_range_m < max_range_m, got {} and {}", min_range_m, max_range_m));
  Require(surface_depth_tolerance > 0 && surface_depth_tolerance < 1, "surface_depth_tolerance",
          fmt::format("a fraction in (0, 1), got {}", surface_depth_tolerance));
  Require(recent_template_px == 0 || (recent_template_px >= 7 && recent_template_px <= 255 && recent_template_px % 2 == 1),
          "recent_template_px", fmt::format("0 or an odd size in [7, 255] px, got {}", recent_template_px));
  Require(recent_bound_px > 0 && std::isfinite(recent_bound_px), "recent_bound_px",
          fmt::format("a positive bound [px], got {}", recent_bound_px));
  Require(prediction_error_abs_m > 0 && std::isfinite(prediction_error_abs_m), "prediction_error_abs_m",
          fmt::format("a positive error [m], got {}", prediction_error_abs_m));
  Require(prediction_error_rel >= 0 && std::isfinite(prediction_error_rel), "prediction_error_rel",
          fmt::format("a non-negative fraction, got {}", prediction_error_rel));
  Require(verify_sigmas > 0 && std::isfinite(verify_sigmas), "verify_sigmas",
          fmt::format("a positive factor, got {}", verify_sigmas));
  Require(refine_points >= 50, "refine_points", fmt::format("at least 50 points, got {}", refine_points));
  Require(refine_rotation_sigma_rad > 0 && std::isfinite(refine_rotation_sigma_rad), "refine_rotation_sigma_rad",
          fmt::format("a positive angle [rad], got {}", refine_rotation_sigma_rad));
  Require(refine_min_ncc > -1 && refine_min_ncc < 1, "refine_min_ncc",
          fmt::format("in (-1, 1), got {}", refine_min_ncc));
  Require(refine_max_shift_px > 0 && std::isfinite(refine_max_shift_px), "refine_max_shift_px",
          fmt::format("a positive distance [px], got {}", refine_max_shift_px));
}

const char* TargetStatusName(TargetStatus status) {
  switch (status) {
    case TargetStatus::kTracked: return "tracked";
    case TargetStatus::kPredicted: return "predicted";
    case TargetStatus::kLost: return "lost";
  }
  return "?";
}

TargetTracker::TargetTracker(const RectifiedGeometry& geometry, const TargetTrackerOptions& options)
    : geometry_(geometry), options_(options) {
  if (!geometry_.IsValid()) throw Error("TargetTracker", "geometry", "a valid rectified stereo geometry");
  options_.Check();
}

TargetTracker::~TargetTracker() = default;
TargetTracker::TargetTracker(TargetTracker&&) noexcept = default;
TargetTracker& TargetTracker::operator=(TargetTracker&&) noexcept = default;

Eigen::Vector2d TargetTracker::Project(const Eigen::Vector3d& p) const {
  return {geometry_.cu_px + geometry_.fx_px * p.x() / p.z(), geometry_.cv_px + geometry_.fy_px * p.y() / p.z()};
}

double TargetTracker::PredictionBound(const Eigen::Vector3d& p) const {
  return options_.prediction_error_abs_m + options_.prediction_error_rel * p.norm();
}

void TargetTracker::BuildPyramid(const cv::Mat& image, std::vector<cv::Mat>* pyramid) {
  pyramid->clear();
  cv::Mat base;
  image.convertTo(base, CV_32F);
  pyramid->push_back(base);
  while (pyramid->size() < 7 && std::min(pyramid->back().cols, pyramid->back().rows) >= 64) {
    cv::Mat next;
    cv::pyrDown(pyramid->back(), next);
    pyramid->push_back(next);
  }
}

std::optional<Eigen::Vector3d> TargetTracker::StereoPoint(const cv::Mat& left, const cv::Mat& right,
                                                          const Eigen::Vector2d& pixel, double d_min, double d_max,
                                                          double* score) const {
  return StereoMatch(left, right, pixel, d_min, d_max, options_.stereo_window_px, options_.min_stereo_ncc, score);
}

std::optional<Eigen::Vector3d> TargetTracker::StereoMatch(const cv::Mat& left, const cv::Mat& right,
                                                          const Eigen::Vector2d& pixel, double d_min, double d_max,
                                                          int window_px, double min_ncc, double* score) const {
  const std::optional<double> d = MatchAlongRow(left, right, pixel, d_min, d_max, window_px, min_ncc, score);
  if (!d) return std::nullopt;
  const double z = geometry_.fx_px * geometry_.baseline_m / *d;
  const double u = pixel.x(), v = pixel.y();
  return Eigen::Vector3d((u - geometry_.cu_px) * z / geometry_.fx_px, (v - geometry_.cv_px) * z / geometry_.fy_px, z);
}

bool TargetTracker::BuildTemplate(const cv::Mat& image, const Eigen::Vector2d& pixel, int size,
                                  const std::vector<float>* mask, int mask_half, Template* out) {
  Template& t = *out;
  t = Template{};
  t.size = size;
  const int h = size / 2;
  const int side = 2 * mask_half + 1;
  std::vector<double> values;
  for (int j = -h; j <= h; ++j) {
    for (int i = -h; i <= h; ++i) {
      const double x = pixel.x() + i, y = pixel.y() + j;
      t.x.emplace_back(i, j);
      t.w.push_back(mask != nullptr ? (*mask)[static_cast<size_t>((j + mask_half) * side + i + mask_half)] : 1.0f);
      values.push_back(Sample(image, x, y));
      const double gx = 0.5 * (Sample(image, x + 1, y) - Sample(image, x - 1, y));
      const double gy = 0.5 * (Sample(image, x, y + 1) - Sample(image, x, y - 1));
      if (std::isnan(values.back()) || std::isnan(gx) || std::isnan(gy)) return false;  // off the image
      Eigen::Matrix<double, 6, 1> sd;
      sd << gx * i, gy * i, gx * j, gy * j, gx, gy;
      t.sd.push_back(sd);
    }
  }
  double sw = 0.0;
  for (const float w : t.w) sw += w;
  if (sw < 12.0) {
    std::fill(t.w.begin(), t.w.end(), 1.0f);
    sw = static_cast<double>(values.size());
  }
  double mean = 0.0;
  for (size_t k = 0; k < values.size(); ++k) mean += t.w[k] * values[k];
  mean /= sw;
  double var = 0.0;
  Eigen::Matrix<double, 6, 6> hessian = Eigen::Matrix<double, 6, 6>::Zero();
  for (size_t k = 0; k < values.size(); ++k) {
    t.t.push_back(static_cast<float>(values[k] - mean));
    var += t.w[k] * (values[k] - mean) * (values[k] - mean);
    hessian += t.w[k] * t.sd[k] * t.sd[k].transpose();
  }
  t.t_std = std::sqrt(var / sw);
  Eigen::FullPivLU<Eigen::Matrix<double, 6, 6>> lu(hessian);
  if (!(t.t_std > 1e-6) || !lu.isInvertible()) return false;
  t.h_inv = lu.inverse();
  return true;
}

std::vector<float> TargetTracker::SurfaceMask(const cv::Mat& left, const cv::Mat& right, const Eigen::Vector2d& pixel,
                                              int half, double d0) const {
  const double fb = geometry_.fx_px * geometry_.baseline_m;
  const double tol = std::max(0.5, options_.surface_depth_tolerance * d0);
  const int side = 2 * half + 1;
  std::vector<float> on_surface(static_cast<size_t>(side * side), 1.0f);
  // Small windows, so a pixel's match is its own neighbourhood's.
  constexpr int kWindowPx = 7;
  constexpr double kMinNcc = 0.5;
  int kept = 0;
  for (int j = -half; j <= half; ++j) {
    for (int i = -half; i <= half; ++i) {
      const Eigen::Vector2d q(pixel.x() + i, pixel.y() + j);
      const std::optional<Eigen::Vector3d> pq =
          StereoMatch(left, right, q, d0 - 3.0 * tol, d0 + 3.0 * tol, kWindowPx, kMinNcc, nullptr);
      const bool on = pq && std::abs(fb / pq->z() - d0) <= tol;
      on_surface[static_cast<size_t>((j + half) * side + i + half)] = on ? 1.0f : 0.0f;
      kept += on ? 1 : 0;
    }
  }
  // Too little left (a patch stereo cannot resolve): every pixel counts.
  if (kept < side * side / 8) std::fill(on_surface.begin(), on_surface.end(), 1.0f);
  return on_surface;
}

TargetState TargetTracker::Designate(const cv::Mat& left, const cv::Mat& right, const Eigen::Vector2d& pixel) {
  if (left.empty() || right.empty() || left.type() != CV_8UC1 || right.size() != left.size()) {
    throw Error("TargetTracker", "images", "a pair of 8-bit grey images of the same size");
  }
  DesignatedPatch(left, pixel, options_.template_sizes_px.front(), options_.min_texture_dn,
                  {"--target", "", "the largest template"});
  left.convertTo(original_, CV_32F);
  {
    const cv::Mat kernel = (cv::Mat_<float>(1, 3) << -0.5f, 0.0f, 0.5f);
    cv::filter2D(original_, original_gx_, CV_32F, kernel, cv::Point(-1, -1), 0.0, cv::BORDER_REPLICATE);
    cv::filter2D(original_, original_gy_, CV_32F, kernel.t(), cv::Point(-1, -1), 0.0, cv::BORDER_REPLICATE);
  }
  origin_ = pixel;
  motion_from_orig_ = Rigid3d::Identity();
  templates_.clear();
  // Stereo over the whole range of depths.
  const double fb = geometry_.fx_px * geometry_.baseline_m;
  double score = kNaN;
  const std::optional<Eigen::Vector3d> p =
      StereoPoint(left, right, pixel, fb / options_.max_range_m, fb / options_.min_range_m, &score);
  if (!p) {
    throw Error("--target", "",
                fmt::format("a point with a stereo match between {} and {} m (best NCC {:.2f} below {}, or no "
                            "disparity in range: sky, too far or a patch the right camera does not see)",
                            options_.min_range_m, options_.max_range_m, score, options_.min_stereo_ncc));
  }
  // The target's surface in the largest template.
  const double d0 = fb / p->z();
  const int hmax = options_.template_sizes_px.front() / 2;
  const std::vector<float> on_surface = SurfaceMask(left, right, pixel, hmax, d0);
  // The designation image's disparities around the target, for the 3D
  // refinement's visibility test.
  original_disparity_half_ = options_.template_sizes_px.front();
  original_disparity_ = cv::Mat();
  if (options_.refine_3d) {
    const int side = 2 * original_disparity_half_ + 1;
    original_disparity_.create(side, side, CV_32F);
    for (int j = 0; j < side; ++j) {
      for (int i = 0; i < side; ++i) {
        const Eigen::Vector2d q(pixel.x() + i - original_disparity_half_, pixel.y() + j - original_disparity_half_);
        const std::optional<double> d = MatchAlongRow(left, right, q, 0.5 * d0, 2.0 * d0, kRefineStereoWindowPx,
                                                      kRefineStereoMinNcc, nullptr);
        original_disparity_.at<float>(j, i) = d ? static_cast<float>(*d) : std::numeric_limits<float>::quiet_NaN();
      }
    }
  }
  for (const int size : options_.template_sizes_px) {
    Template t;
    if (BuildTemplate(original_, pixel, size, &on_surface, hmax, &t)) {
      templates_.push_back(std::move(t));
    } else if (templates_.empty()) {
      throw Error("--target", "", "a patch with gradients in two directions");
    }  // a smaller template without enough structure is not used
  }
  warp_ << 1, 0, pixel.x(), 0, 1, pixel.y();
  origin_point_ = *p;
  previous_ = original_;
  previous_pixel_ = pixel;
  if (options_.recent_template_px > 0) previous_mask_ = SurfaceMask(left, right, pixel, 4, d0);
  lost_ = false;
  state_ = TargetState{};
  state_.pixel = pixel;
  state_.predicted = pixel;
  state_.point = *p;
  state_.stereo_ok = true;
  state_.ncc = 1.0;
  state_.affine_ncc = 1.0;
  state_.affine_levels = static_cast<int>(templates_.size());
  state_.outline = Outline(warp_, options_.template_sizes_px.front());
  return state_;
}

bool TargetTracker::AlignLevel(const Template& t, const cv::Mat& image, Warp* warp, double* ncc) const {
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  m.topRows<2>() = *warp;
  const size_t n = t.x.size();
  std::vector<double> values(n);
  const double corner = t.size / 2.0;
  for (int it = 0; it < options_.affine_iterations; ++it) {
    double mean = 0.0, sw = 0.0;
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Vector2d y = m.topLeftCorner<2, 2>() * t.x[k] + m.topRightCorner<2, 1>();
      values[k] = Sample(image, y.x(), y.y());
      if (std::isnan(values[k])) return false;  // the template left the image
      mean += t.w[k] * values[k];
      sw += t.w[k];
    }
    mean /= sw;
    double var = 0.0;
    for (size_t k = 0; k < n; ++k) var += t.w[k] * (values[k] - mean) * (values[k] - mean);
    const double s = std::sqrt(var / sw);
    if (!(s > 1e-6)) return false;
    // Error of the gain/offset-normalised image against the template.
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    const double gain = t.t_std / s;
    for (size_t k = 0; k < n; ++k) b += t.sd[k] * (t.w[k] * ((values[k] - mean) * gain - t.t[k]));
    const Eigen::Matrix<double, 6, 1> dp = t.h_inv * b;
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    d(0, 0) += dp(0);
    d(1, 0) += dp(1);
    d(0, 1) += dp(2);
    d(1, 1) += dp(3);
    d(0, 2) += dp(4);
    d(1, 2) += dp(5);
    if (!(std::abs(d.topLeftCorner<2, 2>().determinant()) > 1e-9)) return false;
    m = m * d.inverse();
    if (!m.allFinite()) return false;
    // The largest displacement of a template corner by this update.
    const double step = std::abs(dp(4)) + std::abs(dp(5)) + corner * (dp.head<4>().cwiseAbs().sum());
    if (step < options_.affine_epsilon_px) break;
  }
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d y = m.topLeftCorner<2, 2>() * t.x[k] + m.topRightCorner<2, 1>();
    values[k] = Sample(image, y.x(), y.y());
    if (std::isnan(values[k])) return false;
  }
  *ncc = Ncc(values, t.t, t.w);
  *warp = m.topRows<2>();
  return true;
}

std::optional<TargetTracker::Refined> TargetTracker::Refine3d(const Eigen::Vector2d& pixel, double range_m,
                                                              double scale, int level,
                                                              const Rigid3d& motion_from_orig) const {
  const cv::Mat& img = pyramid_[static_cast<size_t>(level)];
  const cv::Mat& rimg = right_pyramid_[static_cast<size_t>(level)];
  const double sl = std::ldexp(1.0, level);
  // The level's pinhole (pyrDown halves about pixel centres).
  const double fx = geometry_.fx_px / sl, fy = geometry_.fy_px / sl;
  const double cu = ToLevel(geometry_.cu_px, level), cv = ToLevel(geometry_.cv_px, level);
  const double fb = fx * geometry_.baseline_m;
  const double d_target = fb / std::max(range_m, 1e-3);
  // The full-resolution pinhole, the designation image's too.
  const double fx0 = geometry_.fx_px, fy0 = geometry_.fy_px, cu0 = geometry_.cu_px, cv0 = geometry_.cv_px;
  const double fb0 = fx0 * geometry_.baseline_m;
  // 1. The neighbourhood: the largest original template's footprint, on a
  // grid of at most refine_points pixels, each triangulated along its row.
  const int tmax = options_.template_sizes_px.front();
  const int half = std::max(6, static_cast<int>(std::lround(0.5 * (tmax - 1) * scale / sl)));
  const int step = std::max(1, static_cast<int>(std::ceil((2.0 * half + 1.0) / std::sqrt(options_.refine_points))));
  const int cx = static_cast<int>(std::lround(ToLevel(pixel.x(), level)));
  const int cy = static_cast<int>(std::lround(ToLevel(pixel.y(), level)));
  struct Point {
    Eigen::Vector3d p;  // current camera frame [m]
    double v;           // intensity here
  };
  std::vector<Point> points;
  for (int j = -half; j <= half; j += step) {
    for (int i = -half; i <= half; i += step) {
      const int x = cx + i, y = cy + j;
      if (x < 0 || y < 0 || x >= img.cols || y >= img.rows) continue;
      const std::optional<double> d =
          MatchAlongRow(img, rimg, Eigen::Vector2d(x, y), d_target / 1.6, d_target * 1.6,
                        kRefineStereoWindowPx, kRefineStereoMinNcc, nullptr);
      if (!d) continue;
      const double z = fb / *d;
      points.push_back({Eigen::Vector3d((x - cu) * z / fx, (y - cv) * z / fy, z), img.at<float>(y, x)});
    }
  }
  // The median depth of the points near the centre.
  const auto centre_depth = [&]() {
    std::vector<double> zs;
    const double near_px = 2.5 * step;
    for (const Point& pt : points) {
      const double x = cu + fx * pt.p.x() / pt.p.z(), y = cv + fy * pt.p.y() / pt.p.z();
      if (std::abs(x - cx) <= near_px && std::abs(y - cy) <= near_px) zs.push_back(pt.p.z());
    }
    if (zs.empty()) return range_m;
    std::nth_element(zs.begin(), zs.begin() + static_cast<std::ptrdiff_t>(zs.size() / 2), zs.end());
    return zs[zs.size() / 2];
  };
  // Only the target's own surface: the ground around it, seen from afar at
  // a grazing angle, is smeared over metres per pixel in the original.
  {
    const double z = centre_depth(), tol = options_.surface_depth_tolerance * z;
    points.erase(
        std::remove_if(points.begin(), points.end(), [&](const Point& pt) { return std::abs(pt.p.z() - z) > tol; }),
        points.end());
  }
  // Re-matched at full resolution near the level's disparity: the level's
  // disparity is 2^level times coarser, and a depth error moves a point
  // along this camera's ray, which the designation camera, far to the side
  // of it at close range, sees as a shift.
  if (level > 0) {
    std::vector<Point> kept;
    for (const Point& pt : points) {
      const Eigen::Vector2d xl(cu + fx * pt.p.x() / pt.p.z(), cv + fy * pt.p.y() / pt.p.z());
      const Eigen::Vector2d xf(ToFull(xl.x(), level), ToFull(xl.y(), level));
      const double df = fb0 / pt.p.z();
      const std::optional<double> d =
          MatchAlongRow(pyramid_.front(), right_pyramid_.front(), xf, df - 1.5 * sl, df + 1.5 * sl,
                        options_.stereo_window_px, options_.min_stereo_ncc, nullptr);
      if (!d) continue;
      const double z = fb0 / *d;
      kept.push_back({Eigen::Vector3d((xl.x() - cu) * z / fx, (xl.y() - cv) * z / fy, z), pt.v});
    }
    points = std::move(kept);
  }
  if (points.size() < 30) return std::nullopt;

  // 2. The pose orig_from_cur by Levenberg–Marquardt on the Huber cost of
  // the intensity differences (occlusions: the view changes by tens of
  // degrees), with a prior on the rotation. The start: the motion
  // estimate's rotation, and the translation that puts the designated point
  // where the affine result and this stereo see it (the chain of motion
  // estimates drifts by decimetres; the target's own position does not).
  Rigid3d cur_from_orig = motion_from_orig;
  {
    const double z = centre_depth();
    const Eigen::Vector3d p1((pixel.x() - cu0) * z / fx0, (pixel.y() - cv0) * z / fy0, z);
    cur_from_orig.translation = p1 - cur_from_orig.rotation * origin_point_;
  }
  Rigid3d orig_from_cur = cur_from_orig.Inverse();
  const Eigen::Quaterniond rotation_prior = orig_from_cur.rotation;
  const double reach = original_disparity_half_;  // original px from the designated pixel
  constexpr double kOcclusionPx = 0.75;           // disparity [px of the original]
  const size_t n = points.size();
  std::vector<double> v0(n), gx(n), gy(n), r(n), w(n);
  std::vector<Eigen::Vector3d> q(n);
  std::vector<char> valid(n);
  double a = 1.0, b = 0.0;
  const auto evaluate = [&](const Rigid3d& pose) {
    size_t count = 0;
    for (size_t k = 0; k < n; ++k) {
      q[k] = pose * points[k].p;
      valid[k] = 0;
      if (!(q[k].z() > 1e-3)) continue;
      const double x = cu0 + fx0 * q[k].x() / q[k].z(), y = cv0 + fy0 * q[k].y() / q[k].z();
      if (std::abs(x - origin_.x()) > reach || std::abs(y - origin_.y()) > reach) continue;
      // Hidden from the designation camera (behind what it saw there, by
      // its own stereo), or inconsistent with it: not comparable.
      const int mi = static_cast<int>(std::lround(x - origin_.x())) + original_disparity_half_;
      const int mj = static_cast<int>(std::lround(y - origin_.y())) + original_disparity_half_;
      if (mi >= 0 && mj >= 0 && mi < original_disparity_.cols && mj < original_disparity_.rows) {
        const float dm = original_disparity_.at<float>(mj, mi);
        if (!std::isnan(dm) && std::abs(fb0 / q[k].z() - dm) > kOcclusionPx) continue;
      }
      v0[k] = Sample(original_, x, y);
      gx[k] = Sample(original_gx_, x, y);
      gy[k] = Sample(original_gy_, x, y);
      if (std::isnan(v0[k]) || std::isnan(gx[k]) || std::isnan(gy[k])) continue;
      valid[k] = 1;
      ++count;
    }
    return count;
  };
  // Gain and offset (original ≈ a · current + b) matching the weighted
  // means and deviations at the current pose: in closed form, never free
  // parameters (a free gain would shrink to 0 where the match is poor).
  std::fill(w.begin(), w.end(), 1.0);
  const auto fit_gain = [&]() {
    double m0 = 0, m1 = 0, s0 = 0, s1 = 0, c = 0;
    for (size_t k = 0; k < n; ++k) {
      if (!valid[k]) continue;
      m0 += w[k] * v0[k];
      m1 += w[k] * points[k].v;
      c += w[k];
    }
    m0 /= c;
    m1 /= c;
    for (size_t k = 0; k < n; ++k) {
      if (!valid[k]) continue;
      s0 += w[k] * (v0[k] - m0) * (v0[k] - m0);
      s1 += w[k] * (points[k].v - m1) * (points[k].v - m1);
    }
    if (!(s1 > 0 && s0 > 0)) return false;
    a = std::sqrt(s0 / s1);
    b = m0 - a * m1;
    return true;
  };
  const double prior_w = 1.0 / (options_.refine_rotation_sigma_rad * options_.refine_rotation_sigma_rad);
  // The robust scale (MAD of the starting residuals, kept fixed so costs
  // compare) and the Huber cost of a pose: the weighted residuals, a point
  // leaving the original's template area costing as a 3σ outlier, plus the
  // rotation prior. Leaves the residuals and weights of that pose.
  if (evaluate(orig_from_cur) < 30 || !fit_gain()) return std::nullopt;
  double sigma = 0.0;
  {
    std::vector<double> absr;
    for (size_t k = 0; k < n; ++k) {
      if (valid[k]) absr.push_back(std::abs(a * points[k].v + b - v0[k]));
    }
    std::nth_element(absr.begin(), absr.begin() + static_cast<std::ptrdiff_t>(absr.size() / 2), absr.end());
    sigma = std::max(1.4826 * absr[absr.size() / 2], 0.5);
  }
  const double huber = 1.5 * sigma;
  const auto rho = [huber](double x) {
    return std::abs(x) <= huber ? 0.5 * x * x : huber * (std::abs(x) - 0.5 * huber);
  };
  const auto rotation_error = [&](const Rigid3d& pose) {
    const Eigen::AngleAxisd off(pose.rotation * rotation_prior.inverse());
    return Eigen::Vector3d(off.angle() * off.axis());
  };
  const auto cost = [&](const Rigid3d& pose) {
    if (evaluate(pose) < 30 || !fit_gain()) return kInf;
    double c = 0.0;
    for (size_t k = 0; k < n; ++k) {
      if (!valid[k]) {
        c += rho(3.0 * sigma);
        continue;
      }
      r[k] = a * points[k].v + b - v0[k];
      w[k] = std::abs(r[k]) <= huber ? 1.0 : huber / std::abs(r[k]);
      c += rho(r[k]);
    }
    return c + 0.5 * sigma * sigma * prior_w * rotation_error(pose).squaredNorm();
  };
  // Levenberg–Marquardt.
  double current = cost(orig_from_cur);
  if (!std::isfinite(current)) return std::nullopt;
  double lambda = 1e-4;
  bool converged = false;
  for (int it = 0; it < 30 && !converged; ++it) {
    Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (size_t k = 0; k < n; ++k) {
      if (!valid[k]) continue;
      const Eigen::Vector3d& p = q[k];
      const double iz = 1.0 / p.z();
      // d v0 / d p (through the projection), then d p / d(τ, ω) = [I | −[p]×].
      const Eigen::Vector3d dv(gx[k] * fx0 * iz, gy[k] * fy0 * iz,
                               -(gx[k] * fx0 * p.x() + gy[k] * fy0 * p.y()) * iz * iz);
      Eigen::Matrix<double, 6, 1> jac;
      jac.head<3>() = -dv;
      jac.segment<3>(3) = -p.cross(dv);  // dv · (ω × p) = ω · (p × dv)
      h += w[k] * jac * jac.transpose();
      g += w[k] * r[k] * jac;
    }
    // The rotation prior, in the residuals' units (σ² / σ_ω²).
    h.block<3, 3>(3, 3) += sigma * sigma * prior_w * Eigen::Matrix3d::Identity();
    g.segment<3>(3) += sigma * sigma * prior_w * rotation_error(orig_from_cur);
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::Matrix<double, 6, 6> hd = h;
      hd.diagonal() *= 1.0 + lambda;
      const Eigen::Matrix<double, 6, 1> dx = -hd.ldlt().solve(g);
      if (!dx.allFinite()) return std::nullopt;
      const Eigen::Vector3d omega = dx.segment<3>(3);
      const Eigen::Quaterniond dq(omega.norm() > 0 ? Eigen::AngleAxisd(omega.norm(), omega.normalized())
                                                   : Eigen::AngleAxisd::Identity());
      const Rigid3d trial(dq * orig_from_cur.rotation, dq * orig_from_cur.translation + dx.head<3>());
      const double c = cost(trial);
      // The update's largest image motion in the original [px].
      const double moved = dx.head<3>().norm() * fx0 / std::max(origin_point_.z(), 1e-3) + omega.norm() * fx0;
      if (c <= current) {
        orig_from_cur = trial;
        current = c;
        lambda = std::max(lambda / 4.0, 1e-6);
        improved = true;
        converged = moved < 1e-2;
      } else {
        lambda *= 8.0;
      }
    }
    if (!improved) converged = true;  // no step lowers the cost: a minimum
  }
  // The residuals and weights at the result, and the NCC of the aligned
  // intensities with those weights.
  current = cost(orig_from_cur);
  if (!converged || !std::isfinite(current)) return std::nullopt;
  Refined out;
  {
    std::vector<double> here;
    std::vector<float> there, weights;
    for (size_t k = 0; k < n; ++k) {
      if (!valid[k]) continue;
      here.push_back(points[k].v);
      there.push_back(static_cast<float>(v0[k]));
      weights.push_back(static_cast<float>(w[k]));
    }
    out.ncc = Ncc(here, there, weights);
  }

  // 3. Where the designated pixel lands: the pixel x1 of this image whose
  // surface point the aligned pose maps onto the designated pixel. Around
  // the estimate, a small full-resolution grid is triangulated (the finest
  // stereo serves here: a depth error moves a point along this camera's
  // ray, which the designation camera, far to the side of it at close
  // range, sees as a shift), and x0(x1), each point's projection into the
  // designation image, fitted by an affine map in x1 — regressed that way
  // round, as x1 is exact and x0 carries the stereo error — on the
  // designated point's own surface (the map jumps at a silhouette). The
  // fit's x0 = origin is the new estimate, and the grid moves there.
  constexpr int kFitHalf = 8, kFitStep = 2;  // full-resolution px
  constexpr double kFitSigma = 4.0;          // Gaussian weight [full-resolution px]
  constexpr double kFitOutlierPx = 0.3;      // Huber threshold in the original [px]
  const double d_surface = fb0 / std::max(range_m, 1e-3);
  struct Near {
    Eigen::Vector2d x1, x0;  // pixel here; its projection in the original, less origin
    double z;
  };
  Eigen::Vector2d estimate = pixel;
  bool solved = false;
  for (int round = 0; round < 8; ++round) {
    std::vector<Near> cands;
    for (int j = -kFitHalf; j <= kFitHalf; j += kFitStep) {
      for (int i = -kFitHalf; i <= kFitHalf; i += kFitStep) {
        const Eigen::Vector2d x1 = estimate + Eigen::Vector2d(i, j);
        const std::optional<double> d =
            MatchAlongRow(pyramid_.front(), right_pyramid_.front(), x1, d_surface / 1.3, d_surface * 1.3,
                          options_.stereo_window_px, options_.min_stereo_ncc, nullptr);
        if (!d) continue;
        const double z = fb0 / *d;
        const Eigen::Vector3d p0 =
            orig_from_cur * Eigen::Vector3d((x1.x() - cu0) * z / fx0, (x1.y() - cv0) * z / fy0, z);
        if (!(p0.z() > 1e-3)) continue;
        cands.push_back({x1, Eigen::Vector2d(cu0 + fx0 * p0.x() / p0.z(), cv0 + fy0 * p0.y() / p0.z()) - origin_, z});
      }
    }
    if (cands.size() < 6) return std::nullopt;
    // The surface: the median depth of the five candidates nearest the estimate.
    std::vector<std::pair<double, double>> by_distance;
    for (const Near& m : cands) by_distance.emplace_back((m.x1 - estimate).squaredNorm(), m.z);
    std::partial_sort(by_distance.begin(), by_distance.begin() + 5, by_distance.end());
    std::array<double, 5> zs{};
    for (size_t k = 0; k < zs.size(); ++k) zs[k] = by_distance[k].second;
    std::nth_element(zs.begin(), zs.begin() + 2, zs.end());
    const double z_surface = zs[2];
    const double z_tol = options_.surface_depth_tolerance * z_surface;
    // Weighted least squares of x0 = B (x1 − estimate) + e, with Huber
    // reweighting on the residuals (a bad match lands far off in x0).
    std::vector<double> huber_w(cands.size(), 1.0);
    Eigen::Matrix<double, 3, 2> sol = Eigen::Matrix<double, 3, 2>::Zero();
    for (int pass = 0; pass < 3; ++pass) {
      Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
      Eigen::Matrix<double, 3, 2> atb = Eigen::Matrix<double, 3, 2>::Zero();
      int used = 0;
      for (size_t k = 0; k < cands.size(); ++k) {
        const Near& m = cands[k];
        if (std::abs(m.z - z_surface) > z_tol) continue;
        const Eigen::Vector2d d = m.x1 - estimate;
        const double wk = huber_w[k] * std::exp(-0.5 * d.squaredNorm() / (kFitSigma * kFitSigma));
        ++used;
        const Eigen::Vector3d row(d.x(), d.y(), 1.0);
        ata += wk * row * row.transpose();
        atb += wk * row * m.x0.transpose();
      }
      if (used < 6) return std::nullopt;
      Eigen::FullPivLU<Eigen::Matrix3d> lu(ata);
      if (!lu.isInvertible()) return std::nullopt;
      sol = lu.solve(atb);
      for (size_t k = 0; k < cands.size(); ++k) {
        const Eigen::Vector2d d = cands[k].x1 - estimate;
        const double res = (cands[k].x0 - (sol.topRows<2>().transpose() * d + sol.row(2).transpose())).norm();
        huber_w[k] = res <= kFitOutlierPx ? 1.0 : kFitOutlierPx / res;
      }
    }
    const Eigen::Matrix2d dx0_dx1 = sol.topRows<2>().transpose();
    if (!(std::abs(dx0_dx1.determinant()) > 1e-12)) return std::nullopt;
    const Eigen::Vector2d move = -dx0_dx1.inverse() * sol.row(2).transpose();
    if (!move.allFinite()) return std::nullopt;
    estimate += move;
    if (move.norm() < 0.05) {
      solved = true;
      break;
    }
  }
  if (!solved) return std::nullopt;
  out.pixel = estimate;
  return out;
}

TargetState TargetTracker::Update(const cv::Mat& left, const cv::Mat& right, const Rigid3d& cur_from_prev) {
  if (!designated()) throw Error("TargetTracker", "Update", "a designated target (call Designate first)");
  if (left.empty() || right.empty() || left.type() != CV_8UC1 || right.size() != left.size()) {
    throw Error("TargetTracker", "images", "a pair of 8-bit grey images of the same size");
  }
  TargetState s;
  const Eigen::Vector3d p_pred = cur_from_prev * state_.point;
  s.point = p_pred;
  if (lost_ || !(p_pred.z() > 1e-3)) {
    lost_ = true;
    s.status = TargetStatus::kLost;
    s.predicted = s.pixel = p_pred.z() > 1e-3 ? Project(p_pred) : state_.pixel;
    s.ncc = s.affine_ncc = kNaN;
    state_ = s;
    return s;
  }
  const Eigen::Vector2d u_pred = Project(p_pred);
  s.predicted = u_pred;
  const int min_half = options_.template_sizes_px.back() / 2;
  if (!(u_pred.x() >= min_half && u_pred.y() >= min_half && u_pred.x() <= left.cols - 1 - min_half &&
        u_pred.y() <= left.rows - 1 - min_half)) {
    lost_ = true;
    s.status = TargetStatus::kLost;
    s.pixel = u_pred;
    s.ncc = s.affine_ncc = kNaN;
    state_ = s;
    return s;
  }
  BuildPyramid(left, &pyramid_);

  // 1. Predicted warp: the previous one, scaled by the range change about
  // the predicted pixel.
  const double range_ratio = state_.point.z() / p_pred.z();
  Warp w;
  w.leftCols<2>() = warp_.leftCols<2>() * range_ratio;
  w.col(2) = u_pred;
  const double scale = WarpScale(w);
  const int level = std::clamp(static_cast<int>(std::lround(std::log2(std::max(scale, 1.0)))), 0,
                               static_cast<int>(pyramid_.size()) - 1);
  const cv::Mat& img = pyramid_[static_cast<size_t>(level)];
  Warp wl = WarpToLevel(w, level);
  const Warp wl_predicted = wl;

  // Search radius: the prediction's error bound seen at this range, at
  // least the configured radius [px].
  const double bound_px = options_.verify_sigmas * geometry_.fx_px * PredictionBound(p_pred) / p_pred.z();
  const double radius_full =
      std::min(std::max<double>(options_.search_radius_px, bound_px), 0.5 * std::max(left.cols, left.rows));
  // 2. Coarse NCC search with the largest template that, warped by the
  // prediction, fits a quarter of the image.
  {
    const double sl = WarpScale(wl);
    size_t pick = 0;
    while (pick + 1 < templates_.size() && (templates_[pick].size - 1) * sl + 1 > 0.5 * std::min(img.cols, img.rows)) {
      ++pick;
    }
    const Template& t = templates_[pick];
    const Eigen::Matrix2d a = wl.leftCols<2>();
    const Eigen::Matrix2d a_inv = a.inverse();
    const int mh = std::max(3, static_cast<int>(std::lround(0.5 * (t.size - 1) * sl)));
    cv::Mat templ(2 * mh + 1, 2 * mh + 1, CV_32F);
    bool ok = true;
    for (int j = -mh; j <= mh && ok; ++j) {
      for (int i = -mh; i <= mh; ++i) {
        const Eigen::Vector2d x = a_inv * Eigen::Vector2d(i, j);
        const double v = Sample(original_, origin_.x() + x.x(), origin_.y() + x.y());
        if (std::isnan(v)) {
          ok = false;
          break;
        }
        templ.at<float>(j + mh, i + mh) = static_cast<float>(v);
      }
    }
    const int r = std::max(2, static_cast<int>(std::ceil(radius_full / std::ldexp(1.0, level))));
    const Eigen::Vector2d c = wl.col(2);
    const int x0 = std::max(0, static_cast<int>(std::floor(c.x())) - r - mh);
    const int y0 = std::max(0, static_cast<int>(std::floor(c.y())) - r - mh);
    const int x1 = std::min(img.cols, static_cast<int>(std::floor(c.x())) + r + mh + 2);
    const int y1 = std::min(img.rows, static_cast<int>(std::floor(c.y())) + r + mh + 2);
    s.ncc = kNaN;
    if (ok && x1 - x0 > templ.cols + 1 && y1 - y0 > templ.rows + 1) {
      cv::Mat result;
      cv::matchTemplate(img(cv::Rect(x0, y0, x1 - x0, y1 - y0)), templ, result, cv::TM_CCOEFF_NORMED);
      cv::Point best;
      double best_score = 0.0;
      cv::minMaxLoc(result, nullptr, &best_score, nullptr, &best);
      s.ncc = best_score;
      if (best_score >= options_.min_ncc) {
        double ox = 0, oy = 0;
        if (best.x > 0 && best.x + 1 < result.cols) {
          ox = Parabola(result.at<float>(best.y, best.x - 1), result.at<float>(best.y, best.x),
                        result.at<float>(best.y, best.x + 1));
        }
        if (best.y > 0 && best.y + 1 < result.rows) {
          oy = Parabola(result.at<float>(best.y - 1, best.x), result.at<float>(best.y, best.x),
                        result.at<float>(best.y + 1, best.x));
        }
        wl(0, 2) = x0 + best.x + ox + mh;
        wl(1, 2) = y0 + best.y + oy + mh;
      } else {
        s.fallbacks.push_back("prediction");
      }
    } else {
      s.fallbacks.push_back("prediction");
    }
  }
  const bool coarse_ok = s.fallbacks.empty();

  // 3. Affine alignment, largest template first, from the coarse peak; and,
  // where that leaves levels unconfirmed after a coarse match, again from
  // the prediction (a look-alike peak a few pixels off the target draws the
  // levels away, which the shift bound then refuses), whichever path
  // confirms more levels (then: the better final NCC).
  struct Path {
    Warp warp;
    int levels = 0;
    double ncc = kNaN;
    std::vector<std::string> failed;
  };
  const auto align = [&](const Warp& start) {
    Path p;
    p.warp = start;
    for (size_t k = 0; k < templates_.size(); ++k) {
      Warp trial = p.warp;
      double ncc = 0.0;
      const bool ok = AlignLevel(templates_[k], img, &trial, &ncc);
      const double shift = (trial.col(2) - p.warp.col(2)).norm();
      const double trial_scale = WarpScale(trial);
      if (ok && ncc >= options_.min_affine_ncc && shift <= options_.max_affine_shift_px &&
          trial_scale > 0.25 * WarpScale(p.warp) && trial_scale < 4.0 * WarpScale(p.warp)) {
        p.warp = trial;
        p.ncc = ncc;
        ++p.levels;
      } else {
        p.failed.push_back(fmt::format("affine level {}", k + 1));
      }
    }
    return p;
  };
  Path path = align(wl);
  if (coarse_ok && path.levels < static_cast<int>(templates_.size())) {
    const Path from_prediction = align(wl_predicted);
    if (from_prediction.levels > path.levels ||
        (from_prediction.levels == path.levels && from_prediction.ncc > path.ncc)) {
      path = from_prediction;
    }
  }
  wl = path.warp;
  s.affine_levels = path.levels;
  s.affine_ncc = path.ncc;
  s.fallbacks.insert(s.fallbacks.end(), path.failed.begin(), path.failed.end());
  // A coarse peak that no affine level confirms is trusted only near the
  // prediction (within search_radius_px): on rock fields the wide window
  // holds look-alikes.
  bool original_ok = s.affine_levels > 0;
  if (coarse_ok && !original_ok) {
    const double from_prediction = (Eigen::Vector2d(ToFull(wl(0, 2), level), ToFull(wl(1, 2), level)) - u_pred).norm();
    original_ok = from_prediction <= options_.search_radius_px;
    if (!original_ok) s.fallbacks.push_back("coarse match unconfirmed");
  }
  // Where the original templates put the target (or the prediction).
  Warp full = original_ok ? WarpToFull(wl, level) : w;
  // 3a. The 3D refinement, from the affine result (or the prediction, when
  // no template matched: the refinement's own checks then decide).
  motion_from_orig_ = cur_from_prev * motion_from_orig_;
  if (options_.refine_3d) {
    BuildPyramid(right, &right_pyramid_);
    const double sc = WarpScale(full);
    const int rl = std::clamp(static_cast<int>(std::floor(std::log2(std::max(sc, 1.0)))), 0,
                              static_cast<int>(std::min(pyramid_.size(), right_pyramid_.size())) - 1);
    // From the image result; failing that, from the prediction, where the
    // templates locked onto something else (the rock's top edge, close in).
    const double bound = options_.refine_max_shift_px * std::ldexp(1.0, rl);
    std::vector<Eigen::Vector2d> starts = {full.col(2)};
    if ((u_pred - full.col(2)).norm() > 0.25 * bound) starts.push_back(u_pred);
    bool refined_ok = false;
    for (const Eigen::Vector2d& start : starts) {
      const std::optional<Refined> refined = Refine3d(start, p_pred.z(), sc, rl, motion_from_orig_);
      if (refined && refined->ncc >= options_.refine_min_ncc && (refined->pixel - start).norm() <= bound) {
        full.col(2) = refined->pixel;
        original_ok = refined_ok = true;
        break;
      }
    }
    if (!refined_ok) s.fallbacks.push_back("3d refinement");
  }
  const Eigen::Vector2d original_pixel = full.col(2);
  // 3b. The recent template: the last image's patch around the last
  // tracked point, aligned at full resolution from where the original's
  // alignment moved it (the warp between the two images), kept when it
  // lands within the original's error bound (Matthews, Ishikawa & Baker,
  // "The template update problem", PAMI 2004: the original corrects the
  // drift of the updated template, the updated one the original's bias).
  // Where the originals found nothing, it is bounded by the prediction's
  // search radius instead.
  std::optional<Eigen::Vector2d> recent_pixel;
  if (options_.recent_template_px > 0 && !previous_.empty()) {
    Template recent;
    // As large as the target has grown, up to recent_template_px.
    const int size = std::clamp(2 * static_cast<int>(std::lround(4.5 * state_.scale)) + 1, 9,
                                std::max(9, options_.recent_template_px));
    if (BuildTemplate(previous_, previous_pixel_, size, &previous_mask_, size / 2, &recent)) {
      Eigen::Matrix3d cur = Eigen::Matrix3d::Identity(), prev = Eigen::Matrix3d::Identity();
      cur.topRows<2>() = full;
      prev.topRows<2>() = warp_;
      const Eigen::Matrix3d rel = cur * prev.inverse();
      Warp wr;
      wr.leftCols<2>() = rel.topLeftCorner<2, 2>();
      wr.col(2) = rel.topLeftCorner<2, 2>() * previous_pixel_ + rel.topRightCorner<2, 1>();
      const Eigen::Vector2d start = wr.col(2);
      double ncc = 0.0;
      const bool ok = AlignLevel(recent, pyramid_.front(), &wr, &ncc);
      const double bound = original_ok ? options_.recent_bound_px * std::max(1.0, WarpScale(full)) : radius_full;
      if (ok && ncc >= options_.min_affine_ncc && (wr.col(2) - original_pixel).norm() <= bound &&
          (wr.col(2) - start).norm() <= bound) {
        recent_pixel = wr.col(2);
        s.recent_ncc = ncc;
      } else {
        s.fallbacks.push_back("recent template");
      }
    }
  }
  if (!original_ok && !recent_pixel) {
    // Nothing matched: the prediction stands.
    s.status = TargetStatus::kPredicted;
    s.pixel = u_pred;
    s.point = p_pred;
    s.scale = scale;
    warp_ = w;
  } else {
    warp_ = full;
    if (!original_ok) warp_.col(2) = *recent_pixel;  // the originals follow the recent template's position
    s.status = TargetStatus::kTracked;
    s.pixel = recent_pixel.value_or(original_pixel);
    s.scale = WarpScale(warp_);
    // 4. Stereo verification around the predicted disparity.
    const double bound = PredictionBound(p_pred) * options_.verify_sigmas;
    const double fb = geometry_.fx_px * geometry_.baseline_m;
    const double z_lo = std::max(p_pred.z() - bound, options_.min_range_m);
    const double z_hi = p_pred.z() + bound;
    const std::optional<Eigen::Vector3d> p = StereoPoint(left, right, s.pixel, fb / z_hi, fb / z_lo);
    if (p && (*p - p_pred).norm() <= bound) {
      s.point = *p;
      s.stereo_ok = true;
    } else {
      // The predicted range along the tracked pixel's ray.
      const Eigen::Vector3d ray((s.pixel.x() - geometry_.cu_px) / geometry_.fx_px,
                                (s.pixel.y() - geometry_.cv_px) / geometry_.fy_px, 1.0);
      s.point = ray.normalized() * p_pred.norm();
      s.fallbacks.push_back("stereo");
    }
  }
  s.outline = Outline(warp_, options_.template_sizes_px.front());
  if (s.status == TargetStatus::kTracked && options_.recent_template_px > 0) {
    previous_ = pyramid_.front();
    previous_pixel_ = s.pixel;
    const int size = std::clamp(2 * static_cast<int>(std::lround(4.5 * s.scale)) + 1, 9,
                                std::max(9, options_.recent_template_px));
    previous_mask_ = SurfaceMask(left, right, s.pixel, size / 2,
                                 geometry_.fx_px * geometry_.baseline_m / std::max(s.point.z(), 1e-3));
  }
  state_ = s;
  return s;
}

}  // namespace traverse
