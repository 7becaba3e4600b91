// Tests of the baked height-field pyramid (baked_surface.h): every hit lies on
// the bilinear surface of its level, planes are reproduced exactly, the
// terrain is reproduced to a fraction of a texel, the bounds it relies on are
// bounds, and tiles do not depend on the order or thread that built them.
#include "traverse/sim/baked_surface.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <thread>
#include <vector>

#include "traverse/sim/placed_rocks.h"
#include "traverse/sim/terrain.h"
#include "traverse/util/error.h"
#include "traverse/util/random.h"

namespace traverse::sim {
namespace {

TerrainOptions SmallTerrain() {
  TerrainOptions o;
  o.bounds = {-10.0, 60.0, -20.0, 20.0};
  o.margin_m = 10.0;
  return o;
}

// Rays of a camera 1 m above the ground at (x, y) looking along +x, `pitch`
// below the horizon, spread over ±35° horizontally and ±26° vertically.
std::vector<Eigen::Vector3d> CameraRays(int n, double pitch_rad, uint64_t seed) {
  Rng rng(seed);
  std::vector<Eigen::Vector3d> dirs;
  for (int k = 0; k < n; ++k) {
    const double az = (rng.Uniform() - 0.5) * 70.0 * std::numbers::pi / 180.0;
    const double el = -pitch_rad + (rng.Uniform() - 0.5) * 52.0 * std::numbers::pi / 180.0;
    dirs.emplace_back(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  }
  return dirs;
}

constexpr double kPixelAngle = 1.0 / 457.0;  // the Devon-like camera's

TEST(BakedSurface, OptionsChecked) {
  const PlaneSurface plane({-5, 5, -5, 5});
  BakeOptions o;
  o.finest_spacing_m = 0.0;
  EXPECT_THROW(BakedSurface(plane, o), Error);
  o = BakeOptions{};
  o.levels = 0;
  EXPECT_THROW(BakedSurface(plane, o), Error);
  o = BakeOptions{};
  o.texel_per_footprint = 100.0;
  EXPECT_THROW(BakedSurface(plane, o), Error);
  try {
    o = BakeOptions{};
    o.max_anisotropy = 0.5;
    BakedSurface b(plane, o);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("max_anisotropy"), std::string::npos) << e.what();
  }
}

TEST(BakedSurface, LevelsFollowTheFootprint) {
  const PlaneSurface plane({-5, 5, -5, 5});
  const BakedSurface b(plane);
  EXPECT_EQ(b.LevelFor(0.0005), 0);
  EXPECT_EQ(b.LevelFor(0.0015), 0);
  EXPECT_EQ(b.LevelFor(0.0021), 1);
  EXPECT_EQ(b.LevelFor(0.0041), 2);
  EXPECT_EQ(b.LevelFor(1e6), b.options().levels - 1);
  EXPECT_DOUBLE_EQ(b.Spacing(3), 0.008);
}

// Bilinear interpolation reproduces a plane: the hit is the plane's, exactly.
TEST(BakedSurface, TiltedPlaneIsExactAtEveryLevel) {
  const PlaneSurface plane({-60, 60, -60, 60}, 0.3, 0.05, -0.02);
  const BakedSurface b(plane);
  const Eigen::Vector3d origin(0.1, 0.2, 1.5);
  int hits = 0;
  std::vector<int> levels_seen(20, 0);
  for (const Eigen::Vector3d& d : CameraRays(3000, 0.35, 1)) {
    const auto hit = b.Intersect(origin, d, 500.0, kPixelAngle);
    // The plane's own answer.
    const double denom = d.z() - 0.05 * d.x() + 0.02 * d.y();
    const double t = -(origin.z() - 0.3 - 0.05 * origin.x() + 0.02 * origin.y()) / denom;
    const Eigen::Vector3d p = origin + t * d;
    const bool inside = t > 0 && t < 500.0 && std::abs(p.x()) < 60 && std::abs(p.y()) < 60;
    ASSERT_EQ(hit.has_value(), inside) << "t " << t;
    if (!hit) continue;
    ++hits;
    ++levels_seen[static_cast<size_t>(hit->level)];
    EXPECT_NEAR(hit->t, t, 1e-7 * t);
    EXPECT_NEAR(hit->point.z(), plane.Height(hit->point.x(), hit->point.y()), 1e-6);
    EXPECT_LT((hit->normal - plane.Normal(0, 0)).norm(), 1e-6);
  }
  EXPECT_GT(hits, 1500);
  EXPECT_GE(std::count_if(levels_seen.begin(), levels_seen.end(), [](int n) { return n > 0; }), 6);
}

// Every hit lies on the bilinear surface of the level reported with it, at
// the point of the ray; and on the terrain itself to a fraction of a texel.
TEST(BakedSurface, TerrainHitsLieOnTheirLevelSurface) {
  const Terrain terrain(SmallTerrain());
  const BakedSurface b(terrain);
  const Eigen::Vector3d origin(5.0, 1.0, terrain.SmoothHeight(5.0, 1.0) + 1.0);
  std::vector<double> texel_errors;
  int hits = 0;
  for (const Eigen::Vector3d& d : CameraRays(4000, 0.35, 2)) {
    const auto hit = b.Intersect(origin, d, 200.0, kPixelAngle);
    if (!hit) continue;
    ++hits;
    EXPECT_LT((hit->point - (origin + hit->t * d)).norm(), 1e-9 * (1.0 + hit->t));
    EXPECT_NEAR(hit->point.z(), b.LevelHeight(hit->level, hit->point.x(), hit->point.y()), 1e-6);
    EXPECT_NEAR(hit->normal.norm(), 1.0, 1e-9);
    EXPECT_GT(hit->albedo, 0.0);
    EXPECT_LT(hit->albedo, 1.0);
    texel_errors.push_back(std::abs(hit->point.z() - terrain.Height(hit->point.x(), hit->point.y())) /
                           b.Spacing(hit->level));
  }
  ASSERT_GT(hits, 2500);
  std::sort(texel_errors.begin(), texel_errors.end());
  // Bilinear interpolation of a smooth surface errs by a small fraction of a
  // texel; the tail is rock rims and sub-texel relief.
  std::printf("height error / texel: median %.3g, 95%% %.3g, max %.3g\n", texel_errors[texel_errors.size() / 2],
              texel_errors[texel_errors.size() * 95 / 100], texel_errors.back());
  EXPECT_LT(texel_errors[texel_errors.size() / 2], 0.01);
  EXPECT_LT(texel_errors[texel_errors.size() * 95 / 100], 0.15);
}

// Against the exact ray caster: the same surface to within the texel.
TEST(BakedSurface, AgreesWithTheExactCaster) {
  const Terrain terrain(SmallTerrain());
  const BakedSurface b(terrain);
  const Eigen::Vector3d origin(20.0, -3.0, terrain.SmoothHeight(20.0, -3.0) + 1.0);
  std::vector<double> range_errors;
  int both = 0, disagree = 0;
  for (const Eigen::Vector3d& d : CameraRays(3000, 0.35, 3)) {
    const auto hit = b.Intersect(origin, d, 200.0, kPixelAngle);
    const std::optional<double> t = terrain.IntersectRay(origin, d, 200.0);
    if (hit.has_value() != t.has_value()) {
      ++disagree;
      continue;
    }
    if (!hit) continue;
    ++both;
    // Relative range difference, in units of the texel's footprint relative to range.
    range_errors.push_back(std::abs(hit->t - *t) / *t);
  }
  ASSERT_GT(both, 2000);
  EXPECT_LT(disagree, both / 100);
  std::sort(range_errors.begin(), range_errors.end());
  std::printf("range error / range: median %.3g, 90%% %.3g; %d of %d disagree on a hit\n",
              range_errors[range_errors.size() / 2], range_errors[range_errors.size() * 9 / 10], disagree, both);
  EXPECT_LT(range_errors[range_errors.size() / 2], 1e-4);
  EXPECT_LT(range_errors[range_errors.size() * 9 / 10], 2e-3);
}

TEST(BakedSurface, RaysAboveOrShortMiss) {
  const Terrain terrain(SmallTerrain());
  const BakedSurface b(terrain);
  const Eigen::Vector3d origin(5.0, 1.0, terrain.SmoothHeight(5.0, 1.0) + 1.0);
  EXPECT_FALSE(b.Intersect(origin, Eigen::Vector3d(1, 0, 0.2).normalized(), 2000.0, kPixelAngle));
  EXPECT_FALSE(b.Intersect(origin, Eigen::Vector3d(0, 0, 1), 2000.0, kPixelAngle));
  EXPECT_FALSE(b.Intersect(origin, Eigen::Vector3d(0, 0, -1), 0.5, kPixelAngle));
  EXPECT_TRUE(b.Intersect(origin, Eigen::Vector3d(0, 0, -1), 2.0, kPixelAngle));
  EXPECT_FALSE(b.Occluded(origin, Eigen::Vector3d(0, 0, 1), 100.0, 0));
  EXPECT_TRUE(b.Occluded(origin, Eigen::Vector3d(0, 0.05, -1).normalized(), 100.0, 0));
}

// The certified bounds the traversal skips by are bounds.
TEST(BakedSurface, TerrainHeightBoundIsABound) {
  const Terrain terrain(SmallTerrain());
  Rng rng(5);
  for (int k = 0; k < 200; ++k) {
    const double x0 = -15.0 + 70.0 * rng.Uniform(), y0 = -25.0 + 45.0 * rng.Uniform();
    const double w = rng.Uniform() < 0.5 ? 2.0 : 16.0;
    const double bound = terrain.HeightBound(x0, y0, x0 + w, y0 + w);
    for (int s = 0; s < 200; ++s) {
      const double x = x0 + w * rng.Uniform(), y = y0 + w * rng.Uniform();
      ASSERT_LE(terrain.Height(x, y), bound) << x << " " << y;
    }
  }
  const PlaneSurface plane({-5, 5, -5, 5}, 1.0, 0.1, -0.2);
  EXPECT_DOUBLE_EQ(plane.HeightBound(0, 0, 1, 1), 1.0 + 0.1);
}

// The grid path (rocks generated once per grid) gives the values of the
// point-by-point path.
TEST(BakedSurface, TerrainSampleGridMatchesPointSamples) {
  const Terrain terrain(SmallTerrain());
  constexpr int n = 33;
  for (const double spacing : {0.004, 0.0625, 0.125, 0.25, 1.0}) {
    std::vector<float> z(n * n), gx(n * n), gy(n * n), albedo(n * n);
    terrain.SampleGrid(11.3, -4.7, spacing, n, n, z.data(), gx.data(), gy.data(), albedo.data());
    for (int k = 0; k < n * n; k += 7) {
      const double x = 11.3 + (k % n) * spacing, y = -4.7 + (k / n) * spacing;
      double h = 0.0;
      Eigen::Vector2d g;
      terrain.HeightAndGradientAt(x, y, &h, &g);
      if (spacing > terrain.options().rock_diameter_max_m) {
        // Rock-free ground there: at most the tallest rock below the full height.
        EXPECT_LE(z[static_cast<size_t>(k)], h + 1e-6);
        EXPECT_GE(z[static_cast<size_t>(k)], h - 0.5);
        continue;
      }
      EXPECT_NEAR(z[static_cast<size_t>(k)], h, 1e-6) << spacing << " " << k;
      EXPECT_NEAR(gx[static_cast<size_t>(k)], g.x(), 1e-4 * (1 + std::abs(g.x())));
      EXPECT_NEAR(gy[static_cast<size_t>(k)], g.y(), 1e-4 * (1 + std::abs(g.y())));
      EXPECT_NEAR(albedo[static_cast<size_t>(k)], terrain.FilteredAlbedo(x, y, spacing), 1e-6);
    }
    // A band of rows sampled on its own (as the baker's threads do) gives
    // those rows of the whole grid (to the rounding of its origin).
    constexpr int j0 = 9, rows = 11;
    std::vector<float> bz(n * rows), bgx(n * rows), bgy(n * rows), ba(n * rows);
    terrain.SampleGrid(11.3, -4.7 + j0 * spacing, spacing, n, rows, bz.data(), bgx.data(), bgy.data(), ba.data());
    for (int k = 0; k < n * rows; ++k) {
      const size_t whole = static_cast<size_t>(j0 * n + k);
      ASSERT_NEAR(bz[static_cast<size_t>(k)], z[whole], 1e-6) << spacing << " " << k;
      ASSERT_NEAR(bgx[static_cast<size_t>(k)], gx[whole], 1e-4 * (1 + std::abs(gx[whole])));
      ASSERT_NEAR(bgy[static_cast<size_t>(k)], gy[whole], 1e-4 * (1 + std::abs(gy[whole])));
      ASSERT_NEAR(ba[static_cast<size_t>(k)], albedo[whole], 1e-6);
    }
  }
}

// Tiles are pure functions of (surface, level, index): another object, other
// query orders, other threads and evictions give the same bits.
TEST(BakedSurface, HitsDoNotDependOnCacheHistoryOrThreads) {
  const Terrain terrain(SmallTerrain());
  const Eigen::Vector3d origin(30.0, 2.0, terrain.SmoothHeight(30.0, 2.0) + 1.0);
  const std::vector<Eigen::Vector3d> dirs = CameraRays(2000, 0.4, 6);
  const BakedSurface a(terrain);
  std::vector<double> ta(dirs.size(), -1.0);
  for (size_t k = 0; k < dirs.size(); ++k) {
    if (const auto h = a.Intersect(origin, dirs[k], 300.0, kPixelAngle)) ta[k] = h->t;
  }
  BakedSurface b(terrain);
  std::vector<double> tb(dirs.size(), -1.0);
  std::vector<std::thread> threads;
  for (int w = 0; w < 3; ++w) {
    threads.emplace_back([&, w] {
      for (size_t k = dirs.size() - 1 - w; k < dirs.size(); k -= 3) {  // reverse order, interleaved
        if (const auto h = b.Intersect(origin, dirs[k], 300.0, kPixelAngle)) tb[k] = h->t;
        if (k < 3) break;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(ta, tb);
  const int64_t tiles = b.CachedTiles();
  EXPECT_GT(tiles, 10);
  b.BeginFrame();
  b.Trim(b.CacheBytes() / 4);
  EXPECT_LT(b.CachedTiles(), tiles);
  for (size_t k = 0; k < dirs.size(); k += 5) {
    const auto h = b.Intersect(origin, dirs[k], 300.0, kPixelAngle);
    EXPECT_EQ(h ? h->t : -1.0, ta[k]);
  }
}

// Placed rocks (the tracker's targets) are baked with the ground under them.
TEST(BakedSurface, PlacedRocksAreBaked) {
  const Terrain terrain(SmallTerrain());
  PlacedRock rock;
  rock.center = {8.0, 1.0};
  rock.semi_axis_a_m = 0.3;
  rock.semi_axis_b_m = 0.25;
  rock.height_m = 0.3;
  const SurfaceWithPlacedRocks surface(terrain, {rock});
  const BakedSurface b(surface);
  const Eigen::Vector3d top = surface.RockTop(0);
  const Eigen::Vector3d origin = top + Eigen::Vector3d(-3.0, 0.0, 1.0);
  const auto hit = b.Intersect(origin, (top - origin).normalized(), 10.0, kPixelAngle);
  ASSERT_TRUE(hit);
  EXPECT_LT((hit->point - top).norm(), 0.01);
}

}  // namespace
}  // namespace traverse::sim
