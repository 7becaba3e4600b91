#include "traverse/sim/noise.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>

#include "traverse/util/error.h"

namespace traverse::sim {
namespace {

// 32 unit gradient directions, evenly spaced and offset by half a step so no
// gradient lies on a lattice axis.
struct GradientTable {
  std::array<double, 32> x, y;
  GradientTable() {
    for (int k = 0; k < 32; ++k) {
      const double a = (k + 0.5) * (2.0 * std::numbers::pi / 32.0);
      x[static_cast<size_t>(k)] = std::cos(a);
      y[static_cast<size_t>(k)] = std::sin(a);
    }
  }
};
const GradientTable& Gradients() {
  static const GradientTable table;
  return table;
}

constexpr uint64_t kLatticeX = 0x9e3779b97f4a7c15ULL;
constexpr uint64_t kLatticeY = 0xd1b54a32d192ed03ULL;

inline double Fade(double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }
inline double FadeDerivative(double t) { return 30.0 * t * t * (t * (t - 2.0) + 1.0); }

// Noise value and, when `gradient` is non-null, its gradient; shared by both
// public entry points so they agree bit for bit.
inline double Gradient2(double x, double y, uint64_t seed, Eigen::Vector2d* gradient) {
  const GradientTable& g = Gradients();
  const double fx = std::floor(x);
  const double fy = std::floor(y);
  const double u = x - fx;
  const double v = y - fy;
  const int64_t ix = static_cast<int64_t>(fx);
  const int64_t iy = static_cast<int64_t>(fy);
  // One splitmix64 round per corner of seed + ix·K1 + iy·K2 (odd Weyl
  // constants); the top 5 bits pick the gradient.
  const uint64_t base = seed + static_cast<uint64_t>(ix) * kLatticeX + static_cast<uint64_t>(iy) * kLatticeY;
  const size_t h00 = static_cast<size_t>(Mix64(base) >> 59);
  const size_t h10 = static_cast<size_t>(Mix64(base + kLatticeX) >> 59);
  const size_t h01 = static_cast<size_t>(Mix64(base + kLatticeY) >> 59);
  const size_t h11 = static_cast<size_t>(Mix64(base + kLatticeX + kLatticeY) >> 59);
  const double n00 = g.x[h00] * u + g.y[h00] * v;
  const double n10 = g.x[h10] * (u - 1.0) + g.y[h10] * v;
  const double n01 = g.x[h01] * u + g.y[h01] * (v - 1.0);
  const double n11 = g.x[h11] * (u - 1.0) + g.y[h11] * (v - 1.0);
  const double su = Fade(u);
  const double sv = Fade(v);
  // n = a + b su + c sv + d su sv
  const double b = n10 - n00;
  const double c = n01 - n00;
  const double d = n11 - n01 - n10 + n00;
  if (gradient != nullptr) {
    const double dsu = FadeDerivative(u);
    const double dsv = FadeDerivative(v);
    const double bx = g.x[h10] - g.x[h00], by = g.y[h10] - g.y[h00];
    const double cx = g.x[h01] - g.x[h00], cy = g.y[h01] - g.y[h00];
    const double dx = g.x[h11] - g.x[h01] - g.x[h10] + g.x[h00];
    const double dy = g.y[h11] - g.y[h01] - g.y[h10] + g.y[h00];
    gradient->x() = g.x[h00] + bx * su + b * dsu + cx * sv + (dx * su + d * dsu) * sv;
    gradient->y() = g.y[h00] + by * su + cy * sv + c * dsv + dy * su * sv + d * su * dsv;
  }
  return n00 + b * su + c * sv + d * su * sv;
}

// 0 for r <= 1, 1 for r >= 2, C¹ in between: the weight of an octave whose
// wavelength is r footprints.
inline double OctaveWeight(double r) {
  if (r >= 2.0) return 1.0;
  if (r <= 1.0) return 0.0;
  const double t = r - 1.0;
  return t * t * (3.0 - 2.0 * t);
}

}  // namespace

double GradientNoise(double x, double y, uint64_t seed) { return Gradient2(x, y, seed, nullptr); }

NoiseSample GradientNoiseWithGradient(double x, double y, uint64_t seed) {
  NoiseSample s;
  s.value = Gradient2(x, y, seed, &s.gradient);
  return s;
}

void FbmOptions::Check() const {
  if (!(std::isfinite(wavelength_m) && wavelength_m > 0.0)) {
    throw Error("FbmOptions", "wavelength_m", fmt::format("a positive wavelength in metres, got {}", wavelength_m));
  }
  if (octaves < 1 || octaves > 24) throw Error("FbmOptions", "octaves", fmt::format("1 to 24 octaves, got {}", octaves));
  if (!(lacunarity > 1.0 && lacunarity <= 8.0)) {
    throw Error("FbmOptions", "lacunarity", fmt::format("a frequency ratio in (1, 8], got {}", lacunarity));
  }
  if (!(gain > 0.0 && gain <= 1.0)) throw Error("FbmOptions", "gain", fmt::format("an amplitude ratio in (0, 1], got {}", gain));
  if (!(std::isfinite(amplitude) && amplitude >= 0.0)) {
    throw Error("FbmOptions", "amplitude", fmt::format("a non-negative finite amplitude, got {}", amplitude));
  }
}

Fbm::Fbm(const FbmOptions& options, uint64_t seed) : options_(options) {
  options.Check();
  num_octaves_ = options.octaves;
  double frequency = 1.0 / options.wavelength_m;
  double amplitude = options.amplitude;
  for (int k = 0; k < num_octaves_; ++k) {
    Octave& o = octaves_[k];
    const uint64_t h = HashCoords(seed, k, 0x5eed);
    const double angle = 2.0 * std::numbers::pi * UnitFromHash(h, 0);
    o.frequency = frequency;
    o.amplitude = amplitude;
    o.cos_a = std::cos(angle);
    o.sin_a = std::sin(angle);
    o.ox = 1024.0 * UnitFromHash(h, 1);
    o.oy = 1024.0 * UnitFromHash(h, 2);
    o.seed = Mix64(h);
    value_bound_ += amplitude * kGradientNoiseValueBound;
    slope_bound_ += amplitude * frequency * kGradientNoiseSlopeBound;
    curvature_bound_ += amplitude * frequency * frequency * kGradientNoiseCurvatureBound;
    frequency *= options.lacunarity;
    amplitude *= options.gain;
  }
}

double Fbm::Value(double x, double y) const {
  double sum = 0.0;
  for (int k = 0; k < num_octaves_; ++k) {
    const Octave& o = octaves_[k];
    const double px = o.frequency * (o.cos_a * x - o.sin_a * y) + o.ox;
    const double py = o.frequency * (o.sin_a * x + o.cos_a * y) + o.oy;
    sum += o.amplitude * Gradient2(px, py, o.seed, nullptr);
  }
  return sum;
}

NoiseSample Fbm::ValueAndGradient(double x, double y) const {
  NoiseSample s;
  for (int k = 0; k < num_octaves_; ++k) {
    const Octave& o = octaves_[k];
    const double px = o.frequency * (o.cos_a * x - o.sin_a * y) + o.ox;
    const double py = o.frequency * (o.sin_a * x + o.cos_a * y) + o.oy;
    Eigen::Vector2d g;
    s.value += o.amplitude * Gradient2(px, py, o.seed, &g);
    // d/dx of n(R p f): f Rᵀ ∇n.
    const double scale = o.amplitude * o.frequency;
    s.gradient.x() += scale * (o.cos_a * g.x() + o.sin_a * g.y());
    s.gradient.y() += scale * (-o.sin_a * g.x() + o.cos_a * g.y());
  }
  return s;
}

double Fbm::FilteredValue(double x, double y, double footprint_m) const {
  double sum = 0.0;
  for (int k = 0; k < num_octaves_; ++k) {
    const Octave& o = octaves_[k];
    const double w = footprint_m > 0.0 ? OctaveWeight(1.0 / (o.frequency * footprint_m)) : 1.0;
    if (w <= 0.0) break;  // octaves only get finer
    const double px = o.frequency * (o.cos_a * x - o.sin_a * y) + o.ox;
    const double py = o.frequency * (o.sin_a * x + o.cos_a * y) + o.oy;
    sum += w * o.amplitude * Gradient2(px, py, o.seed, nullptr);
  }
  return sum;
}

CellularSample Cellular(double x, double y, uint64_t seed, double jitter) {
  const double fx = std::floor(x);
  const double fy = std::floor(y);
  const int64_t ix = static_cast<int64_t>(fx);
  const int64_t iy = static_cast<int64_t>(fy);
  const double u = x - fx;
  const double v = y - fy;
  double d1 = std::numeric_limits<double>::infinity();
  double d2 = d1;
  uint64_t id = 0;
  for (int dj = -1; dj <= 1; ++dj) {
    for (int di = -1; di <= 1; ++di) {
      const uint64_t h = Mix64(seed + static_cast<uint64_t>(ix + di) * kLatticeX + static_cast<uint64_t>(iy + dj) * kLatticeY);
      const double px = di + 0.5 + jitter * (static_cast<double>(h >> 40) * 0x1.0p-24 - 0.5);
      const double py = dj + 0.5 + jitter * (static_cast<double>((h >> 16) & 0xffffffULL) * 0x1.0p-24 - 0.5);
      const double d = (px - u) * (px - u) + (py - v) * (py - v);
      if (d < d1) {
        d2 = d1;
        d1 = d;
        id = h;
      } else if (d < d2) {
        d2 = d;
      }
    }
  }
  return {std::sqrt(d1), std::sqrt(d2), id};
}

}  // namespace traverse::sim
