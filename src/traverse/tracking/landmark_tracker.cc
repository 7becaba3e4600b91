#include "traverse/tracking/landmark_tracker.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <cmath>
#include <future>
#include <limits>
#include <string>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "traverse/tracking/designation.h"
#include "traverse/util/error.h"
#include "traverse/util/thread_pool.h"

namespace traverse {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void Require(bool ok, const char* field, const std::string& expectation) {
  if (!ok) throw OptionError("LandmarkTrackerOptions", field, expectation);
}

// The blur of a rendered or camera image [px]: a ~0.5 px optical PSF with
// the pixel's own box (σ² = 1/12). Reducing an image by `scale` must add
// σ·sqrt(scale² − 1) before resampling so the reduced image is as sharp as
// the designation image was (no more, or the NCC peak flattens; no less, or
// it aliases).
constexpr double kImageBlurPx = 0.58;

double PrefilterSigma(double scale) { return scale > 1.0 ? kImageBlurPx * std::sqrt(scale * scale - 1.0) : 0.0; }

// Pixels the prefilter reads beyond a region (cv::GaussianBlur's kernel
// radius for sigma, rounded up, plus one for bilinear interpolation).
int PrefilterMargin(double sigma) { return sigma > 0.0 ? static_cast<int>(std::ceil(3.0 * sigma)) + 2 : 2; }

// Sub-pixel offset of a peak from three samples (f(-1), f(0), f(1)), in [-0.5, 0.5].
double ParabolaPeak(double fm, double f0, double fp) {
  const double denom = fm - 2.0 * f0 + fp;
  if (!(denom < 0.0)) return 0.0;  // not a maximum (flat or a ridge): keep the integer peak
  return std::clamp(0.5 * (fm - fp) / denom, -0.5, 0.5);
}

// The integer pixels the prefilter and the bilinear resampling of `region`
// read, clipped to the image.
cv::Rect ReadRegion(const cv::Rect2d& region, int margin, const cv::Size& image) {
  const int x0 = static_cast<int>(std::floor(region.x)) - margin;
  const int y0 = static_cast<int>(std::floor(region.y)) - margin;
  const int x1 = static_cast<int>(std::ceil(region.x + region.width)) + margin;
  const int y1 = static_cast<int>(std::ceil(region.y + region.height)) + margin;
  return cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1) & cv::Rect(0, 0, image.width, image.height);
}

}  // namespace

void LandmarkTrackerOptions::Check() const {
  Require(template_px >= 7 && template_px <= 127 && template_px % 2 == 1, "template_px",
          fmt::format("an odd size in [7, 127] px, got {}", template_px));
  Require(search_radius_px >= 1 && search_radius_px <= 256, "search_radius_px",
          fmt::format("a radius in [1, 256] px, got {}", search_radius_px));
  Require(min_ncc > -1 && min_ncc < 1, "min_ncc", fmt::format("a score in (-1, 1), got {}", min_ncc));
  Require(min_texture_dn > 0 && std::isfinite(min_texture_dn), "min_texture_dn",
          fmt::format("a positive standard deviation [DN], got {}", min_texture_dn));
}

const char* LandmarkStatusName(LandmarkStatus status) {
  switch (status) {
    case LandmarkStatus::kTracked:
      return "tracked";
    case LandmarkStatus::kLost:
      return "lost";
  }
  return "?";
}

LandmarkTracker::LandmarkTracker(const LandmarkTrackerOptions& options) : options_(options) {
  options_.Check();
  const int threads = ResolveThreadCount(options_.num_threads);
  // The calling thread works too: threads − 1 helpers.
  if (threads > 1) pool_ = std::make_unique<ThreadPool>(threads - 1);
}

LandmarkTracker::~LandmarkTracker() = default;
LandmarkTracker::LandmarkTracker(LandmarkTracker&&) noexcept = default;
LandmarkTracker& LandmarkTracker::operator=(LandmarkTracker&&) noexcept = default;

const std::vector<LandmarkState>& LandmarkTracker::Designate(const cv::Mat& image,
                                                             const std::vector<Eigen::Vector2d>& pixels) {
  if (image.empty() || image.type() != CV_8UC1) throw Error("LandmarkTracker", "image", "an 8-bit grey image");
  if (pixels.empty()) throw Error("--landmarks", "", "at least one landmark pixel");
  const int size = options_.template_px;
  std::vector<cv::Mat> templates;
  std::vector<LandmarkState> states;
  for (size_t k = 0; k < pixels.size(); ++k) {
    const Eigen::Vector2d& p = pixels[k];
    const std::string field = fmt::format("landmark {}", k + 1);
    const cv::Mat patch = DesignatedPatch(image, p, size, options_.min_texture_dn,
                                          {"--landmarks", field, fmt::format("the {} px template", size)});
    templates.push_back(patch);
    LandmarkState s;
    s.pixel = s.designated = p;
    states.push_back(s);
  }
  templates_ = std::move(templates);
  states_ = std::move(states);
  image_size_ = image.size();
  updates_ = 0;
  return states_;
}

cv::Rect2d LandmarkTracker::SourceRegion(const Eigen::Vector2d& p, double scale) const {
  // The search window and, around any peak in it, the refinement's
  // one-pixel ring and the bilinear interpolation's neighbour.
  const double reach = scale * (options_.template_px / 2 + options_.search_radius_px + 2);
  return {p.x() - reach, p.y() - reach, 2.0 * reach, 2.0 * reach};
}

std::vector<Eigen::Vector2d> LandmarkTracker::Shifted(const Eigen::Vector2d& shift_px) const {
  std::vector<Eigen::Vector2d> out;
  for (const LandmarkState& s : states_) out.push_back(s.pixel + shift_px);
  return out;
}

std::vector<cv::Rect> LandmarkTracker::SearchWindows(double scale, const Eigen::Vector2d& shift_px) const {
  return SearchWindowsAt(scale, Shifted(shift_px));
}

std::vector<cv::Rect> LandmarkTracker::SearchWindowsAt(double scale,
                                                       const std::vector<Eigen::Vector2d>& predicted) const {
  if (predicted.size() != states_.size()) {
    throw Error("LandmarkTracker", "predicted",
                fmt::format("one predicted pixel per landmark ({}), got {}", states_.size(), predicted.size()));
  }
  std::vector<cv::Rect> out;
  const int margin = PrefilterMargin(PrefilterSigma(scale));
  for (size_t k = 0; k < states_.size(); ++k) {
    if (states_[k].status == LandmarkStatus::kLost) {
      out.emplace_back();
      continue;
    }
    out.push_back(ReadRegion(SourceRegion(predicted[k], scale), margin, image_size_));
  }
  return out;
}

int LandmarkTracker::num_tracked() const {
  return static_cast<int>(std::count_if(states_.begin(), states_.end(),
                                        [](const LandmarkState& s) { return s.status == LandmarkStatus::kTracked; }));
}

void LandmarkTracker::UpdateOne(size_t k, const cv::Mat& image, double scale, const Eigen::Vector2d& predicted) {
  LandmarkState& s = states_[k];
  if (s.status == LandmarkStatus::kLost) return;
  const auto lose = [&](double ncc) {
    s.status = LandmarkStatus::kLost;
    s.ncc = ncc;
    s.lost_at_update = updates_;
  };
  const int half = options_.template_px / 2;
  const int radius = options_.search_radius_px;
  // The template's footprint must lie inside the image, where it is
  // expected now and where it is found.
  const auto inside = [&](const Eigen::Vector2d& q) {
    const double reach = scale * (half + 0.5);
    return q.allFinite() && q.x() - reach >= -0.5 && q.y() - reach >= -0.5 && q.x() + reach <= image.cols - 0.5 &&
           q.y() + reach <= image.rows - 0.5;
  };
  const Eigen::Vector2d& p = predicted;
  if (!inside(p)) return lose(kNaN);

  // The prefiltered source region, as float.
  const double sigma = PrefilterSigma(scale);
  const cv::Rect roi = ReadRegion(SourceRegion(p, scale), PrefilterMargin(sigma), image.size());
  cv::Mat source;
  image(roi).convertTo(source, CV_32F);
  if (sigma > 0.0) cv::GaussianBlur(source, source, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);

  // NCC of the template over a reduced window of radius r around
  // `centre`: window pixel (i, j) samples centre + scale·((i, j) − c), so
  // score(x, y) is the template centred at centre + scale·((x, y) − r).
  const auto correlate = [&](const Eigen::Vector2d& centre, int r, cv::Mat* score) {
    const int side = 2 * (half + r) + 1;
    const double c = half + r;
    const cv::Matx23d dst_to_src(scale, 0.0, centre.x() - roi.x - scale * c, 0.0, scale,
                                 centre.y() - roi.y - scale * c);
    cv::Mat window;
    cv::warpAffine(source, window, dst_to_src, cv::Size(side, side), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                   cv::BORDER_REPLICATE);
    cv::matchTemplate(window, templates_[k], *score, cv::TM_CCOEFF_NORMED);
  };
  cv::Mat score;
  correlate(p, radius, &score);
  double best = 0.0;
  cv::Point at;
  cv::minMaxLoc(score, nullptr, &best, nullptr, &at);
  if (!(best >= options_.min_ncc)) return lose(std::isfinite(best) ? best : kNaN);
  Eigen::Vector2d found = p + scale * Eigen::Vector2d(at.x - radius, at.y - radius);
  // Sub-pixel: a parabola through the peak and its neighbours along each
  // axis, then again on a window resampled around that estimate. A
  // parabola fitted to a correlation peak sampled at whole pixels is biased
  // toward the nearest pixel by up to ~0.2 px (peak locking), but not when
  // the peak sits on a sample: re-centring removes most of the bias.
  for (int pass = 0; pass < 3; ++pass) {
    cv::Mat local;
    correlate(found, 1, &local);
    double peak = 0.0;
    cv::Point q;
    cv::minMaxLoc(local, nullptr, &peak, nullptr, &q);
    if (q != cv::Point(1, 1)) {  // the peak is a whole pixel away: move there first
      found += scale * Eigen::Vector2d(q.x - 1, q.y - 1);
      continue;
    }
    const auto f = [&](int x, int y) { return static_cast<double>(local.at<float>(y, x)); };
    const Eigen::Vector2d delta(ParabolaPeak(f(0, 1), peak, f(2, 1)), ParabolaPeak(f(1, 0), peak, f(1, 2)));
    found += scale * delta;
    best = peak;
    if (delta.norm() < 0.02) break;
  }
  if (!inside(found)) return lose(best);
  s.pixel = found;
  s.ncc = best;
}

const std::vector<LandmarkState>& LandmarkTracker::Update(const cv::Mat& image, double scale,
                                                          const Eigen::Vector2d& shift_px) {
  if (!shift_px.allFinite()) throw Error("LandmarkTracker", "shift_px", "a finite image shift");
  return UpdateAt(image, scale, Shifted(shift_px));
}

const std::vector<LandmarkState>& LandmarkTracker::UpdateAt(const cv::Mat& image, double scale,
                                                            const std::vector<Eigen::Vector2d>& predicted) {
  if (states_.empty()) throw Error("LandmarkTracker", "Update", "designated landmarks (call Designate first)");
  if (image.empty() || image.type() != CV_8UC1 || image.size() != image_size_) {
    throw Error("LandmarkTracker", "image",
                fmt::format("an 8-bit grey image of the designation image's size {}x{}", image_size_.width,
                            image_size_.height));
  }
  if (!(scale >= 0.1 && scale <= 20.0)) {
    throw Error("LandmarkTracker", "scale", fmt::format("an expected landmark scale in [0.1, 20], got {}", scale));
  }
  if (predicted.size() != states_.size()) {
    throw Error("LandmarkTracker", "predicted",
                fmt::format("one predicted pixel per landmark ({}), got {}", states_.size(), predicted.size()));
  }
  for (size_t k = 0; k < states_.size(); ++k) {
    if (states_[k].status == LandmarkStatus::kTracked && !predicted[k].allFinite()) {
      throw Error("LandmarkTracker", "predicted", fmt::format("a finite predicted pixel for landmark {}", k + 1));
    }
  }
  ++updates_;
  if (!pool_ || states_.size() == 1) {
    for (size_t k = 0; k < states_.size(); ++k) UpdateOne(k, image, scale, predicted[k]);
  } else {
    // One task per landmark, taken in turn by the calling thread and the
    // helpers; each writes only its own landmark's state, so which thread
    // runs it does not matter. A helper that is slow to wake (a busy
    // machine) leaves its share to the others instead of holding them up.
    std::atomic<size_t> next{0};
    const auto work = [&] {
      for (size_t k = next++; k < states_.size(); k = next++) UpdateOne(k, image, scale, predicted[k]);
    };
    const size_t helpers = std::min(static_cast<size_t>(pool_->num_threads()), states_.size() - 1);
    std::vector<std::future<void>> tasks;
    tasks.reserve(helpers);
    for (size_t t = 0; t < helpers; ++t) tasks.push_back(pool_->Submit(work));
    std::exception_ptr failure;
    try {
      work();
    } catch (...) {
      failure = std::current_exception();
    }
    for (std::future<void>& t : tasks) t.wait();  // the helpers use this frame's locals
    if (failure) std::rethrow_exception(failure);
    for (std::future<void>& t : tasks) t.get();  // rethrows a helper's failure
  }
  return states_;
}

}  // namespace traverse
