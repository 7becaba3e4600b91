// Per-point cost of the camera models on their hot paths: projection (with
// and without the Jacobian) and back-projection, over a fixed set of 4096
// points spread across the image (seeded), so every iteration is one point.
//
//   ./bench_camera --benchmark_filter=Cahvor
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "traverse/camera/cahvor.h"
#include "traverse/camera/pinhole.h"
#include "traverse/geometry/se3.h"

namespace traverse {
namespace {

constexpr int kPoints = 4096;  // power of two: index with a mask

// MSL Navcam, MODEL_COMPONENT_1..6 of
// /work/shared/data/msl_navcam/NLB_516721703EDR_F0540992CCAM15900M1.LBL.
CahvorCamera Navcam() {
  CahvorParams p;
  p.type = CahvorType::kCahvor;
  p.c = {1.01824, 0.66285, -1.84556};
  p.a = {-0.00209933, 0.687818, 0.725869};
  p.h = {-1225.78, 346.188, 366.946};
  p.v = {0.102318, -543.602, 1207.06};
  p.o = {-0.00209686, 0.687818, 0.725869};
  p.r = {0.0, 0.000118317, 0.0063923};
  return CahvorCamera(p, 1024, 1024);
}

// Hazcam-like equidistant fisheye (136° horizontal, 98° at the corners), as in camera_test.cc.
CahvorCamera FisheyeCahvore() {
  const double c = std::cos(40.0 * std::numbers::pi / 180.0);
  const double s = std::sin(40.0 * std::numbers::pi / 180.0);
  Eigen::Matrix3d rover_from_camera;
  rover_from_camera << 0.0, -s, c, 1.0, 0.0, 0.0, 0.0, c, s;
  CahvorParams p = CahvFromPinhole(PinholeCamera(480.0, 480.0, 511.5, 511.5, 1024, 1024),
                                   Rigid3d(rover_from_camera, Eigen::Vector3d(1.05, 0.09, -0.78)));
  p.type = CahvorType::kCahvore;
  p.o = ExpSO3(Eigen::Vector3d(0.002, -0.001, 0.0)) * p.a;
  p.r = {-1e-4, -0.1, 0.02};
  p.e = {0.003, 0.01, -0.02};
  p.linearity = 0.0;
  return CahvorCamera(p, 1024, 1024);
}

PinholeCamera DistortedPinhole() {
  return PinholeCamera(500.0, 500.0, 319.5, 239.5, 640, 480,
                       {.k1 = -0.28, .k2 = 0.07, .p1 = 1e-4, .p2 = -2e-4, .k3 = 0.0});
}

std::vector<Eigen::Vector2d> Pixels(int width, int height) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0.0, width - 1.0);
  std::uniform_real_distribution<double> v(0.0, height - 1.0);
  std::vector<Eigen::Vector2d> out(kPoints);
  for (Eigen::Vector2d& px : out) px = {u(rng), v(rng)};
  return out;
}

// Points 0.5–50 m along the rays of Pixels().
std::vector<Eigen::Vector3d> Points(const CahvorCamera& cam) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> log_distance(std::log(0.5), std::log(50.0));
  std::vector<Eigen::Vector3d> out;
  for (const Eigen::Vector2d& px : Pixels(cam.width(), cam.height())) {
    out.push_back(cam.Unproject(px).PointAt(std::exp(log_distance(rng))));
  }
  return out;
}

void ProjectBenchmark(benchmark::State& state, const CahvorCamera& cam, bool with_jacobian) {
  const std::vector<Eigen::Vector3d> points = Points(cam);
  Matrix2x3d jacobian;
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(cam.Project(points[i++ & (kPoints - 1)], with_jacobian ? &jacobian : nullptr));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());
}

void UnprojectBenchmark(benchmark::State& state, const CahvorCamera& cam) {
  const std::vector<Eigen::Vector2d> pixels = Pixels(cam.width(), cam.height());
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(cam.Unproject(pixels[i++ & (kPoints - 1)]));
  state.SetItemsProcessed(state.iterations());
}

void BM_CahvorNavcamProject(benchmark::State& state) { ProjectBenchmark(state, Navcam(), false); }
void BM_CahvorNavcamProjectWithJacobian(benchmark::State& state) { ProjectBenchmark(state, Navcam(), true); }
void BM_CahvorNavcamUnproject(benchmark::State& state) { UnprojectBenchmark(state, Navcam()); }
void BM_CahvoreFisheyeProject(benchmark::State& state) { ProjectBenchmark(state, FisheyeCahvore(), false); }
void BM_CahvoreFisheyeProjectWithJacobian(benchmark::State& state) { ProjectBenchmark(state, FisheyeCahvore(), true); }
void BM_CahvoreFisheyeUnproject(benchmark::State& state) { UnprojectBenchmark(state, FisheyeCahvore()); }

void BM_PinholeDistort(benchmark::State& state) {
  const PinholeCamera cam = DistortedPinhole();
  std::vector<Eigen::Vector2d> normalised;
  for (const Eigen::Vector2d& px : Pixels(cam.width(), cam.height())) normalised.push_back(cam.Unproject(px).head<2>());
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(cam.Distort(normalised[i++ & (kPoints - 1)]));
  state.SetItemsProcessed(state.iterations());
}

void BM_PinholeUndistort(benchmark::State& state) {
  const PinholeCamera cam = DistortedPinhole();
  std::vector<Eigen::Vector2d> distorted;
  for (const Eigen::Vector2d& px : Pixels(cam.width(), cam.height())) {
    distorted.emplace_back((px.x() - cam.cx()) / cam.fx(), (px.y() - cam.cy()) / cam.fy());
  }
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(cam.Undistort(distorted[i++ & (kPoints - 1)]));
  state.SetItemsProcessed(state.iterations());
}

BENCHMARK(BM_CahvorNavcamProject);
BENCHMARK(BM_CahvorNavcamProjectWithJacobian);
BENCHMARK(BM_CahvorNavcamUnproject);
BENCHMARK(BM_CahvoreFisheyeProject);
BENCHMARK(BM_CahvoreFisheyeProjectWithJacobian);
BENCHMARK(BM_CahvoreFisheyeUnproject);
BENCHMARK(BM_PinholeDistort);
BENCHMARK(BM_PinholeUndistort);

}  // namespace
}  // namespace traverse

BENCHMARK_MAIN();
