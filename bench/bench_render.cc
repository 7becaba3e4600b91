// Cost of rendering one image of the polygon terrain from the Devon-like
// stereo camera (70° horizontal FOV, 1 m above ground, 20° down), and of one
// ray.
//
// BM_Baked: the simulator's renderer (the baked pyramid, baked_surface.h) at
// 640×480 and 1024×768 on one and two threads. Each iteration moves the
// camera 0.2 m (as a rover between frames), so the new ground it sees is
// baked in the timed render; the pyramid was filled by a first render.
// BM_BakedParts: BM_Baked at 640×480 on one thread without shadows (1),
// without supersampling (2) or without both (3), and the tiles baked per
// frame. BM_BakeTile/L: baking one tile of level L.
// BM_RenderWarm / BM_RenderCold: the exact caster (the reference), warm and
// on a fresh terrain.
//
//   ./bench_render --benchmark_filter=Baked
#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>
#include <numbers>
#include <random>
#include <vector>

#include "traverse/sim/baked_surface.h"
#include "traverse/sim/render.h"
#include "traverse/sim/terrain.h"

namespace traverse::sim {
namespace {

PinholeCamera DevonCamera(int width) {
  const int height = width * 3 / 4;
  const double f = (width / 2.0) / std::tan(35.0 * std::numbers::pi / 180.0);
  return PinholeCamera(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height);
}

Rigid3d CameraPose(const Surface& s, double x, double y) {
  const double pitch = 20.0 * std::numbers::pi / 180.0, c = std::cos(pitch), sn = std::sin(pitch);
  Eigen::Matrix3d r;
  r.col(0) = Eigen::Vector3d(0, -1, 0);
  r.col(1) = Eigen::Vector3d(-sn, 0, -c);
  r.col(2) = Eigen::Vector3d(c, 0, -sn);
  return Rigid3d(r, Eigen::Vector3d(x, y, s.SmoothHeight(x, y) + 1.0));
}

// 4096 directions of the camera's ground rays, seeded.
std::vector<Eigen::Vector3d> GroundRays() {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> el(-47.7, -0.5), az(-35.0, 35.0);
  std::vector<Eigen::Vector3d> dirs(4096);
  for (Eigen::Vector3d& d : dirs) {
    const double e = el(rng) * std::numbers::pi / 180, a = az(rng) * std::numbers::pi / 180;
    d = {std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e)};
  }
  return dirs;
}

void BM_Baked(benchmark::State& state) {
  const Terrain terrain(TerrainOptions{});
  const BakedSurface baked(terrain);
  const PinholeCamera cam = DevonCamera(static_cast<int>(state.range(0)));
  RenderOptions options;  // adaptive 4× supersampling, shadows
  options.num_threads = static_cast<int>(state.range(1));
  Render(baked, cam, CameraPose(terrain, 10.0, 0.0), Lighting{}, options);
  double x = 10.0;
  for (auto _ : state) {
    x += 0.2;
    benchmark::DoNotOptimize(Render(baked, cam, CameraPose(terrain, x, 0.0), Lighting{}, options));
  }
  state.counters["tiles"] = static_cast<double>(baked.CachedTiles());
  state.counters["cache_MB"] = static_cast<double>(baked.CacheBytes()) / 1e6;
}
BENCHMARK(BM_Baked)
    ->Args({640, 1})
    ->Args({640, 2})
    ->Args({1024, 1})
    ->Args({1024, 2})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0)
    ->UseRealTime();

// What the parts cost: range(0) = 0 everything, 1 no shadows, 2 centre rays
// only, 3 neither (640×480, one thread, moving as BM_Baked).
void BM_BakedParts(benchmark::State& state) {
  const Terrain terrain(TerrainOptions{});
  const BakedSurface baked(terrain);
  const PinholeCamera cam = DevonCamera(640);
  RenderOptions options;
  options.shadows = (state.range(0) & 1) == 0;
  options.samples_per_pixel = (state.range(0) & 2) == 0 ? 4 : 1;
  Render(baked, cam, CameraPose(terrain, 10.0, 0.0), Lighting{}, options);
  double x = 10.0;
  const int64_t tiles0 = baked.CachedTiles();
  int64_t frames = 0;
  for (auto _ : state) {
    x += 0.2;
    ++frames;
    benchmark::DoNotOptimize(Render(baked, cam, CameraPose(terrain, x, 0.0), Lighting{}, options));
  }
  state.counters["new_tiles"] = static_cast<double>(baked.CachedTiles() - tiles0) / static_cast<double>(frames);
}
BENCHMARK(BM_BakedParts)->DenseRange(0, 3)->Unit(benchmark::kMillisecond)->MinTime(3.0)->UseRealTime();

// Baking one tile (33 × 33 samples of height, gradient and albedo) of level
// range(0) (spacing 1 mm · 2^L) at fresh places along the traverse.
void BM_BakeTile(benchmark::State& state) {
  const Terrain terrain(TerrainOptions{});
  const double h = 0.001 * std::ldexp(1.0, static_cast<int>(state.range(0)));
  constexpr int kN = BakedSurface::kTileCells + 1;
  std::vector<float> z(kN * kN), gx(kN * kN), gy(kN * kN), albedo(kN * kN);
  double x = 5.0;
  for (auto _ : state) {
    x += 32 * h;
    terrain.SampleGrid(x, 0.3, h, kN, kN, z.data(), gx.data(), gy.data(), albedo.data());
    benchmark::DoNotOptimize(z.data());
  }
}
BENCHMARK(BM_BakeTile)->DenseRange(0, 13)->Unit(benchmark::kMicrosecond);

void BM_BakedCold(benchmark::State& state) {
  const PinholeCamera cam = DevonCamera(640);
  RenderOptions options;
  for (auto _ : state) {
    state.PauseTiming();
    auto terrain = std::make_unique<Terrain>(TerrainOptions{});
    auto baked = std::make_unique<BakedSurface>(*terrain);
    state.ResumeTiming();
    benchmark::DoNotOptimize(Render(*baked, cam, CameraPose(*terrain, 10.0, 0.0), Lighting{}, options));
    state.PauseTiming();
    baked.reset();
    terrain.reset();
    state.ResumeTiming();
  }
}
BENCHMARK(BM_BakedCold)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_BakedRay(benchmark::State& state) {
  const Terrain terrain(TerrainOptions{});
  const BakedSurface baked(terrain);
  const Eigen::Vector3d origin(10.0, 0.0, terrain.SmoothHeight(10.0, 0.0) + 1.0);
  const std::vector<Eigen::Vector3d> dirs = GroundRays();
  const double pixel_angle = std::tan(35.0 * std::numbers::pi / 180) / 320.0;
  for (const Eigen::Vector3d& d : dirs) baked.Intersect(origin, d, 2000.0, pixel_angle);  // bake
  size_t k = 0;
  for (auto _ : state) benchmark::DoNotOptimize(baked.Intersect(origin, dirs[k++ & 4095], 2000.0, pixel_angle));
}
BENCHMARK(BM_BakedRay);

void BM_RenderWarm(benchmark::State& state) {
  const Terrain terrain(TerrainOptions{});
  const PinholeCamera cam = DevonCamera(static_cast<int>(state.range(0)));
  RenderOptions options;  // defaults: 1 thread, adaptive 4× supersampling, shadows
  Render(terrain, cam, CameraPose(terrain, 10.0, 0.0), Lighting{}, options);
  double x = 10.0;
  for (auto _ : state) {
    x += 0.2;
    benchmark::DoNotOptimize(Render(terrain, cam, CameraPose(terrain, x, 0.0), Lighting{}, options));
  }
  state.counters["tiles"] = static_cast<double>(terrain.CachedTiles());
  state.counters["cache_MB"] = static_cast<double>(terrain.CacheBytes()) / 1e6;
}
BENCHMARK(BM_RenderWarm)->Arg(640)->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_RenderCold(benchmark::State& state) {
  const PinholeCamera cam = DevonCamera(static_cast<int>(state.range(0)));
  RenderOptions options;
  for (auto _ : state) {
    state.PauseTiming();
    auto terrain = std::make_unique<Terrain>(TerrainOptions{});
    state.ResumeTiming();
    benchmark::DoNotOptimize(Render(*terrain, cam, CameraPose(*terrain, 10.0, 0.0), Lighting{}, options));
    state.PauseTiming();
    terrain.reset();
    state.ResumeTiming();
  }
}
BENCHMARK(BM_RenderCold)->Arg(640)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_IntersectRay(benchmark::State& state) {
  const Terrain terrain(TerrainOptions{});
  const Eigen::Vector3d origin(10.0, 0.0, terrain.SmoothHeight(10.0, 0.0) + 1.0);
  const std::vector<Eigen::Vector3d> dirs = GroundRays();
  for (const Eigen::Vector3d& d : dirs) terrain.IntersectRay(origin, d, 2000.0);  // warm the cache
  size_t k = 0;
  for (auto _ : state) benchmark::DoNotOptimize(terrain.IntersectRay(origin, dirs[k++ & 4095], 2000.0));
}
BENCHMARK(BM_IntersectRay);

}  // namespace
}  // namespace traverse::sim

BENCHMARK_MAIN();
