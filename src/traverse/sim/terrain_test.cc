// Tests of the procedural noise (noise.h) and the terrain (terrain.h): the
// bounds the exact ray caster relies on, determinism, the statistics the
// options promise, and IntersectRay against a brute-force march.
#include "traverse/sim/terrain.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <bit>
#include <cmath>
#include <numbers>
#include <numeric>
#include <thread>
#include <vector>

#include "traverse/util/error.h"
#include "traverse/util/random.h"

namespace traverse::sim {
namespace {

// Uniform in [lo, hi), called like a std distribution (u(rng)) but the same
// with every standard library.
struct UniformReal {
  double lo, hi;
  double operator()(Rng& rng) const { return rng.Uniform(lo, hi); }
};

// ---------------------------------------------------------------------------
// Noise.

// The per-corner bound functions of noise.h at one point of the unit cell,
// maximised over `angles` gradient directions.
void NoiseBoundFunctions(double u, double v, int angles, double* slope, double* curvature) {
  const auto fade = [](double t) { return t * t * t * (t * (t * 6 - 15) + 10); };
  const auto dfade = [](double t) { return 30 * t * t * (t * (t - 2) + 1); };
  const auto ddfade = [](double t) { return 60 * t * (2 * t * t - 3 * t + 1); };
  *slope = 0.0;
  *curvature = 0.0;
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) {
      const double fi = i ? fade(u) : 1 - fade(u), dfi = i ? dfade(u) : -dfade(u), ddfi = i ? ddfade(u) : -ddfade(u);
      const double fj = j ? fade(v) : 1 - fade(v), dfj = j ? dfade(v) : -dfade(v), ddfj = j ? ddfade(v) : -ddfade(v);
      const double w = fi * fj, wx = dfi * fj, wy = fi * dfj, hxx = ddfi * fj, hyy = fi * ddfj, hxy = dfi * dfj;
      const double dx = u - i, dy = v - j;
      double m1 = 0.0, m2 = 0.0;
      for (int k = 0; k < angles; ++k) {
        const double a = 2 * std::numbers::pi * k / angles, gx = std::cos(a), gy = std::sin(a), gd = gx * dx + gy * dy;
        m1 = std::max(m1, std::hypot(wx * gd + w * gx, wy * gd + w * gy));
        Eigen::Matrix2d h;
        h << hxx * gd + 2 * wx * gx, hxy * gd + wx * gy + wy * gx, hxy * gd + wx * gy + wy * gx, hyy * gd + 2 * wy * gy;
        m2 = std::max(m2, h.eigenvalues().cwiseAbs().maxCoeff());
      }
      *slope += m1;
      *curvature += m2;
    }
  }
}

TEST(TerrainNoise, BoundConstantsCoverTheBoundFunctions) {
  Rng rng(11);
  const UniformReal unit{0.0, 1.0};
  double slope_max = 0.0, curvature_max = 0.0;
  for (int k = 0; k < 1500; ++k) {
    double s, c;
    NoiseBoundFunctions(unit(rng), unit(rng), 240, &s, &c);
    slope_max = std::max(slope_max, s);
    curvature_max = std::max(curvature_max, c);
  }
  // The maxima are 2.75 and 12.33 (noise.h); random points get close.
  EXPECT_LE(slope_max, kGradientNoiseSlopeBound);
  EXPECT_LE(curvature_max, kGradientNoiseCurvatureBound);
  EXPECT_GT(slope_max, 0.9 * 2.75);
  EXPECT_GT(curvature_max, 0.9 * 12.33);
}

TEST(TerrainNoise, ValueGradientAndHessianWithinBounds) {
  Rng rng(12);
  const UniformReal coord{-500.0, 500.0};
  constexpr double h = 1e-5;
  for (int k = 0; k < 20000; ++k) {
    const double x = coord(rng), y = coord(rng);
    const NoiseSample s = GradientNoiseWithGradient(x, y, 77);
    ASSERT_EQ(s.value, GradientNoise(x, y, 77));
    ASSERT_LE(std::abs(s.value), kGradientNoiseValueBound);
    ASSERT_LE(s.gradient.norm(), kGradientNoiseSlopeBound);
    // The analytic gradient against central differences.
    const double gx = (GradientNoise(x + h, y, 77) - GradientNoise(x - h, y, 77)) / (2 * h);
    const double gy = (GradientNoise(x, y + h, 77) - GradientNoise(x, y - h, 77)) / (2 * h);
    ASSERT_NEAR(s.gradient.x(), gx, 1e-5);
    ASSERT_NEAR(s.gradient.y(), gy, 1e-5);
    Eigen::Matrix2d hess;
    hess.col(0) = (GradientNoiseWithGradient(x + h, y, 77).gradient - GradientNoiseWithGradient(x - h, y, 77).gradient) / (2 * h);
    hess.col(1) = (GradientNoiseWithGradient(x, y + h, 77).gradient - GradientNoiseWithGradient(x, y - h, 77).gradient) / (2 * h);
    ASSERT_LE(Eigen::Matrix2d(0.5 * (hess + hess.transpose())).eigenvalues().cwiseAbs().maxCoeff(),
              kGradientNoiseCurvatureBound);
  }
  EXPECT_EQ(GradientNoise(3.0, -7.0, 77), 0.0);  // zero on the lattice
}

TEST(TerrainNoise, FbmIsDeterministicAndBounded) {
  const FbmOptions options{.wavelength_m = 0.3, .octaves = 5, .lacunarity = 2.1, .gain = 0.55, .amplitude = 0.02};
  const Fbm a(options, 5), b(options, 5), c(options, 6);
  Rng rng(13);
  const UniformReal coord{-100.0, 100.0};
  int differ = 0;
  for (int k = 0; k < 5000; ++k) {
    const double x = coord(rng), y = coord(rng);
    const NoiseSample s = a.ValueAndGradient(x, y);
    ASSERT_EQ(s.value, b.Value(x, y));
    ASSERT_DOUBLE_EQ(s.value, a.Value(x, y));
    ASSERT_LE(std::abs(s.value), a.ValueBound());
    ASSERT_LE(s.gradient.norm(), a.SlopeBound());
    ASSERT_EQ(a.FilteredValue(x, y, 0.0), a.Value(x, y));
    // Filtering to a footprint coarser than every octave leaves nothing.
    ASSERT_EQ(a.FilteredValue(x, y, 1.0), 0.0);
    differ += s.value != c.Value(x, y);
  }
  EXPECT_GT(differ, 4990);
  EXPECT_THROW(Fbm({.wavelength_m = -1.0}, 1), Error);
  EXPECT_THROW(Fbm({.octaves = 0}, 1), Error);
}

// The bits of a double, so that a comparison also tells −0 from +0.
uint64_t Bits(double v) { return std::bit_cast<uint64_t>(v); }

// The row functions give the point functions' bits: rows of a grid from
// runs of many points per lattice cell down to one, longer than the chunk the
// row functions work in, unordered points, and points at ±0.
TEST(TerrainNoise, RowFunctionsGiveThePointFunctionsBits) {
  const Fbm fbm({.wavelength_m = 0.3, .octaves = 5, .lacunarity = 2.1, .gain = 0.55, .amplitude = 0.02}, 5);
  Rng rng(17);
  std::vector<std::vector<double>> rows;
  for (const double spacing : {1e-4, 0.003, 0.05, 0.7, 9.0}) {
    for (const int n : {1, 33, 150}) {
      const double x0 = rng.Uniform(-50.0, 50.0);
      std::vector<double> x(static_cast<size_t>(n));
      for (int i = 0; i < n; ++i) x[static_cast<size_t>(i)] = x0 + i * spacing;
      rows.push_back(x);
    }
  }
  std::vector<double> shuffled = rows.back();
  for (size_t i = shuffled.size() - 1; i > 0; --i) std::swap(shuffled[i], shuffled[rng.UniformIndex(i + 1)]);
  rows.push_back(shuffled);
  rows.push_back({-0.0, 0.0, -0.0, -1e-300, 1e-300, -0.0, 0.5, -0.5, -1.0, 1.0});
  for (const std::vector<double>& x : rows) {
    const int n = static_cast<int>(x.size());
    for (const double y : {rng.Uniform(-50.0, 50.0), -0.0, 0.0}) {
      std::vector<double> value(x.size()), dx(x.size()), dy(x.size()), plain(x.size()), filtered(x.size());
      fbm.ValueAndGradientRow(x.data(), y, n, value.data(), dx.data(), dy.data());
      fbm.ValueRow(x.data(), y, n, plain.data());
      fbm.FilteredValueRow(x.data(), y, n, 0.05, filtered.data());
      std::vector<CellularSample> cells(x.size()), unjittered(x.size());
      CellularRow(x.data(), y, n, 99, cells.data());
      CellularRow(x.data(), y, n, 99, unjittered.data(), 1.0);
      for (size_t i = 0; i < x.size(); ++i) {
        const NoiseSample s = fbm.ValueAndGradient(x[i], y);
        ASSERT_EQ(Bits(value[i]), Bits(s.value)) << x[i] << " " << y;
        ASSERT_EQ(Bits(dx[i]), Bits(s.gradient.x())) << x[i] << " " << y;
        ASSERT_EQ(Bits(dy[i]), Bits(s.gradient.y())) << x[i] << " " << y;
        ASSERT_EQ(Bits(plain[i]), Bits(fbm.Value(x[i], y))) << x[i] << " " << y;
        ASSERT_EQ(Bits(filtered[i]), Bits(fbm.FilteredValue(x[i], y, 0.05))) << x[i] << " " << y;
        for (const auto& [row, jitter] : {std::pair{&cells, 0.9}, std::pair{&unjittered, 1.0}}) {
          const CellularSample c = Cellular(x[i], y, 99, jitter);
          ASSERT_EQ(Bits((*row)[i].f1), Bits(c.f1)) << x[i] << " " << y;
          ASSERT_EQ(Bits((*row)[i].f2), Bits(c.f2)) << x[i] << " " << y;
          ASSERT_EQ((*row)[i].id, c.id) << x[i] << " " << y;
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------
// Terrain.

Eigen::Vector3d Lighting20(double elevation) {
  return Eigen::Vector3d(-std::cos(elevation) * std::sqrt(0.5), std::cos(elevation) * std::sqrt(0.5), std::sin(elevation));
}

TerrainOptions SmallOptions() {
  TerrainOptions o;
  o.bounds = {-20.0, 60.0, -30.0, 30.0};
  o.margin_m = 20.0;
  return o;
}

TEST(Terrain, OptionsCheckNamesTheField) {
  const auto message = [](auto mutate) {
    TerrainOptions o;
    mutate(o);
    try {
      o.Check();
    } catch (const Error& e) {
      return e.field();
    }
    return std::string("no error");
  };
  EXPECT_EQ(message([](TerrainOptions& o) { o.bounds.x_max = o.bounds.x_min; }), "bounds");
  EXPECT_EQ(message([](TerrainOptions& o) { o.trough_depth_min_m = 0.7; }), "trough_depth_min_m");
  EXPECT_EQ(message([](TerrainOptions& o) { o.rock_cover_fraction = 0.6; }), "rock_cover_fraction");
  EXPECT_EQ(message([](TerrainOptions& o) { o.rock_diameter_max_m = 0.01; }), "rock_diameter_min_m");
  EXPECT_EQ(message([](TerrainOptions& o) { o.flat_roughness_m = 0.001; }), "flat_roughness_m");
  EXPECT_EQ(message([](TerrainOptions& o) { o.polygon_jitter = 0.6; }), "polygon_jitter");
  EXPECT_EQ(message([](TerrainOptions&) {}), "no error");
  TerrainOptions bad;
  bad.roughness_octaves = 0;
  EXPECT_THROW(Terrain{bad}, Error);
}

TEST(Terrain, SameSeedSameSurfaceOtherSeedOther) {
  TerrainOptions o = SmallOptions();
  const Terrain a(o), b(o);
  o.seed = 2;
  const Terrain c(o);
  Rng rng(14);
  const UniformReal ux{-20.0, 60.0}, uy{-30.0, 30.0};
  int differ = 0;
  for (int k = 0; k < 3000; ++k) {
    const double x = ux(rng), y = uy(rng);
    ASSERT_EQ(a.Height(x, y), b.Height(x, y));
    ASSERT_EQ(a.Albedo(x, y), b.Albedo(x, y));
    ASSERT_EQ(a.SmoothHeight(x, y), b.SmoothHeight(x, y));
    differ += a.Height(x, y) != c.Height(x, y);
  }
  EXPECT_GT(differ, 2990);
  const std::vector<Rock> ra = a.RocksNear(10.0, 5.0, 3.0), rb = b.RocksNear(10.0, 5.0, 3.0);
  ASSERT_EQ(ra.size(), rb.size());
  ASSERT_GT(ra.size(), 100u);
  for (size_t k = 0; k < ra.size(); ++k) {
    EXPECT_EQ(ra[k].center, rb[k].center);
    EXPECT_EQ(ra[k].height_m, rb[k].height_m);
  }
}

TEST(Terrain, GradientsAreTheDerivativesAndBoundsHold) {
  const Terrain t(SmallOptions());
  Rng rng(15);
  const UniformReal ux{-20.0, 60.0}, uy{-30.0, 30.0};
  constexpr double h = 1e-6;
  for (int k = 0; k < 3000; ++k) {
    const double x = ux(rng), y = uy(rng);
    const Eigen::Vector2d g = t.SmoothGradient(x, y);
    EXPECT_NEAR(g.x(), (t.SmoothHeight(x + h, y) - t.SmoothHeight(x - h, y)) / (2 * h), 2e-5);
    EXPECT_NEAR(g.y(), (t.SmoothHeight(x, y + h) - t.SmoothHeight(x, y - h)) / (2 * h), 2e-5);
    const NoiseSample s = t.HeightAndGradient(x, y);
    EXPECT_EQ(s.value, t.Height(x, y));
    EXPECT_NEAR(s.gradient.x(), (t.Height(x + h, y) - t.Height(x - h, y)) / (2 * h), 1e-4);
    EXPECT_NEAR(s.gradient.y(), (t.Height(x, y + h) - t.Height(x, y - h)) / (2 * h), 1e-4);
    EXPECT_LE(s.value, t.MaxHeight());
    // Rocks and roughness only ever add a bounded amount; troughs only lower.
    EXPECT_GT(s.value - t.SmoothHeight(x, y), -0.003);
    EXPECT_LT(s.value - t.SmoothHeight(x, y), 0.35);
    EXPECT_GE(t.TroughDepth(x, y), 0.0);
    const double a = t.Albedo(x, y);
    EXPECT_GT(a, 0.0);
    EXPECT_LT(a, 1.0);
  }
}

TEST(Terrain, TroughDepthAndWidthInConfiguredRanges) {
  const TerrainOptions o = SmallOptions();
  const Terrain t(o);
  int checked = 0;
  const std::vector<TroughSegment> troughs = t.Troughs();
  for (const TroughSegment& s : troughs) {
    ASSERT_GE(s.depth_m, o.trough_depth_min_m);
    ASSERT_LE(s.depth_m, o.trough_depth_max_m);
    ASSERT_GE(s.width_m, o.trough_width_min_m);
    ASSERT_LE(s.width_m, o.trough_width_max_m);
    const Eigen::Vector2d mid = 0.5 * (s.a + s.b);
    if (!o.bounds.Contains(mid.x(), mid.y()) || (s.b - s.a).norm() < 4.0) continue;
    // Skip midpoints that another trough reaches (near junctions of short edges).
    bool alone = true;
    for (const TroughSegment& other : troughs) {
      if (&other == &s) continue;
      const Eigen::Vector2d d = other.b - other.a;
      const double along = std::clamp((mid - other.a).dot(d) / d.squaredNorm(), 0.0, 1.0);
      if ((mid - (other.a + along * d)).norm() < 0.5 * other.width_m + 0.5 * s.width_m) alone = false;
    }
    if (!alone) continue;
    const Eigen::Vector2d n = Eigen::Vector2d(-(s.b - s.a).y(), (s.b - s.a).x()).normalized();
    const double half = 0.5 * s.width_m;
    // Centre: the full depth; half depth at 0.5412 half-widths ((1 − s)² = 1/2); none beyond the width.
    EXPECT_NEAR(t.TroughDepth(mid.x(), mid.y()), s.depth_m, 1e-9);
    const double u_half = std::sqrt(1.0 - std::sqrt(0.5));
    for (double side : {-1.0, 1.0}) {
      const Eigen::Vector2d p = mid + side * u_half * half * n;
      EXPECT_NEAR(t.TroughDepth(p.x(), p.y()), 0.5 * s.depth_m, 1e-9);
      const Eigen::Vector2d q = mid + side * 1.001 * half * n;
      EXPECT_EQ(t.TroughDepth(q.x(), q.y()), 0.0);
      // And it is in the geometry: the floor lies about the depth below the
      // shoulders (up to the hummocks' relief).
      const Eigen::Vector2d shoulder = mid + side * (half + 0.3) * n;
      EXPECT_NEAR(t.SmoothHeight(shoulder.x(), shoulder.y()) - t.SmoothHeight(mid.x(), mid.y()), s.depth_m, 0.08);
    }
    ++checked;
  }
  EXPECT_GT(checked, 10);
}

TEST(Terrain, PolygonCellsAre10To25MetresAcross) {
  const TerrainOptions o = SmallOptions();
  const Terrain t(o);
  int checked = 0;
  for (const Terrain::PolygonCell& c : t.Polygons()) {
    double area = 0.0;
    bool inside = true;
    for (size_t k = 0; k < c.vertices.size(); ++k) {
      const Eigen::Vector2d& a = c.vertices[k];
      const Eigen::Vector2d& b = c.vertices[(k + 1) % c.vertices.size()];
      area += 0.5 * (a.x() * b.y() - a.y() * b.x());
      inside = inside && o.bounds.Contains(a.x(), a.y());
    }
    EXPECT_GT(area, 0.0);  // counter-clockwise
    if (!inside) continue;
    const double diameter = std::sqrt(4.0 * area / std::numbers::pi);
    EXPECT_GE(diameter, 10.0);
    EXPECT_LE(diameter, 25.0);
    ++checked;
  }
  EXPECT_GE(checked, 6);
}

TEST(Terrain, RockCoverAndPowerLawSizes) {
  TerrainOptions o;
  o.bounds = {0.0, 30.0, 0.0, 30.0};
  o.margin_m = 5.0;
  const Terrain t(o);
  const std::vector<Rock> rocks = t.Rocks();
  ASSERT_GT(rocks.size(), 5000u);
  double area = 0.0;
  std::vector<double> d;
  for (const Rock& r : rocks) {
    ASSERT_TRUE(o.bounds.Contains(r.center.x(), r.center.y()));
    area += std::numbers::pi * r.semi_major_m * r.semi_minor_m;
    d.push_back(2.0 * r.radius_m);
    ASSERT_GE(d.back(), o.rock_diameter_min_m * (1 - 1e-6));
    ASSERT_LE(d.back(), o.rock_diameter_max_m * (1 + 1e-6));
    ASSERT_GT(r.height_m, 0.0);
  }
  // Realised cover (rocks are thinned so they never overlap).
  EXPECT_NEAR(area / (30.0 * 30.0), o.rock_cover_fraction, 0.15 * o.rock_cover_fraction);
  // Maximum-likelihood exponent of the truncated power law N(> D) ∝ D^−b.
  const double lo = o.rock_diameter_min_m, hi = o.rock_diameter_max_m;
  const double mean_log = std::accumulate(d.begin(), d.end(), 0.0, [](double s, double x) { return s + std::log(x); }) / d.size();
  const auto loglik = [&](double b) {
    return std::log(b) - std::log(std::pow(lo, -b) - std::pow(hi, -b)) - (b + 1) * mean_log;
  };
  double a = 0.5, c = 6.0;
  for (int it = 0; it < 100; ++it) {  // golden section
    const double m1 = c - 0.618 * (c - a), m2 = a + 0.618 * (c - a);
    (loglik(m1) < loglik(m2) ? a : c) = loglik(m1) < loglik(m2) ? m1 : m2;
  }
  EXPECT_NEAR(0.5 * (a + c), o.rock_size_exponent, 0.08);
  // And the slope of the complementary cumulative count in log–log, away from the upper cut-off.
  std::sort(d.begin(), d.end());
  std::vector<std::pair<double, double>> pts;
  for (double x = lo * 1.05; x < hi / 4; x *= 1.2) {
    const double n = static_cast<double>(d.end() - std::lower_bound(d.begin(), d.end(), x));
    if (n >= 20) pts.push_back({std::log(x), std::log(n)});
  }
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& [x, y] : pts) sx += x, sy += y, sxx += x * x, sxy += x * y;
  const double slope = (pts.size() * sxy - sx * sy) / (pts.size() * sxx - sx * sx);
  EXPECT_NEAR(slope, -o.rock_size_exponent, 0.2);
  // Rocks never overlap, and Rocks() agrees with RocksNear().
  const std::vector<Rock> near = t.RocksNear(15.0, 15.0, 1.0);
  ASSERT_FALSE(near.empty());
  for (size_t i = 0; i < near.size(); ++i) {
    for (size_t j = i + 1; j < near.size(); ++j) {
      EXPECT_GE((near[i].center - near[j].center).norm(), near[i].semi_major_m + near[j].semi_major_m - 1e-6);
    }
    const bool listed = std::any_of(rocks.begin(), rocks.end(), [&](const Rock& r) { return r.center == near[i].center; });
    EXPECT_TRUE(listed || !o.bounds.Contains(near[i].center.x(), near[i].center.y()));
  }
}

TEST(Terrain, RocksStandOnTheGround) {
  const Terrain t(SmallOptions());
  int tall = 0;
  for (const Rock& r : t.RocksNear(5.0, 5.0, 4.0)) {
    const double x = r.center.x(), y = r.center.y();
    // At the centre the rock adds about its height (less tilt and lobe, plus roughness).
    const double above = t.Height(x, y) - t.SmoothHeight(x, y);
    EXPECT_GT(above, 0.45 * r.height_m - 0.003);
    EXPECT_LT(above, r.height_m + 0.003);
    // Outside the bounding circle it adds nothing.
    const double far = r.semi_major_m * 1.01;
    for (double a = 0.0; a < 2 * std::numbers::pi; a += std::numbers::pi / 3) {
      const double px = x + far * std::cos(a), py = y + far * std::sin(a);
      double others = 0.0;  // unless another rock is there
      for (const Rock& q : t.RocksNear(px, py, 0.0)) others += q.height_m;
      if (others == 0.0) {
        EXPECT_LT(std::abs(t.Height(px, py) - t.SmoothHeight(px, py)), 0.003);
      }
    }
    tall += r.height_m > 0.05;
  }
  EXPECT_GT(tall, 3);
}

// Brute force: march at 0.25 mm wherever the ray is within `band` of the
// smooth surface (and faster above it), then bisect the first sign change.
std::optional<double> BruteForce(const Terrain& t, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_range,
                                 double band) {
  const auto f = [&](double s) {
    const Eigen::Vector3d p = o + s * d;
    return p.z() - t.Height(p.x(), p.y());
  };
  double s = 0.0, fs = f(0.0);
  if (fs <= 0.0) return std::nullopt;
  while (s < max_range) {
    const Eigen::Vector3d p = o + s * d;
    const double gap = p.z() - t.SmoothHeight(p.x(), p.y()) - band;
    // |d(z − S)/ds| <= 1 + max |∇S| < 2, so half the gap is a safe stride above the band.
    const double step = gap > 0.0 ? std::max(2.5e-4, 0.5 * gap) : 2.5e-4;
    const double next = std::min(s + step, max_range);
    const double fn = f(next);
    if (fn <= 0.0) {
      double lo = s, hi = next;
      for (int i = 0; i < 200 && hi - lo > 1e-12; ++i) {
        const double mid = 0.5 * (lo + hi);
        (f(mid) > 0.0 ? lo : hi) = mid;
      }
      return hi;
    }
    s = next;
  }
  return std::nullopt;
}

TEST(Terrain, IntersectRayAgreesWithBruteForce) {
  const TerrainOptions o = SmallOptions();
  const Terrain t(o);
  Rng rng(16);
  const UniformReal ux{-10.0, 50.0}, uy{-20.0, 20.0}, unit{0.0, 1.0};
  int hits = 0, rock_hits = 0;
  for (int k = 0; k < 500; ++k) {
    const double x = ux(rng), y = uy(rng);
    Eigen::Vector3d origin, dir;
    if (k % 3 == 0) {
      // Aimed at a point on a nearby rock, from 0.3–1.5 m away and above.
      const std::vector<Rock> rocks = t.RocksNear(x, y, 0.5);
      if (rocks.empty()) continue;
      const Rock& r = rocks[static_cast<size_t>(unit(rng) * rocks.size()) % rocks.size()];
      const double ang = 2 * std::numbers::pi * unit(rng), rad = r.semi_minor_m * unit(rng);
      const Eigen::Vector3d target(r.center.x() + rad * std::cos(ang), r.center.y() + rad * std::sin(ang),
                                   t.SmoothHeight(r.center.x(), r.center.y()) + 0.5 * r.height_m);
      const double el = (5.0 + 60.0 * unit(rng)) * std::numbers::pi / 180, az = 2 * std::numbers::pi * unit(rng),
                   dist = 0.3 + 1.2 * unit(rng);
      dir = -Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      origin = target - dist * dir;
    } else {
      // From 0.3–2 m above the ground, 2–80° down (a fifth of them grazing, 2–8°).
      const double el = (k % 5 == 1 ? 2.0 + 6.0 * unit(rng) : 8.0 + 72.0 * unit(rng)) * std::numbers::pi / 180;
      const double az = 2 * std::numbers::pi * unit(rng);
      origin = Eigen::Vector3d(x, y, t.Height(x, y) + 0.3 + 1.7 * unit(rng));
      dir = Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), -std::sin(el));
    }
    constexpr double kRange = 25.0;
    if (origin.z() <= t.Height(origin.x(), origin.y())) continue;  // started inside a rock
    const std::optional<double> fast = t.IntersectRay(origin, dir, kRange);
    const std::optional<double> slow = BruteForce(t, origin, dir, kRange, 0.3);
    ASSERT_EQ(fast.has_value(), slow.has_value()) << "ray " << k;
    EXPECT_EQ(t.Occluded(origin, dir, kRange), fast.has_value());
    if (!fast) continue;
    ++hits;
    EXPECT_NEAR(*fast, *slow, 1e-6) << "ray " << k;
    const Eigen::Vector3d p = origin + *fast * dir;
    EXPECT_LT(std::abs(p.z() - t.Height(p.x(), p.y())), 1e-8);
    rock_hits += t.Height(p.x(), p.y()) - t.SmoothHeight(p.x(), p.y()) > 0.004;
  }
  EXPECT_GT(hits, 400);
  EXPECT_GT(rock_hits, 60);
}

TEST(Terrain, RaysUpwardOrOutsideMiss) {
  const Terrain t(SmallOptions());
  const Eigen::Vector3d o(0.0, 0.0, t.Height(0.0, 0.0) + 1.0);
  EXPECT_FALSE(t.IntersectRay(o, Eigen::Vector3d(0.6, 0.0, 0.8), 1000.0));
  EXPECT_FALSE(t.IntersectRay(Eigen::Vector3d(5000.0, 0.0, 1.0), Eigen::Vector3d(0.0, 0.0, -1.0), 1000.0));
  // Straight down: exactly the height there.
  const std::optional<double> down = t.IntersectRay(o, Eigen::Vector3d(0.0, 0.0, -1.0), 10.0);
  ASSERT_TRUE(down);
  EXPECT_NEAR(*down, 1.0, 1e-9);
  // Starting below the surface: no hit, but in the dark.
  const Eigen::Vector3d below(0.0, 0.0, t.Height(0.0, 0.0) - 0.01);
  EXPECT_FALSE(t.IntersectRay(below, Eigen::Vector3d(1.0, 0.0, 0.0), 10.0));
  EXPECT_TRUE(t.Occluded(below, Eigen::Vector3d(0.0, 0.0, 1.0), 10.0));
  // Beyond max_range: no hit.
  EXPECT_FALSE(t.IntersectRay(o, Eigen::Vector3d(0.0, 0.0, -1.0), 0.5));
}

TEST(Terrain, RocksCastShadows) {
  // Ground points just beyond a rock on the side away from a 20° sun: where
  // the ray toward the sun passes below the rock's top above the rock's
  // centre, it must have met the rock, so the point is in its shadow.
  const Terrain t(SmallOptions());
  const double el = 20.0 * std::numbers::pi / 180;
  const Eigen::Vector3d sun = Lighting20(el);
  const Eigen::Vector2d toward_sun = sun.head<2>().normalized();
  int shadowed = 0, lit = 0;
  for (const Rock& r : t.RocksNear(20.0, 0.0, 10.0)) {
    if (r.height_m < 0.03) continue;
    // Footprint extent along the sun direction (ellipse radius at that angle).
    const double phi = std::atan2(toward_sun.y(), toward_sun.x()) - r.orientation_rad;
    const double extent = 1.0 / std::hypot(std::cos(phi) / r.semi_major_m, std::sin(phi) / r.semi_minor_m);
    const double dist = extent + 0.01;
    const Eigen::Vector2d behind = r.center - dist * toward_sun;
    if (!t.RocksNear(behind.x(), behind.y(), 0.0).empty()) continue;  // on another rock
    const Eigen::Vector3d p(behind.x(), behind.y(), t.Height(behind.x(), behind.y()) + 1e-6);
    const double ray_above_centre = p.z() + dist * std::tan(el);
    if (ray_above_centre < t.Height(r.center.x(), r.center.y()) - 1e-3) {
      EXPECT_TRUE(t.Occluded(p, sun, 50.0)) << r.center.transpose();
      ++shadowed;
    }
    // The top of the rock itself faces the sky and is lit unless another rock shades it.
    const Eigen::Vector3d top(r.center.x(), r.center.y(), t.Height(r.center.x(), r.center.y()) + 1e-6);
    lit += !t.Occluded(top, sun, 50.0);
  }
  EXPECT_GT(shadowed, 10);
  EXPECT_GT(lit, 10);
}

TEST(Terrain, LazyTilesAreThreadSafeAndDeterministic) {
  // Rays cast from four threads on a fresh terrain give the same answers as
  // one thread on another fresh terrain.
  const TerrainOptions o = SmallOptions();
  const Terrain a(o), b(o);
  std::vector<Eigen::Vector3d> origins, dirs;
  Rng rng(17);
  const UniformReal unit{0.0, 1.0};
  for (int k = 0; k < 2000; ++k) {
    const double x = -10 + 60 * unit(rng), y = -20 + 40 * unit(rng), el = (1 + 60 * unit(rng)) * std::numbers::pi / 180;
    const double az = 2 * std::numbers::pi * unit(rng);
    origins.emplace_back(x, y, a.SmoothHeight(x, y) + 1.0);
    dirs.emplace_back(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), -std::sin(el));
  }
  std::vector<double> one(origins.size()), four(origins.size());
  for (size_t k = 0; k < origins.size(); ++k) one[k] = a.IntersectRay(origins[k], dirs[k], 100.0).value_or(-1.0);
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      for (size_t k = static_cast<size_t>(i); k < origins.size(); k += 4) four[k] = b.IntersectRay(origins[k], dirs[k], 100.0).value_or(-1.0);
    });
  }
  for (std::thread& th : threads) th.join();
  EXPECT_EQ(one, four);
  EXPECT_EQ(a.CachedTiles(), b.CachedTiles());
  const_cast<Terrain&>(b).ClearCache();
  EXPECT_EQ(b.CachedTiles(), 0);
  EXPECT_EQ(b.IntersectRay(origins[7], dirs[7], 100.0).value_or(-1.0), one[7]);
}

// SampleGrid (the noise fields row by row, the grid's rocks) gives the
// floats of HeightAndGradient and FilteredAlbedo sample by sample, on the
// baked renderer's spacings 1 mm · 2^L on both sides of 1/16 m, on troughs
// and rocks, with the default and the rough, bouldery terrain. Grids
// coarser than the largest rock sample the rock-free ground, so there only
// the samples no rock reaches are compared.
TEST(Terrain, SampleGridGivesThePointSamplesFloats) {
  for (const bool rough : {false, true}) {
    TerrainOptions o = SmallOptions();
    if (rough) {
      ApplyRelief(TerrainRelief::kRough, &o);
      ApplyRockField(RockField::kBoulders, &o);
    }
    const Terrain terrain(o);
    Rng rng(rough ? 23 : 22);
    int compared = 0, in_troughs = 0, near_rocks = 0;
    for (int level = 0; level <= 10; ++level) {
      const double spacing = 0.001 * std::ldexp(1.0, level);
      for (int trial = 0; trial < 4; ++trial) {
        constexpr int nx = 33;
        const int ny = trial % 2 == 0 ? 9 : 8;  // as the baker's bands
        const double x0 = rng.Uniform(-15.0, 50.0), y0 = rng.Uniform(-25.0, 20.0);
        const size_t count = static_cast<size_t>(nx * ny);
        std::vector<float> z(count), gx(count), gy(count), albedo(count);
        terrain.SampleGrid(x0, y0, spacing, nx, ny, z.data(), gx.data(), gy.data(), albedo.data());
        for (int j = 0; j < ny; ++j) {
          for (int i = 0; i < nx; ++i) {
            const double x = x0 + i * spacing, y = y0 + j * spacing;
            const size_t k = static_cast<size_t>(j * nx + i);
            // RocksNear generates the rocks: asked at every sample only where needed.
            const bool rock_free = spacing > o.rock_diameter_max_m;
            const bool rocks = (rock_free || k % 8 == 0) && !terrain.RocksNear(x, y, 0.0).empty();
            if (rocks && rock_free) continue;
            const NoiseSample s = terrain.HeightAndGradient(x, y);
            ASSERT_EQ(z[k], static_cast<float>(s.value)) << spacing << " " << x << " " << y;
            ASSERT_EQ(gx[k], static_cast<float>(s.gradient.x())) << spacing << " " << x << " " << y;
            ASSERT_EQ(gy[k], static_cast<float>(s.gradient.y())) << spacing << " " << x << " " << y;
            ASSERT_EQ(albedo[k], static_cast<float>(std::clamp(terrain.FilteredAlbedo(x, y, spacing), 0.0, 1.0)))
                << spacing << " " << x << " " << y;
            ++compared;
            in_troughs += terrain.TroughDepth(x, y) > 0.0;
            near_rocks += rocks;
          }
        }
      }
    }
    EXPECT_GT(compared, 10000);
    EXPECT_GT(in_troughs, 1000);
    EXPECT_GT(near_rocks, 50);
  }
}

TEST(Terrain, FlatKindIsFlatWithinAMillimetre) {
  TerrainOptions o = SmallOptions();
  o.kind = TerrainKind::kFlat;
  o.flat_height_m = 0.25;
  o.flat_roughness_m = 0.00035;  // the largest allowed
  const Terrain t(o);
  EXPECT_TRUE(t.Troughs().empty());
  EXPECT_TRUE(t.Rocks().empty());
  Rng rng(18);
  const UniformReal ux{-20.0, 60.0}, uy{-30.0, 30.0};
  double lo = 1e9, hi = -1e9;
  for (int k = 0; k < 20000; ++k) {
    const double x = ux(rng), y = uy(rng);
    lo = std::min(lo, t.Height(x, y));
    hi = std::max(hi, t.Height(x, y));
    ASSERT_EQ(t.SmoothHeight(x, y), 0.25);
  }
  EXPECT_LE(hi - lo, 0.001);
  EXPECT_GT(hi - lo, 0.0002);
  EXPECT_LE(t.MaxHeight(), 0.2505);
}

}  // namespace
}  // namespace traverse::sim
