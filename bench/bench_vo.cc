// The stereo-VO hot path on rendered 640x480 Mars-analogue frames (the
// simulator's polygon terrain through the Devon-like rig, 20 cm apart):
// correlation stereo matching of the bucketed left features, and one full
// VO step (features, stereo, temporal matching and tracking, RANSAC + ML
// motion). One thread (cv::setNumThreads(1)). And one monocular direct VO
// frame: the side-looking camera over the simulated flat ground, 1.5 cm
// between frames, ~16 000 observation points on the 40 x 30 cm model.
//
//   ./bench_vo --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>

#include <opencv2/core.hpp>

#include "traverse/features/feature.h"
#include "traverse/odometry/mono_vo.h"
#include "traverse/odometry/stereo_vo.h"
#include "traverse/sim/scenario.h"
#include "traverse/sim/render.h"
#include "traverse/sim/terrain.h"
#include "traverse/stereo/sparse_stereo.h"

namespace traverse {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Frames {
  PinholeCamera camera{1, 1, 0, 0, 1, 1};
  cv::Mat left[2], right[2];
  Rigid3d motion;  // cam0_from_cam1
};

const Frames& RenderedFrames() {
  static const Frames frames = [] {
    Frames f;
    const double focal = 320.0 / std::tan(35.0 * kDeg);
    f.camera = PinholeCamera(focal, focal, 319.5, 239.5, 640, 480);
    const sim::Terrain terrain(sim::TerrainOptions{});
    Rigid3d poses[2];
    for (int k = 0; k < 2; ++k) {
      const double x = 10.0 + 0.2 * k, yaw = 1.5 * kDeg * k;
      const Eigen::Matrix3d rover(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                                  Eigen::AngleAxisd(20.0 * kDeg, Eigen::Vector3d::UnitY()));
      poses[k] = Rigid3d(Eigen::Matrix3d(rover * RoverFromForwardCameraRotation()),
                         Eigen::Vector3d(x, 0.0, terrain.SmoothHeight(x, 0.0) + 1.0));
      sim::RenderOptions o;
      o.num_threads = 0;
      o.frame = k;
      f.left[k] = sim::Render(terrain, f.camera, poses[k], sim::Lighting{}, o).image;
      o.frame = k + 100;
      f.right[k] = sim::Render(terrain, f.camera, poses[k] * Rigid3d(Eigen::Quaterniond::Identity(), {0.24, 0, 0}),
                               sim::Lighting{}, o)
                       .image;
    }
    f.motion = poses[0].Inverse() * poses[1];
    return f;
  }();
  return frames;
}

RectifiedGeometry Geometry(const PinholeCamera& c) { return {c.fx(), c.fy(), c.cx(), c.cy(), 0.24}; }

void BM_SparseStereo(benchmark::State& state) {
  cv::setNumThreads(1);
  const Frames& f = RenderedFrames();
  StereoVoOptions vo;
  const std::vector<Keypoint> detected = MakeFeatureExtractor("surf", vo.features)->Detect(f.left[0]);
  vo.bucketing.cell_height = vo.bucketing.cell_width;
  std::vector<Eigen::Vector2d> points;
  for (const Keypoint& k : SelectKeypoints(detected, BucketFeatures(detected, f.left[0].size(), vo.bucketing))) {
    points.emplace_back(k.pt.x, k.pt.y);
  }
  int valid = 0;
  for (auto _ : state) {
    const auto c = MatchSparseStereo(f.left[0], f.right[0], points, vo.correlation);
    valid = 0;
    for (const auto& m : c) valid += m.valid ? 1 : 0;
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["points"] = static_cast<double>(points.size());
  state.counters["matched"] = valid;
}
BENCHMARK(BM_SparseStereo)->Unit(benchmark::kMillisecond);

// One step: the reference frame is analysed once outside the timing, then
// each iteration processes the next frame against it (with a prior 2 cm and
// 0.5° off the true motion, as wheel odometry would give).
void BM_VoStep(benchmark::State& state) {
  cv::setNumThreads(1);
  const Frames& f = RenderedFrames();
  const Rigid3d prior = f.motion * Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * kDeg, Eigen::Vector3d::UnitY())),
                                            Eigen::Vector3d(0.0, 0.0, 0.02));
  StereoVoStep step;
  double error_mm = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    StereoVisualOdometry vo(Geometry(f.camera), StereoVoOptions{});
    vo.Process(0, f.left[0], f.right[0]);
    state.ResumeTiming();
    step = vo.Process(1, f.left[1], f.right[1], prior);
    benchmark::DoNotOptimize(step.ok);
  }
  if (step.ok) error_mm = 1e3 * (step.motion.translation - f.motion.translation).norm();
  state.counters["inliers"] = step.inliers;
  state.counters["error_mm"] = error_mm;
  state.counters["ms_features"] = step.ms_features;
  state.counters["ms_stereo"] = step.ms_stereo;
  state.counters["ms_temporal"] = step.ms_temporal;
  state.counters["ms_motion"] = step.ms_motion;
}
BENCHMARK(BM_VoStep)->Unit(benchmark::kMillisecond);

void BM_MonoStep(benchmark::State& state) {
  cv::setNumThreads(1);
  const sim::CameraSpec side = sim::SideLookingCamera();
  sim::TerrainOptions to;
  to.kind = sim::TerrainKind::kFlat;
  to.bounds = sim::Bounds2d{-5.0, 5.0, -5.0, 5.0};
  to.margin_m = 5.0;
  const sim::Terrain terrain(to);
  sim::RenderOptions ro;
  ro.num_threads = 2;
  ro.shadows = false;
  ro.exposure_mode = sim::ExposureMode::kFixed;
  cv::Mat img[2];
  for (int k = 0; k < 2; ++k) {
    ro.frame = k;
    const Rigid3d world_from_rover(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.015 * k, 0.0, 0.0));
    img[k] = sim::Render(terrain, side.intrinsics, world_from_rover * side.rover_from_camera, sim::Lighting{}, ro).image;
  }
  const GroundPatch patch =
      MakeGroundPatch(PlaneFromRover(side.rover_from_camera, 0.0), side.intrinsics, GroundPatchOptions{});
  MonoVisualOdometry vo(side.intrinsics, patch, MonoVoOptions{});
  vo.Process(0, img[0]);
  MonoVoStep step;
  for (auto _ : state) {
    // The same start every time: no motion prior (identity).
    step = vo.Process(1, img[1], Rigid3d());
    benchmark::DoNotOptimize(step.motion);
  }
  state.counters["points"] = step.points;
  state.counters["iterations"] = step.iterations;
  state.counters["ok"] = step.ok;
}
BENCHMARK(BM_MonoStep)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace traverse

BENCHMARK_MAIN();
