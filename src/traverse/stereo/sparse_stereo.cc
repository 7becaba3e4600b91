#include "traverse/stereo/sparse_stereo.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "traverse/util/error.h"

namespace traverse {
namespace {

cv::Mat ToFloat(const cv::Mat& image) {
  if (image.type() == CV_32FC1) return image;
  cv::Mat f;
  image.convertTo(f, CV_32F);
  return f;
}

// Catmull–Rom (Keys, a = -0.5) weights for a sample at fractional offset t.
inline void CubicWeights(double t, double w[4]) {
  const double t2 = t * t, t3 = t2 * t;
  w[0] = -0.5 * t3 + t2 - 0.5 * t;
  w[1] = 1.5 * t3 - 2.5 * t2 + 1.0;
  w[2] = -1.5 * t3 + 2.0 * t2 + 0.5 * t;
  w[3] = 0.5 * t3 - 0.5 * t2;
}

// A w×h window of a CV_32F image centred on (cx, cy), bicubic in double
// precision. Bilinear sampling low-passes fractional positions more than
// integer ones and biases sub-pixel disparities by a few hundredths of a
// pixel; cv::remap quantises positions to 1/32 px. Rows and columns outside
// the image are clamped.
void SampleWindowInto(const cv::Mat& image, double cx, double cy, int w, int h, cv::Mat* out) {
  const double x0 = cx - 0.5 * (w - 1), y0 = cy - 0.5 * (h - 1);
  const int ix = static_cast<int>(std::floor(x0)), iy = static_cast<int>(std::floor(y0));
  double wx[4], wy[4];
  CubicWeights(x0 - ix, wx);
  CubicWeights(y0 - iy, wy);
  auto clamp_row = [&](int r) { return std::clamp(r, 0, image.rows - 1); };
  auto clamp_col = [&](int c) { return std::clamp(c, 0, image.cols - 1); };
  // Horizontal pass over the h + 3 source rows, then vertical; the buffers
  // are reused across calls (this runs several times per stereo point).
  thread_local std::vector<double> tmp;
  tmp.resize(static_cast<size_t>(h + 3) * w);
  const bool inside = ix - 1 >= 0 && ix + w + 2 <= image.cols - 1;
  for (int r = 0; r < h + 3; ++r) {
    const float* src = image.ptr<float>(clamp_row(iy - 1 + r));
    double* dst = tmp.data() + static_cast<size_t>(r) * w;
    if (inside) {
      const float* p = src + ix - 1;
      for (int c = 0; c < w; ++c) dst[c] = wx[0] * p[c] + wx[1] * p[c + 1] + wx[2] * p[c + 2] + wx[3] * p[c + 3];
    } else {
      for (int c = 0; c < w; ++c) {
        const int base = ix - 1 + c;
        dst[c] = wx[0] * src[clamp_col(base)] + wx[1] * src[clamp_col(base + 1)] + wx[2] * src[clamp_col(base + 2)] +
                 wx[3] * src[clamp_col(base + 3)];
      }
    }
  }
  out->create(h, w, CV_32F);
  for (int r = 0; r < h; ++r) {
    float* dst = out->ptr<float>(r);
    const double* s0 = tmp.data() + static_cast<size_t>(r) * w;
    const double* s1 = s0 + w;
    const double* s2 = s1 + w;
    const double* s3 = s2 + w;
    for (int c = 0; c < w; ++c) dst[c] = static_cast<float>(wy[0] * s0[c] + wy[1] * s1[c] + wy[2] * s2[c] + wy[3] * s3[c]);
  }
}

cv::Mat SampleWindow(const cv::Mat& image, double cx, double cy, int w, int h) {
  cv::Mat out;
  SampleWindowInto(image, cx, cy, w, h, &out);
  return out;
}

// The strip's column sums and squares and the cross term Σ (t − t̄)·s of
// every candidate, as saxpy rows; compiled twice on x86-64 (baseline and
// AVX2 + FMA, chosen at run time) because it is the stereo matcher's inner
// loop. The two may differ in the last bits (fused multiply-adds), so
// scores can differ that much between machines.
__attribute__((always_inline)) inline void StripSumsBody(const cv::Mat& strip, const cv::Mat& templ, float t_mean,
                                                         float* acc, float* col_sum, float* col_sq) {
  const int w = templ.cols, n = strip.cols - w + 1;
  for (int r = 0; r < w; ++r) {
    const float* t = templ.ptr<float>(r);
    const float* srow = strip.ptr<float>(r);
    for (int c = 0; c < strip.cols; ++c) {
      col_sum[c] += srow[c];
      col_sq[c] += srow[c] * srow[c];
    }
    for (int c = 0; c < w; ++c) {
      const float tc = t[c] - t_mean;
      const float* src = srow + c;
      for (int k = 0; k < n; ++k) acc[k] += tc * src[k];
    }
  }
}

void StripSums(const cv::Mat& strip, const cv::Mat& templ, float t_mean, float* acc, float* col_sum, float* col_sq) {
  StripSumsBody(strip, templ, t_mean, acc, col_sum, col_sq);
}

#if defined(__x86_64__)
__attribute__((target("avx2,fma"))) void StripSumsAvx2(const cv::Mat& strip, const cv::Mat& templ, float t_mean,
                                                        float* acc, float* col_sum, float* col_sq) {
  StripSumsBody(strip, templ, t_mean, acc, col_sum, col_sq);
}
#endif

// ZNCC of `templ` (w × w) against every w × w window of `strip` (w rows),
// candidate k at strip columns [k, k + w): scores[k]. The window sums come
// from running column sums and the cross term is accumulated over k as
// saxpy rows (vectorised), so a candidate costs w² multiply-adds and no
// allocation; equal to cv::matchTemplate's TM_CCOEFF_NORMED up to rounding.
void ZnccAlongStrip(const cv::Mat& strip, const cv::Mat& templ, std::vector<float>* scores_out) {
  const int w = templ.cols, n = strip.cols - w + 1;
  std::vector<float>& scores = *scores_out;
  scores.assign(static_cast<size_t>(std::max(n, 0)), -2.0f);
  if (n < 1) return;
  const double area = static_cast<double>(w) * w;
  double t_sum = 0.0, t_sq = 0.0;
  for (int r = 0; r < w; ++r) {
    const float* t = templ.ptr<float>(r);
    for (int c = 0; c < w; ++c) {
      t_sum += t[c];
      t_sq += static_cast<double>(t[c]) * t[c];
    }
  }
  const double t_mean = t_sum / area;
  const double t_var = t_sq - area * t_mean * t_mean;
  if (!(t_var > 1e-12)) return;
  // Zero-mean template: Σ t0 s = Σ t0 (s − mean_s), so the window mean drops out of the cross term.
  thread_local std::vector<float> acc, col_sum, col_sq;
  acc.assign(static_cast<size_t>(n), 0.0f);
  col_sum.assign(static_cast<size_t>(strip.cols), 0.0f);
  col_sq.assign(static_cast<size_t>(strip.cols), 0.0f);
#if defined(__x86_64__)
  static const auto sums = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") ? StripSumsAvx2 : StripSums;
#else
  constexpr auto sums = StripSums;
#endif
  sums(strip, templ, static_cast<float>(t_mean), acc.data(), col_sum.data(), col_sq.data());
  double s_sum = 0.0, s_sq = 0.0;
  for (int c = 0; c < w; ++c) {
    s_sum += col_sum[static_cast<size_t>(c)];
    s_sq += col_sq[static_cast<size_t>(c)];
  }
  for (int k = 0; k < n; ++k) {
    if (k > 0) {
      s_sum += col_sum[static_cast<size_t>(k + w - 1)] - col_sum[static_cast<size_t>(k - 1)];
      s_sq += col_sq[static_cast<size_t>(k + w - 1)] - col_sq[static_cast<size_t>(k - 1)];
    }
    const double s_var = s_sq - s_sum * s_sum / area;
    scores[static_cast<size_t>(k)] =
        s_var > 1e-9 * area ? static_cast<float>(acc[static_cast<size_t>(k)] / std::sqrt(t_var * s_var)) : -2.0f;
  }
}

// ZNCC of `templ` along a horizontal strip of `image` centred on row y:
// candidate k sits at x = x_first + k. Empty if the strip leaves the image.
cv::Mat CorrelateAlongRow(const cv::Mat& image, const cv::Mat& templ, double x_first, double x_last, double y) {
  const int r = templ.cols / 2;
  const int n = static_cast<int>(std::floor(x_last - x_first + 1e-9)) + 1;
  if (n < 1) return {};
  const double strip_left = x_first - r, strip_right = x_first + (n - 1) + r;
  if (strip_left < 0 || strip_right > image.cols - 1 || y - r < 0 || y + r > image.rows - 1) return {};
  // The coarse search samples bilinearly (fast); RefineSubpixel removes its bias.
  cv::Mat strip;
  cv::getRectSubPix(image, cv::Size(n + 2 * r, 2 * r + 1),
                    cv::Point2f(static_cast<float>(0.5 * (strip_left + strip_right)), static_cast<float>(y)), strip,
                    CV_32F);
  thread_local std::vector<float> scores;
  ZnccAlongStrip(strip, templ, &scores);
  cv::Mat out(1, n, CV_32F);
  std::copy(scores.begin(), scores.end(), out.ptr<float>(0));
  return out;  // 1 × n
}

struct Peak {
  int index = -1;
  double score = -2.0;
  double second = -2.0;  // best score outside index ± 1
  double offset = 0.0;   // sub-pixel parabola offset in [-0.5, 0.5]
};

Peak FindPeak(const cv::Mat& scores) {
  Peak p;
  const float* s = scores.ptr<float>(0);
  const int n = scores.cols;
  for (int k = 0; k < n; ++k) {
    if (std::isfinite(s[k]) && s[k] > p.score) {
      p.score = s[k];
      p.index = k;
    }
  }
  if (p.index < 0) return p;
  for (int k = 0; k < n; ++k) {
    if (std::abs(k - p.index) > 1 && std::isfinite(s[k])) p.second = std::max(p.second, static_cast<double>(s[k]));
  }
  if (p.index > 0 && p.index < n - 1) {
    const double a = s[p.index - 1], b = s[p.index], c = s[p.index + 1];
    const double denom = a - 2 * b + c;
    if (denom < 0) p.offset = std::clamp(0.5 * (a - c) / denom, -0.5, 0.5);
  }
  return p;
}

// The rows y − (h − 1)/2 … y + (h − 1)/2 of a CV_32F image interpolated
// (bicubic, vertically only) at the sub-pixel row y, over columns
// [first_col, first_col + cols): the vertical half of every window sampled
// on those rows, computed once. Rows and columns outside are clamped.
struct RowBand {
  cv::Mat band;       // h × cols, CV_32F
  int first_col = 0;
};
void InterpolateRowBand(const cv::Mat& image, double y, int h, int first_col, int cols, RowBand* out) {
  out->band.create(h, cols, CV_32F);
  out->first_col = first_col;
  const double y0 = y - 0.5 * (h - 1);
  const int iy = static_cast<int>(std::floor(y0));
  double wy[4];
  CubicWeights(y0 - iy, wy);
  for (int j = 0; j < h; ++j) {
    const float* rows[4];
    for (int k = 0; k < 4; ++k) rows[k] = image.ptr<float>(std::clamp(iy + j - 1 + k, 0, image.rows - 1));
    float* dst = out->band.ptr<float>(j);
    for (int c = 0; c < cols; ++c) {
      const int x = std::clamp(first_col + c, 0, image.cols - 1);
      dst[c] = static_cast<float>(wy[0] * rows[0][x] + wy[1] * rows[1][x] + wy[2] * rows[2][x] + wy[3] * rows[3][x]);
    }
  }
}

// A w × h window centred on column cx of a row band, whose row j is shifted
// along x by slope · (j − (h − 1) / 2): the right-image window of a surface
// whose disparity changes by −slope per row (a slanted surface such as the
// ground ahead). False if a row's taps leave the band.
bool SampleShearedWindowInto(const RowBand& band, double cx, double slope, int w, cv::Mat* out) {
  const int h = band.band.rows;
  out->create(h, w, CV_32F);
  const double half_w = 0.5 * (w - 1), half_h = 0.5 * (h - 1);
  for (int j = 0; j < h; ++j) {
    const double x0 = cx - half_w + slope * (j - half_h) - band.first_col;
    const int ix = static_cast<int>(std::floor(x0));
    if (ix - 1 < 0 || ix + w + 2 > band.band.cols) return false;
    double wx[4];
    CubicWeights(x0 - ix, wx);
    const float* p = band.band.ptr<float>(j) + ix - 1;
    float* dst = out->ptr<float>(j);
    for (int c = 0; c < w; ++c) {
      dst[c] = static_cast<float>(wx[0] * p[c] + wx[1] * p[c + 1] + wx[2] * p[c + 2] + wx[3] * p[c + 3]);
    }
  }
  return true;
}

// Refines the right x of a match by Gauss–Newton on the sum of squared
// differences of the zero-mean, unit-variance windows (1-D Lucas–Kanade):
// removes the bias of the parabola fit towards integer disparities. With
// `estimate_slope`, the right window is also sheared (the disparity changes
// linearly down the window, SampleShearedWindowInto) and the shear is a
// second unknown: on slanted ground a square window's rows disagree by up to
// a pixel, which costs the square-window estimate tenths of a pixel. The
// estimated shear is returned in `slope_out` (0 without estimate_slope).
double RefineSubpixel(const cv::Mat& right, const cv::Mat& templ, double x, double y, bool estimate_slope,
                      double* slope_out) {
  const int r = templ.cols / 2;
  cv::Scalar t_mean, t_std;
  cv::meanStdDev(templ, t_mean, t_std);
  const cv::Mat t = (templ - t_mean[0]) / std::max(t_std[0], 1e-6);
  constexpr double kMaxSlope = 0.6;  // px of disparity per row, beyond any surface seen at a grazing angle
  constexpr int kIterations = 5;
  double slope = 0.0;
  *slope_out = 0.0;
  thread_local RowBand band;
  if (estimate_slope) {
    // Columns the sheared windows can reach in kIterations steps of ≤ 0.5 px.
    const int reach = static_cast<int>(std::ceil(r + 1 + kMaxSlope * r + 0.5 * kIterations)) + 2;
    const int first = static_cast<int>(std::floor(x)) - reach;
    InterpolateRowBand(right, y, 2 * r + 1, first, 2 * reach + 2, &band);
  }
  for (int iteration = 0; iteration < kIterations; ++iteration) {
    if (x - r - 1 < 0 || x + r + 1 > right.cols - 1) return x;
    // One extra column each side for central differences.
    thread_local cv::Mat wide;
    if (estimate_slope) {
      if (!SampleShearedWindowInto(band, x, slope, 2 * r + 3, &wide)) return x;
    } else {
      SampleWindowInto(right, x, y, 2 * r + 3, 2 * r + 1, &wide);
    }
    const cv::Mat w = wide(cv::Rect(1, 0, 2 * r + 1, 2 * r + 1));
    cv::Scalar w_mean, w_std;
    cv::meanStdDev(w, w_mean, w_std);
    const double scale = 1.0 / std::max(w_std[0], 1e-6);
    double gg = 0.0, ggd = 0.0, gdd = 0.0, ge = 0.0, gde = 0.0;
    for (int row = 0; row < w.rows; ++row) {
      const float* pw = wide.ptr<float>(row);
      const float* pt = t.ptr<float>(row);
      const double dr = row - r;
      for (int col = 0; col < w.cols; ++col) {
        const double g = 0.5 * (pw[col + 2] - pw[col]) * scale;
        const double e = pt[col] - (pw[col + 1] - w_mean[0]) * scale;
        gg += g * g;
        ge += g * e;
        ggd += g * g * dr;
        gdd += g * g * dr * dr;
        gde += g * e * dr;
      }
    }
    if (gg <= 0) return x;
    double step_x = ge / gg, step_s = 0.0;
    if (estimate_slope) {
      const double det = gg * gdd - ggd * ggd;
      if (det > 1e-6 * gg * gdd) {
        step_x = (gdd * ge - ggd * gde) / det;
        step_s = (gg * gde - ggd * ge) / det;
      }
    }
    step_x = std::clamp(step_x, -0.5, 0.5);
    x += step_x;
    slope = std::clamp(slope + std::clamp(step_s, -0.2, 0.2), -kMaxSlope, kMaxSlope);
    *slope_out = slope;
    if (std::abs(step_x) < 1e-4 && std::abs(step_s) < 1e-4) break;
  }
  return x;
}

}  // namespace

void SparseStereoOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "SparseStereoOptions");
  b.Add("stereo-window-radius", &window_radius, "window_radius", "half size of the stereo correlation window [px]");
  b.Add("stereo-min-disparity", &min_disparity, "min_disparity", "smallest disparity searched [px]");
  b.Add("stereo-max-disparity", &max_disparity, "max_disparity", "largest disparity searched [px]");
  b.Add("stereo-vertical-search", &vertical_search, "vertical_search",
        "rows searched above and below the epipolar line");
  b.Add("stereo-min-correlation", &min_correlation, "min_correlation",
        "minimum normalised cross-correlation of a stereo match");
  b.Add("stereo-max-lr-difference", &max_left_right_difference, "max_left_right_difference",
        "left-right consistency tolerance [px]");
  b.Add("stereo-slope", &estimate_slope, "estimate_slope",
        "estimate the disparity's change down the correlation window in the sub-pixel refinement (slanted ground)");
}

void SparseStereoOptions::Check() const {
  constexpr const char* kOwner = "SparseStereoOptions";
  if (window_radius < 2 || window_radius > 15) {
    throw OptionError(kOwner, "window_radius", fmt::format("2..15 px, got {}", window_radius));
  }
  if (!(min_disparity >= 0 && min_disparity < max_disparity)) {
    throw OptionError(kOwner, {"min_disparity", "max_disparity"},
                      fmt::format("0 <= min < max px, got {} and {}", min_disparity, max_disparity));
  }
  if (!(max_disparity <= 1000)) {
    throw OptionError(kOwner, "max_disparity", fmt::format("at most 1000 px, got {}", max_disparity));
  }
  if (vertical_search < 0 || vertical_search > 3) {
    throw OptionError(kOwner, "vertical_search", fmt::format("0..3 rows, got {}", vertical_search));
  }
  if (!(min_correlation >= -1 && min_correlation <= 1)) {
    throw OptionError(kOwner, "min_correlation", fmt::format("a value in [-1, 1], got {}", min_correlation));
  }
  if (!(min_peak_margin >= 0 && min_peak_margin <= 1)) {
    throw OptionError(kOwner, "min_peak_margin", fmt::format("a value in [0, 1], got {}", min_peak_margin));
  }
  if (!(max_left_right_difference > 0)) {
    throw OptionError(kOwner, "max_left_right_difference",
                      fmt::format("a positive tolerance in px, got {}", max_left_right_difference));
  }
  if (!(min_window_stddev >= 0)) {
    throw OptionError(kOwner, "min_window_stddev", fmt::format("a non-negative value, got {}", min_window_stddev));
  }
}

std::vector<StereoCorrespondence> MatchSparseStereo(const cv::Mat& left_in, const cv::Mat& right_in,
                                                    const std::vector<Eigen::Vector2d>& left_points,
                                                    const SparseStereoOptions& options) {
  options.Check();
  if (left_in.size() != right_in.size() || left_in.channels() != 1 || right_in.channels() != 1) {
    throw Error("stereo pair", "images", "two single-channel images of the same size");
  }
  const cv::Mat left = ToFloat(left_in), right = ToFloat(right_in);
  const int r = options.window_radius;
  const cv::Size window(2 * r + 1, 2 * r + 1);
  const int d_min = static_cast<int>(std::ceil(options.min_disparity));
  const int d_max = static_cast<int>(std::floor(options.max_disparity));

  std::vector<StereoCorrespondence> out(left_points.size());
  for (size_t i = 0; i < left_points.size(); ++i) {
    StereoCorrespondence& c = out[i];
    const double u = left_points[i].x(), v = left_points[i].y();
    c.left = left_points[i];
    if (u - r < 0 || u + r > left.cols - 1 || v - r - options.vertical_search < 0 ||
        v + r + options.vertical_search > left.rows - 1) {
      c.reject_reason = "border";
      continue;
    }
    const cv::Mat templ = SampleWindow(left, u, v, window.width, window.height);
    cv::Scalar mean, stddev;
    cv::meanStdDev(templ, mean, stddev);
    if (stddev[0] < options.min_window_stddev) {
      c.reject_reason = "texture";
      continue;
    }
    // Right candidates at x = u - d for integer d in [d_lo, d_hi], inside the image.
    const int d_hi = std::min(d_max, static_cast<int>(std::floor(u - r)));
    const int d_lo = std::max(d_min, static_cast<int>(std::ceil(u + r - (right.cols - 1))));
    if (d_hi - d_lo < 2) {
      c.reject_reason = "border";
      continue;
    }
    Peak best;
    int best_dy = 0;
    for (int dy = -options.vertical_search; dy <= options.vertical_search; ++dy) {
      const cv::Mat scores = CorrelateAlongRow(right, templ, u - d_hi, u - d_lo, v + dy);
      if (scores.empty()) continue;
      const Peak p = FindPeak(scores);
      if (p.score > best.score) {
        best = p;
        best_dy = dy;
      }
    }
    if (best.index < 0) {
      c.reject_reason = "border";
      continue;
    }
    c.correlation = best.score;
    if (best.score < options.min_correlation) {
      c.reject_reason = "correlation";
      continue;
    }
    if (best.score - best.second < options.min_peak_margin) {
      c.reject_reason = "ambiguous";
      continue;
    }
    double slope = 0.0;
    const double x_right = RefineSubpixel(right, templ, u - d_hi + best.index + best.offset, v + best_dy,
                                          options.estimate_slope, &slope);
    c.disparity_row_gradient = -slope;
    c.right = Eigen::Vector2d(x_right, v + best_dy);
    c.disparity = u - x_right;
    if (c.disparity < options.min_disparity || c.disparity > options.max_disparity) {
      c.reject_reason = "border";
      continue;
    }
    if (std::isfinite(options.max_left_right_difference)) {
      // Back from the right point into the left image, around u.
      const cv::Mat back_templ = SampleWindow(right, x_right, c.right.y(), window.width, window.height);
      const double reach = std::ceil(options.max_left_right_difference) + 2.0;
      const double x0 = std::max<double>(r, u - reach), x1 = std::min<double>(left.cols - 1 - r, u + reach);
      // Candidates on the same sub-pixel grid as u.
      const double first = u - std::floor(u - x0);
      const cv::Mat back = CorrelateAlongRow(left, back_templ, first, x1, v);
      const Peak pb = back.empty() ? Peak{} : FindPeak(back);
      if (pb.index < 0 || std::abs(first + pb.index + pb.offset - u) > options.max_left_right_difference) {
        c.reject_reason = "left-right";
        continue;
      }
    }
    c.valid = true;
  }
  return out;
}

}  // namespace traverse
