#include "traverse/tracking/visual_servo.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include <fmt/format.h>

#include "traverse/util/error.h"

namespace traverse {

void SteeringControllerOptions::Check() const {
  if (!(gain > 0.0 && gain <= 2.0)) {
    throw OptionError("SteeringControllerOptions", "gain", fmt::format("a gain in (0, 2], got {}", gain));
  }
  if (!(max_steer_rad > 0.0 && max_steer_rad <= 0.5 * std::numbers::pi)) {
    throw OptionError("SteeringControllerOptions", "max_steer_rad",
                      fmt::format("an angle in (0, pi/2] rad, got {}", max_steer_rad));
  }
}

SteeringController::SteeringController(double fx_px, double cx_px, const SteeringControllerOptions& options)
    : k2_(1.0 / fx_px), cx_(cx_px), options_(options) {
  options_.Check();
  if (!(fx_px > 0.0 && std::isfinite(fx_px))) {
    throw Error("SteeringController", "fx_px", fmt::format("a positive focal length [px], got {}", fx_px));
  }
  if (!std::isfinite(cx_px)) throw Error("SteeringController", "cx_px", "a finite principal point [px]");
}

std::optional<double> SteeringController::Steer(const std::vector<double>& u_px) const {
  if (u_px.empty()) return std::nullopt;
  double sum = 0.0;
  for (const double u : u_px) sum += u - cx_;
  const double alpha = options_.gain * k2_ * (sum / static_cast<double>(u_px.size()));
  return std::clamp(alpha, -options_.max_steer_rad, options_.max_steer_rad);
}

std::optional<double> SteeringController::Steer(const std::vector<LandmarkState>& landmarks) const {
  std::vector<double> u;
  for (const LandmarkState& s : landmarks) {
    if (s.status == LandmarkStatus::kTracked) u.push_back(s.pixel.x());
  }
  return Steer(u);
}

MonocularRange::MonocularRange(double u1_px, double u2_px, double initial_range_m, double min_separation_px)
    : c_(initial_range_m * (u2_px - u1_px)), d0_(initial_range_m), min_separation_px_(min_separation_px) {
  if (!(initial_range_m > 0.0 && std::isfinite(initial_range_m))) {
    throw Error("MonocularRange", "initial_range_m", fmt::format("a positive range [m], got {}", initial_range_m));
  }
  if (!(min_separation_px > 0.0 && std::isfinite(min_separation_px))) {
    throw Error("MonocularRange", "min_separation_px",
                fmt::format("a positive separation [px], got {}", min_separation_px));
  }
  if (!(std::abs(u2_px - u1_px) >= min_separation_px)) {
    throw Error("--landmarks", "",
                fmt::format("two landmarks at least {} px apart horizontally for the range estimate, got u = {} "
                            "and {} ({:.2f} px apart)",
                            min_separation_px, u1_px, u2_px, std::abs(u2_px - u1_px)));
  }
}

std::optional<double> MonocularRange::Range(double u1_px, double u2_px) const {
  const double spread = u2_px - u1_px;
  // The same sign as at designation and no closer than allowed then: a
  // spread that collapsed is not a range.
  if (!(spread * c_ > 0.0) || !(std::abs(spread) >= 0.5 * min_separation_px_)) return std::nullopt;
  return c_ / spread;
}

std::optional<double> MonocularRange::Range(const LandmarkState& a, const LandmarkState& b) const {
  if (a.status != LandmarkStatus::kTracked || b.status != LandmarkStatus::kTracked) return std::nullopt;
  return Range(a.pixel.x(), b.pixel.x());
}

double MonocularRange::Scale(double range_m) const {
  if (!(range_m > 0.0)) return 20.0;
  return std::clamp(d0_ / range_m, 0.1, 20.0);
}

bool StandoffReached(double range_m, double standoff_m) { return range_m <= standoff_m; }

void ApproachOptions::Check() const {
  if (!(standoff_m > 0.0 && std::isfinite(standoff_m))) {
    throw OptionError("ApproachOptions", "standoff_m", fmt::format("a positive distance [m], got {}", standoff_m));
  }
  if (!(min_step_m > 0.0 && max_step_m >= min_step_m && std::isfinite(max_step_m))) {
    throw OptionError("ApproachOptions", std::initializer_list<std::string>{"min_step_m", "max_step_m"},
                      fmt::format("0 < min_step_m <= max_step_m [m], got {} and {}", min_step_m, max_step_m));
  }
  if (!(fraction > 0.0 && fraction <= 1.0)) {
    throw OptionError("ApproachOptions", "fraction", fmt::format("a fraction in (0, 1], got {}", fraction));
  }
}

double NextStep(double range_m, const ApproachOptions& options) {
  options.Check();
  if (StandoffReached(range_m, options.standoff_m)) return 0.0;
  return std::clamp(options.fraction * (range_m - options.standoff_m), options.min_step_m, options.max_step_m);
}

}  // namespace traverse
