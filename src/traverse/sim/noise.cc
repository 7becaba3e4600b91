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

// The unit gradients at the corners of lattice cell (ix, iy): one splitmix64
// round per corner of seed + ix·K1 + iy·K2 (odd Weyl constants); the top 5
// bits pick the gradient.
struct CellGradients {
  double x00, y00, x10, y10, x01, y01, x11, y11;
};
inline CellGradients CornerGradients(uint64_t seed, int64_t ix, int64_t iy) {
  const GradientTable& g = Gradients();
  const uint64_t base = seed + static_cast<uint64_t>(ix) * kLatticeX + static_cast<uint64_t>(iy) * kLatticeY;
  const size_t h00 = static_cast<size_t>(Mix64(base) >> 59);
  const size_t h10 = static_cast<size_t>(Mix64(base + kLatticeX) >> 59);
  const size_t h01 = static_cast<size_t>(Mix64(base + kLatticeY) >> 59);
  const size_t h11 = static_cast<size_t>(Mix64(base + kLatticeX + kLatticeY) >> 59);
  return {g.x[h00], g.y[h00], g.x[h10], g.y[h10], g.x[h01], g.y[h01], g.x[h11], g.y[h11]};
}

// Noise at (u, v) ∈ [0, 1)² of a cell with corner gradients g and, with
// kGradient, its gradient; shared by every entry point so they agree bit for
// bit. Branch-free, so that the row functions' loops over the points of a
// cell vectorise.
template <bool kGradient>
inline double Blend(double u, double v, const CellGradients& g, double* gx, double* gy) {
  const double n00 = g.x00 * u + g.y00 * v;
  const double n10 = g.x10 * (u - 1.0) + g.y10 * v;
  const double n01 = g.x01 * u + g.y01 * (v - 1.0);
  const double n11 = g.x11 * (u - 1.0) + g.y11 * (v - 1.0);
  const double su = Fade(u);
  const double sv = Fade(v);
  // n = a + b su + c sv + d su sv
  const double b = n10 - n00;
  const double c = n01 - n00;
  const double d = n11 - n01 - n10 + n00;
  if constexpr (kGradient) {
    const double dsu = FadeDerivative(u);
    const double dsv = FadeDerivative(v);
    const double bx = g.x10 - g.x00, by = g.y10 - g.y00;
    const double cx = g.x01 - g.x00, cy = g.y01 - g.y00;
    const double dx = g.x11 - g.x01 - g.x10 + g.x00;
    const double dy = g.y11 - g.y01 - g.y10 + g.y00;
    *gx = g.x00 + bx * su + b * dsu + cx * sv + (dx * su + d * dsu) * sv;
    *gy = g.y00 + by * su + cy * sv + c * dsv + dy * su * sv + d * su * dsv;
  }
  return n00 + b * su + c * sv + d * su * sv;
}

// Noise value and, when `gradient` is non-null, its gradient.
inline double Gradient2(double x, double y, uint64_t seed, Eigen::Vector2d* gradient) {
  const double fx = std::floor(x);
  const double fy = std::floor(y);
  const CellGradients g = CornerGradients(seed, static_cast<int64_t>(fx), static_cast<int64_t>(fy));
  if (gradient == nullptr) return Blend<false>(x - fx, y - fy, g, nullptr, nullptr);
  return Blend<true>(x - fx, y - fy, g, &gradient->x(), &gradient->y());
}

// Points of a row are processed this many at a time.
constexpr int kRowChunk = 64;

// The end of the run of points from `begin` in the cell [fx, fx + 1) of
// xs (and [fy, fy + 1) of ys, if given), at most n. A point's floor is its
// run's, so the points of a run need no floor of their own.
inline int RunEnd(const double* xs, const double* ys, int begin, int n, double fx, double fy) {
  int end = begin + 1;
  while (end < n && xs[end] >= fx && xs[end] < fx + 1.0 &&
         (ys == nullptr || (ys[end] >= fy && ys[end] < fy + 1.0))) {
    ++end;
  }
  return end;
}
// x − floor(x) for x in the cell [fx, fx + 1). The + 0 changes only one
// value: for x = −0 in the run of the cell [+0, 1), x − fx is −0, where
// x − floor(x) = −0 − (−0) is +0.
inline double InCell(double x, double fx) { return (x - fx) + 0.0; }

// Adds weight · n(p) (and, with kGradient, scale · Rᵀ∇n(p), the gradient of
// the octave in the site frame) to value[i] (dx[i], dy[i]) at the lattice
// points p_i = (px[i], py[i]), i < n: the corners are hashed once for each
// run of consecutive points in the same cell, and the blend is a loop over
// the run's points.
template <bool kGradient>
void AddOctaveRow(const double* px, const double* py, int n, uint64_t seed, double weight, double scale, double cos_a,
                  double sin_a, double* value, double* dx, double* dy) {
  for (int begin = 0; begin < n;) {
    const double fx = std::floor(px[begin]);
    const double fy = std::floor(py[begin]);
    const int end = RunEnd(px, py, begin, n, fx, fy);
    const CellGradients g = CornerGradients(seed, static_cast<int64_t>(fx), static_cast<int64_t>(fy));
    for (int i = begin; i < end; ++i) {
      const double u = InCell(px[i], fx), v = InCell(py[i], fy);
      if constexpr (kGradient) {
        double gx = 0.0, gy = 0.0;
        value[i] += weight * Blend<true>(u, v, g, &gx, &gy);
        dx[i] += scale * (cos_a * gx + sin_a * gy);
        dy[i] += scale * (-sin_a * gx + cos_a * gy);
      } else {
        value[i] += weight * Blend<false>(u, v, g, nullptr, nullptr);
      }
    }
    begin = end;
  }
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

template <bool kGradient>
void Fbm::Row(const double* x, double y, int n, double footprint_m, double* value, double* dx, double* dy) const {
  std::fill(value, value + n, 0.0);
  if constexpr (kGradient) {
    std::fill(dx, dx + n, 0.0);
    std::fill(dy, dy + n, 0.0);
  }
  for (int k = 0; k < num_octaves_; ++k) {
    const Octave& o = octaves_[k];
    // The weight and its product with the amplitude as in FilteredValue.
    const double w = footprint_m > 0.0 ? OctaveWeight(1.0 / (o.frequency * footprint_m)) : 1.0;
    if (w <= 0.0) break;
    const double weight = w * o.amplitude;  // amplitude itself unfiltered (w = 1)
    for (int begin = 0; begin < n; begin += kRowChunk) {
      const int m = std::min(kRowChunk, n - begin);
      double px[kRowChunk], py[kRowChunk];
      for (int i = 0; i < m; ++i) {
        px[i] = o.frequency * (o.cos_a * x[begin + i] - o.sin_a * y) + o.ox;
        py[i] = o.frequency * (o.sin_a * x[begin + i] + o.cos_a * y) + o.oy;
      }
      AddOctaveRow<kGradient>(px, py, m, o.seed, weight, o.amplitude * o.frequency, o.cos_a, o.sin_a, value + begin,
                              kGradient ? dx + begin : nullptr, kGradient ? dy + begin : nullptr);
    }
  }
}

void Fbm::ValueRow(const double* x, double y, int n, double* value) const {
  Row<false>(x, y, n, 0.0, value, nullptr, nullptr);
}

void Fbm::ValueAndGradientRow(const double* x, double y, int n, double* value, double* dx, double* dy) const {
  Row<true>(x, y, n, 0.0, value, dx, dy);
}

void Fbm::FilteredValueRow(const double* x, double y, int n, double footprint_m, double* value) const {
  Row<false>(x, y, n, footprint_m, value, nullptr, nullptr);
}

namespace {

// Feature point of lattice cell (i, j): its jitter offsets from the cell
// centre and its hash.
struct FeaturePoint {
  double ox = 0.0, oy = 0.0;
  uint64_t hash = 0;
};
inline FeaturePoint MakeFeaturePoint(int64_t i, int64_t j, uint64_t seed, double jitter) {
  const uint64_t h = Mix64(seed + static_cast<uint64_t>(i) * kLatticeX + static_cast<uint64_t>(j) * kLatticeY);
  return {jitter * (static_cast<double>(h >> 40) * 0x1.0p-24 - 0.5),
          jitter * (static_cast<double>((h >> 16) & 0xffffffULL) * 0x1.0p-24 - 0.5), h};
}

// The feature points of the 3 × 3 cells around a cell, relative to it:
// px, py, hash of cell (di, dj) ∈ {−1, 0, 1}² at index c = (di + 1) + 3 (dj + 1).
struct Neighbourhood {
  double px[9], py[9];
  uint64_t hash[9];
};
inline void SetNeighbour(int c, const FeaturePoint& p, Neighbourhood* n) {
  n->px[c] = (c % 3 - 1) + 0.5 + p.ox;
  n->py[c] = (c / 3 - 1) + 0.5 + p.oy;
  n->hash[c] = p.hash;
}

// Squared distances from (u, v) ∈ [0, 1)² in a cell to the nearest and the
// second-nearest feature point of its neighbourhood, and the index c of the
// nearest (as a double, so that CellularRow's loop over the points of a
// cell vectorises; branch-free for the same reason).
inline void NearestTwo(double u, double v, const Neighbourhood& n, double* d1, double* d2, double* nearest) {
  double a = std::numeric_limits<double>::infinity(), b = a, k = 0.0;
  for (int c = 0; c < 9; ++c) {
    const double d = (n.px[c] - u) * (n.px[c] - u) + (n.py[c] - v) * (n.py[c] - v);
    const bool nearer = d < a;
    b = nearer ? a : (d < b ? d : b);
    a = nearer ? d : a;
    k = nearer ? c : k;
  }
  *d1 = a;
  *d2 = b;
  *nearest = k;
}

}  // namespace

CellularSample Cellular(double x, double y, uint64_t seed, double jitter) {
  const double fx = std::floor(x);
  const double fy = std::floor(y);
  const int64_t ix = static_cast<int64_t>(fx);
  const int64_t iy = static_cast<int64_t>(fy);
  Neighbourhood n;
  for (int c = 0; c < 9; ++c) SetNeighbour(c, MakeFeaturePoint(ix + c % 3 - 1, iy + c / 3 - 1, seed, jitter), &n);
  double d1, d2, nearest;
  NearestTwo(x - fx, y - fy, n, &d1, &d2, &nearest);
  return {std::sqrt(d1), std::sqrt(d2), n.hash[static_cast<int>(nearest)]};
}

void CellularRow(const double* x, double y, int n, uint64_t seed, CellularSample* out, double jitter) {
  const double fy = std::floor(y);
  const int64_t iy = static_cast<int64_t>(fy);
  const double v = y - fy;
  // The feature points of the three columns of cells around the current
  // cell ix (column[di + 1][dj + 1]); a run in the next cell reuses two.
  FeaturePoint column[3][3];
  int64_t centre = 0;
  bool have_columns = false;
  for (int chunk = 0; chunk < n; chunk += kRowChunk) {
    const int m = std::min(kRowChunk, n - chunk);
    const double* xs = x + chunk;
    double d1[kRowChunk], d2[kRowChunk], nearest[kRowChunk];
    for (int begin = 0; begin < m;) {
      const double fx = std::floor(xs[begin]);
      const int end = RunEnd(xs, nullptr, begin, m, fx, 0.0);
      const int64_t cell = static_cast<int64_t>(fx);
      if (have_columns && cell == centre + 1) {
        for (int dj = 0; dj < 3; ++dj) {
          column[0][dj] = column[1][dj];
          column[1][dj] = column[2][dj];
          column[2][dj] = MakeFeaturePoint(cell + 1, iy + dj - 1, seed, jitter);
        }
      } else if (!have_columns || cell != centre) {
        for (int di = 0; di < 3; ++di) {
          for (int dj = 0; dj < 3; ++dj) column[di][dj] = MakeFeaturePoint(cell + di - 1, iy + dj - 1, seed, jitter);
        }
      }
      centre = cell;
      have_columns = true;
      Neighbourhood hood;
      for (int c = 0; c < 9; ++c) SetNeighbour(c, column[c % 3][c / 3], &hood);
      for (int i = begin; i < end; ++i) NearestTwo(InCell(xs[i], fx), v, hood, &d1[i], &d2[i], &nearest[i]);
      for (int i = begin; i < end; ++i) {
        out[chunk + i] = {std::sqrt(d1[i]), std::sqrt(d2[i]), hood.hash[static_cast<int>(nearest[i])]};
      }
      begin = end;
    }
  }
}

}  // namespace traverse::sim
